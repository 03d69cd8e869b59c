// Launchers for kernels/reduce.cl: argument checks, per-device tunables, launch geometry.
#include "runtime/ops/reduce.hpp"

#include "runtime/tunables.hpp"

#include <algorithm>
#include <climits>
#include <cmath>
#include <string>

namespace gcray::ops {
namespace {

bool is_pow2(int v) {
    return v > 0 && (v & (v - 1)) == 0;
}

void check_params(const ReduceParams& p, const DeviceInfo& d, const char* op) {
    if (p.vec != 1 && p.vec != 2 && p.vec != 4 && p.vec != 8 && p.vec != 16)
        throw InvalidArgument(std::string(op) + ": vec must be 1, 2, 4, 8 or 16, got " +
                              std::to_string(p.vec));
    const auto limit = d.max_work_group_size;
    if (!is_pow2(p.local) || static_cast<std::size_t>(p.local) > limit)
        throw InvalidArgument(std::string(op) + ": local " + std::to_string(p.local) +
                              " must be a power of two within the work-group limit");
    if (p.col_lx < 1 || p.col_ly < 1 || static_cast<std::size_t>(p.col_lx) * p.col_ly > limit)
        throw InvalidArgument(std::string(op) + ": col_lx * col_ly must be in 1.." +
                              std::to_string(limit));
    if (p.col_unroll < 1 || p.col_unroll > 16)
        throw InvalidArgument(std::string(op) + ": col_unroll must be in 1..16");
    if (p.groups < 1 || p.min_chunk < 1)
        throw InvalidArgument(std::string(op) + ": groups and min_chunk must be >= 1");
}

std::vector<std::string> defines(const ReduceParams& p) {
    return Defines()
        .set("RD_VEC", p.vec)
        .set("RD_LOCAL", p.local)
        .set("CS_LX", p.col_lx)
        .set("CS_LY", p.col_ly)
        .set("CS_UNROLL", p.col_unroll)
        .list();
}

void flat_reduce(Context& ctx, const Tensor& out, const Tensor& in, const Tensor& workspace,
                 long n_arg, float alpha, bool accumulate, const ReduceParams& p, int squares,
                 const char* op) {
    check_params(p, ctx.device(), op);
    const std::size_t n = n_arg < 0 ? in.numel() : static_cast<std::size_t>(n_arg);
    // Chunk starts are int in the kernel, and the last chunk may reach past n by one chunk.
    if (n > static_cast<std::size_t>(INT_MAX / 2))
        throw InvalidArgument(std::string(op) + ": " + std::to_string(n) +
                              " elements exceed the 32-bit index range of the kernel");
    if (!std::isfinite(alpha))
        throw InvalidArgument(std::string(op) + ": alpha must be finite");
    require_elements(out, 1, DType::f32, op, "out");
    require_elements(in, n, DType::f32, op, "in");
    require_elements(workspace, reduce_workspace(p), DType::f32, op, "workspace");
    // The chunking depends on n and the tunables only, so the summation order is fixed.
    const std::size_t step = static_cast<std::size_t>(p.vec) * static_cast<std::size_t>(p.local);
    std::size_t chunk =
        (n + static_cast<std::size_t>(p.groups) - 1) / static_cast<std::size_t>(p.groups);
    chunk = round_up(std::max(chunk, static_cast<std::size_t>(p.min_chunk)), step);
    const std::size_t groups = (n + chunk - 1) / chunk;
    const auto defs = defines(p);
    const auto local = static_cast<std::size_t>(p.local);
    if (groups > 0)
        ctx.launch(ctx.kernel("reduce", "flat_partials", defs), Range(groups * local), Range(local),
                   workspace, in, static_cast<int>(n), static_cast<int>(chunk),
                   static_cast<int>(groups), squares);
    ctx.launch(ctx.kernel("reduce", "flat_finish", defs), Range(local), Range(local), out,
               workspace, static_cast<int>(groups), alpha, accumulate ? 1 : 0);
}

} // namespace

ReduceParams reduce_params(const DeviceInfo& d) {
    // CPUs: one work-item per chunk or column block, no barriers; a column block is 256 B wide
    // so each row is a contiguous stream the prefetcher follows. GPUs: trees over work-groups,
    // 32 consecutive columns per group (coalesced) and 8 row slices.
    const ReduceParams cpu{8, 1, 32, 4096, 1, 1, 8};
    const ReduceParams gpu{4, 256, 256, 4096, 32, 8, 1};
    return lookup_defaults<ReduceParams>(d,
                                         {
                                             {"pocl", "", "", cpu},
                                             {"pocl", "avx512", "", {16, 1, 32, 4096, 1, 1, 4}},
                                             {"nvidia", "", "", gpu},
                                             {"amd", "", "", {4, 256, 256, 4096, 64, 4, 1}},
                                             {"intel", "", "", gpu},
                                         },
                                         d.is_cpu() ? cpu : gpu);
}

void column_sum(Context& ctx, const Tensor& out, const Tensor& in, int rows, int cols) {
    column_sum(ctx, out, in, rows, cols, reduce_params(ctx.device()));
}

void column_sum(Context& ctx, const Tensor& out, const Tensor& in, int rows, int cols,
                const ReduceParams& p) {
    const char* op = "column_sum";
    check_params(p, ctx.device(), op);
    if (rows < 0 || cols < 0)
        throw InvalidArgument(std::string(op) + ": needs rows >= 0 and cols >= 0, got rows " +
                              std::to_string(rows) + ", cols " + std::to_string(cols));
    if (static_cast<long long>(rows) * cols > INT_MAX)
        throw InvalidArgument(std::string(op) + ": " + std::to_string(rows) + " x " +
                              std::to_string(cols) +
                              " elements exceed the 32-bit index range of the kernel");
    const auto c = static_cast<std::size_t>(cols);
    require_elements(out, c, DType::f32, op, "out");
    require_elements(in, static_cast<std::size_t>(rows) * c, DType::f32, op, "in");
    if (rows == 0 || cols == 0)
        return; // adds nothing
    const auto width = static_cast<std::size_t>(p.vec) * static_cast<std::size_t>(p.col_unroll);
    const std::size_t col_items = (c + width - 1) / width;
    const auto lx = static_cast<std::size_t>(p.col_lx), ly = static_cast<std::size_t>(p.col_ly);
    ctx.launch(ctx.kernel("reduce", "column_sum", defines(p)), Range(col_items, ly), Range(lx, ly),
               out, in, rows, cols);
}

std::size_t reduce_workspace(const DeviceInfo& d) {
    return reduce_workspace(reduce_params(d));
}
std::size_t reduce_workspace(const ReduceParams& p) {
    return static_cast<std::size_t>(std::max(p.groups, 1));
}

void sum(Context& ctx, const Tensor& out, const Tensor& workspace, const Tensor& in, long n,
         float alpha, bool accumulate) {
    sum(ctx, out, workspace, in, n, alpha, accumulate, reduce_params(ctx.device()));
}
void sum_squares(Context& ctx, const Tensor& out, const Tensor& workspace, const Tensor& in, long n,
                 float alpha, bool accumulate) {
    sum_squares(ctx, out, workspace, in, n, alpha, accumulate, reduce_params(ctx.device()));
}
void sum(Context& ctx, const Tensor& out, const Tensor& workspace, const Tensor& in, long n,
         float alpha, bool accumulate, const ReduceParams& p) {
    flat_reduce(ctx, out, in, workspace, n, alpha, accumulate, p, 0, "sum");
}
void sum_squares(Context& ctx, const Tensor& out, const Tensor& workspace, const Tensor& in, long n,
                 float alpha, bool accumulate, const ReduceParams& p) {
    flat_reduce(ctx, out, in, workspace, n, alpha, accumulate, p, 1, "sum_squares");
}

void clip_factor(Context& ctx, const Tensor& factor, const Tensor& sumsq, float max_norm) {
    const char* op = "clip_factor";
    if (!(max_norm > 0.f) || !std::isfinite(max_norm))
        throw InvalidArgument(std::string(op) + ": max_norm must be finite and > 0");
    require_elements(factor, 1, DType::f32, op, "factor");
    require_elements(sumsq, 1, DType::f32, op, "sumsq");
    ctx.launch(ctx.kernel("reduce", "clip_factor", defines(reduce_params(ctx.device()))), Range(1),
               Range(1), factor, sumsq, max_norm);
}

} // namespace gcray::ops
