// Launchers for kernels/layernorm.cl: argument checks, per-device tunables, launch geometry.
#include "runtime/ops/layernorm.hpp"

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

void check_params(const LayerNormParams& p, const DeviceInfo& d, const char* op) {
    if (!is_pow2(p.row_local) || static_cast<std::size_t>(p.row_local) > d.max_work_group_size)
        throw InvalidArgument(std::string(op) + ": row_local " + std::to_string(p.row_local) +
                              " must be a power of two no larger than the device's work-group "
                              "limit of " +
                              std::to_string(d.max_work_group_size));
    if (p.vec != 1 && p.vec != 2 && p.vec != 4 && p.vec != 8 && p.vec != 16)
        throw InvalidArgument(std::string(op) + ": vec must be 1, 2, 4, 8 or 16, got " +
                              std::to_string(p.vec));
    if (p.rows_per_group < 1 || p.blocks < 1)
        throw InvalidArgument(std::string(op) + ": rows_per_group and blocks must be >= 1");
    if (!is_pow2(p.grads_ly) || static_cast<std::size_t>(32 * p.grads_ly) > d.max_work_group_size)
        throw InvalidArgument(std::string(op) + ": grads_ly " + std::to_string(p.grads_ly) +
                              " must be a power of two with 32 * grads_ly within the work-group "
                              "limit");
}

void check_shape(int rows, int cols, const char* op) {
    if (rows < 0 || cols < 1)
        throw InvalidArgument(std::string(op) + ": needs rows >= 0 and cols >= 1, got rows " +
                              std::to_string(rows) + ", cols " + std::to_string(cols));
    if (static_cast<long long>(rows) * cols > INT_MAX)
        throw InvalidArgument(std::string(op) + ": " + std::to_string(rows) + " x " +
                              std::to_string(cols) +
                              " elements exceed the 32-bit index range of the kernel");
}

// Columns per parameter-gradient group: 64 without slices, 32 (a warp) with them.
int grads_lx(const LayerNormParams& p) {
    return p.grads_ly > 1 ? 32 : 64;
}

std::vector<std::string> defines(const LayerNormParams& p, int row_local) {
    return Defines()
        .set("LN_LOCAL", row_local)
        .set("LN_VEC", p.vec)
        .set("LN_PG_LY", p.grads_ly)
        .set("LN_PG_LX", grads_lx(p))
        .list();
}

// Rows per backward block: as few blocks as give every compute unit work, at most p.blocks.
int rows_per_block(const LayerNormParams& p, int rows) {
    return rows <= 0 ? 1 : (rows + p.blocks - 1) / p.blocks;
}
int block_count(const LayerNormParams& p, int rows) {
    const int rpb = rows_per_block(p, rows);
    return (rows + rpb - 1) / rpb;
}

} // namespace

int layernorm_row_local(const LayerNormParams& p, int cols) {
    return row_group_size(p.row_local, p.vec, cols);
}

LayerNormParams layernorm_params(const DeviceInfo& d) {
    // CPUs: one work-item per row with wide vectors (PoCL runs a work-group as one thread, so
    // barriers buy nothing); GPUs: a work-group per row with a local-memory tree.
    const LayerNormParams cpu{1, 8, 4, 32, 1};
    const LayerNormParams gpu{128, 4, 1, 512, 8};
    return lookup_defaults<LayerNormParams>(d,
                                            {
                                                {"pocl", "", "", cpu},
                                                {"pocl", "avx512", "", {1, 16, 4, 32, 1}},
                                                {"nvidia", "", "", gpu},
                                                {"amd", "", "", {256, 4, 1, 512, 8}},
                                                {"intel", "", "", gpu},
                                            },
                                            d.is_cpu() ? cpu : gpu);
}

void layernorm_forward(Context& ctx, const Tensor& out, const Tensor& mean, const Tensor& rstd,
                       const Tensor& x, const Tensor& gamma, const Tensor& beta, int rows, int cols,
                       float eps) {
    layernorm_forward(ctx, out, mean, rstd, x, gamma, beta, rows, cols, eps,
                      layernorm_params(ctx.device()));
}

void layernorm_forward(Context& ctx, const Tensor& out, const Tensor& mean, const Tensor& rstd,
                       const Tensor& x, const Tensor& gamma, const Tensor& beta, int rows, int cols,
                       float eps, const LayerNormParams& p) {
    const char* op = "layernorm_forward";
    check_shape(rows, cols, op);
    check_params(p, ctx.device(), op);
    if (!(eps >= 0.f) || !std::isfinite(eps))
        throw InvalidArgument(std::string(op) + ": eps must be finite and >= 0");
    const std::size_t n = static_cast<std::size_t>(rows) * static_cast<std::size_t>(cols);
    const auto c = static_cast<std::size_t>(cols), r = static_cast<std::size_t>(rows);
    require_elements(out, n, DType::f32, op, "out");
    require_elements(mean, r, DType::f32, op, "mean");
    require_elements(rstd, r, DType::f32, op, "rstd");
    require_elements(x, n, DType::f32, op, "x");
    require_elements(gamma, c, DType::f32, op, "gamma");
    require_elements(beta, c, DType::f32, op, "beta");
    const int row_local = layernorm_row_local(p, cols);
    const auto local = static_cast<std::size_t>(row_local);
    const std::size_t group_rows = row_local == 1 ? static_cast<std::size_t>(p.rows_per_group) : 1;
    ctx.launch(ctx.kernel("layernorm", "layernorm_forward", defines(p, row_local)), Range(local, r),
               Range(local, group_rows), out, mean, rstd, x, gamma, beta, rows, cols, eps);
}

std::size_t layernorm_backward_workspace(const DeviceInfo& d, int rows, int cols) {
    return layernorm_backward_workspace(layernorm_params(d), rows, cols);
}

std::size_t layernorm_backward_workspace(const LayerNormParams& p, int rows, int cols) {
    if (rows <= 0 || cols <= 0 || p.blocks < 1)
        return 0;
    return 2 * static_cast<std::size_t>(block_count(p, rows)) * static_cast<std::size_t>(cols);
}

void layernorm_backward(Context& ctx, const Tensor& dx, const Tensor& dgamma, const Tensor& dbeta,
                        const Tensor& workspace, const Tensor& dy, const Tensor& x,
                        const Tensor& mean, const Tensor& rstd, const Tensor& gamma, int rows,
                        int cols) {
    layernorm_backward(ctx, dx, dgamma, dbeta, workspace, dy, x, mean, rstd, gamma, rows, cols,
                       layernorm_params(ctx.device()));
}

void layernorm_backward(Context& ctx, const Tensor& dx, const Tensor& dgamma, const Tensor& dbeta,
                        const Tensor& workspace, const Tensor& dy, const Tensor& x,
                        const Tensor& mean, const Tensor& rstd, const Tensor& gamma, int rows,
                        int cols, const LayerNormParams& p) {
    const char* op = "layernorm_backward";
    check_shape(rows, cols, op);
    check_params(p, ctx.device(), op);
    const std::size_t n = static_cast<std::size_t>(rows) * static_cast<std::size_t>(cols);
    const auto c = static_cast<std::size_t>(cols), r = static_cast<std::size_t>(rows);
    require_elements(dx, n, DType::f32, op, "dx");
    require_elements(dgamma, c, DType::f32, op, "dgamma");
    require_elements(dbeta, c, DType::f32, op, "dbeta");
    require_elements(workspace, layernorm_backward_workspace(p, rows, cols), DType::f32, op,
                     "workspace");
    require_elements(dy, n, DType::f32, op, "dy");
    require_elements(x, n, DType::f32, op, "x");
    require_elements(mean, r, DType::f32, op, "mean");
    require_elements(rstd, r, DType::f32, op, "rstd");
    require_elements(gamma, c, DType::f32, op, "gamma");
    if (rows == 0)
        return; // nothing to add to dgamma, dbeta
    const int row_local = layernorm_row_local(p, cols);
    const auto defs = defines(p, row_local);
    const int rpb = rows_per_block(p, rows);
    const int nblocks = block_count(p, rows);
    const auto local = static_cast<std::size_t>(row_local);
    ctx.launch(ctx.kernel("layernorm", "layernorm_backward", defs),
               Range(local, static_cast<std::size_t>(nblocks)), Range(local, 1), dx, workspace, dy,
               x, mean, rstd, gamma, rows, cols, rpb);
    // Fixed local sizes: PoCL specialises a kernel for every local size it sees.
    const auto vec = static_cast<std::size_t>(p.vec);
    const auto lx = static_cast<std::size_t>(grads_lx(p)),
               ly = static_cast<std::size_t>(p.grads_ly);
    ctx.launch(ctx.kernel("layernorm", "layernorm_param_grads", defs),
               Range((c + vec - 1) / vec, ly), Range(lx, ly), dgamma, dbeta, workspace, nblocks,
               cols);
}

} // namespace gcray::ops
