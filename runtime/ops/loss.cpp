// Launchers for kernels/loss.cl: argument and overlap checks, per-device tunables, the fixed
// chunking of the two-stage weighted mean.
#include "runtime/ops/loss.hpp"

#include "runtime/ops/elementwise.hpp"
#include "runtime/tunables.hpp"

#include <algorithm>
#include <climits>
#include <cmath>
#include <string>

namespace gcray::ops {
namespace {

// The term kinds of mean_partials (LS_TERM_* in kernels/loss.cl).
constexpr int kTermAbs = 0, kTermAbsWeighted = 1, kTermEikonal = 2;

int count(const Tensor& x, long n, const char* op) {
    const std::size_t elems = n < 0 ? x.numel() : static_cast<std::size_t>(n);
    // Chunk starts are int in the kernel, and the last chunk may reach past n by one chunk.
    if (elems > static_cast<std::size_t>(INT_MAX / 2))
        throw InvalidArgument(std::string(op) + ": " + std::to_string(elems) +
                              " elements exceed the 32-bit index range of the kernel");
    return static_cast<int>(elems);
}

// Points of a per-point tensor x [n, per_point] (n < 0: all of x); the kernels index its
// n * per_point floats, and the largest tensor of the op has `widest` floats per point, with int.
int point_count(const Tensor& x, long n, int per_point, int widest, const char* op) {
    const std::size_t points =
        n < 0 ? x.numel() / static_cast<std::size_t>(per_point) : static_cast<std::size_t>(n);
    if (points > static_cast<std::size_t>(INT_MAX / 2 / widest))
        throw InvalidArgument(std::string(op) + ": " + std::to_string(points) +
                              " points exceed the 32-bit index range of the kernel");
    return static_cast<int>(points);
}

void check_step(float h, const char* op) {
    if (!(std::isfinite(h) && h > 0.f))
        throw InvalidArgument(std::string(op) + ": the step h must be finite and > 0, got " +
                              std::to_string(h));
}

// 1 / (2h) rounded once: the kernels multiply the differences by it.
float inv_step(float h) {
    return static_cast<float>(0.5 / static_cast<double>(h));
}

void check_alpha(float alpha, const char* op) {
    if (!std::isfinite(alpha))
        throw InvalidArgument(std::string(op) + ": alpha must be finite");
}

// The fixed chunking of the two-stage means: it depends on n and the tunables only, so the
// summation order is fixed.
struct Chunks {
    std::size_t chunk = 0, groups = 0;
};
Chunks chunks(int elems, const LossParams& p) {
    const auto local = static_cast<std::size_t>(p.local);
    std::size_t chunk = (static_cast<std::size_t>(elems) + static_cast<std::size_t>(p.groups) - 1) /
                        static_cast<std::size_t>(p.groups);
    chunk = round_up(std::max(chunk, static_cast<std::size_t>(p.min_chunk)), local);
    return {chunk, (static_cast<std::size_t>(elems) + chunk - 1) / chunk};
}

void check_params(const LossParams& p, const DeviceInfo& d, const char* op) {
    if (p.local < 1 || (p.local & (p.local - 1)) != 0 ||
        static_cast<std::size_t>(p.local) > d.max_work_group_size)
        throw InvalidArgument(std::string(op) + ": local " + std::to_string(p.local) +
                              " must be a power of two within the work-group limit");
    if (p.groups < 1 || p.min_chunk < 1)
        throw InvalidArgument(std::string(op) + ": groups and min_chunk must be >= 1");
}

void require_disjoint(const Tensor& a, const Tensor& b, const char* op, const char* an,
                      const char* bn) {
    if (a && b && a.overlaps(b))
        throw InvalidArgument(std::string(op) + ": '" + an + "' must not overlap '" + bn + "'");
}

// An elementwise output may be its input itself, not a shifted view of it.
void require_same_or_disjoint(const Tensor& out, const Tensor& in, const char* op, const char* on,
                              const char* in_name) {
    if (in && out.overlaps(in) && out.offset() != in.offset())
        throw InvalidArgument(std::string(op) + ": '" + on + "' must be '" + in_name +
                              "' itself or not overlap it");
}

} // namespace

LossParams loss_params(const DeviceInfo& d) {
    // CPUs: one work-item per chunk, no barriers. GPUs: trees over 256 work-items.
    const LossParams cpu{1, 32, 4096};
    const LossParams gpu{256, 256, 4096};
    return lookup_defaults<LossParams>(d, {{"pocl", "", "", cpu}}, d.is_cpu() ? cpu : gpu);
}

void abs_forward(Context& ctx, const Tensor& out, const Tensor& x, long n) {
    const char* op = "abs_forward";
    const int elems = count(x, n, op);
    require_elements(out, elems, DType::f32, op, "out");
    require_elements(x, elems, DType::f32, op, "x");
    require_same_or_disjoint(out, x, op, "out", "x");
    if (elems == 0)
        return;
    ctx.launch(ctx.kernel("loss", "abs_f32"), Range(static_cast<std::size_t>(elems)),
               Range(elementwise_local_size(ctx.device())), out, x, elems);
}

void abs_backward(Context& ctx, const Tensor& d_x, const Tensor& d_out, const Tensor& x, long n) {
    const char* op = "abs_backward";
    const int elems = count(x, n, op);
    require_elements(d_x, elems, DType::f32, op, "d_x");
    require_elements(d_out, elems, DType::f32, op, "d_out");
    require_elements(x, elems, DType::f32, op, "x");
    require_same_or_disjoint(d_x, d_out, op, "d_x", "d_out");
    require_same_or_disjoint(d_x, x, op, "d_x", "x");
    if (elems == 0)
        return;
    ctx.launch(ctx.kernel("loss", "abs_backward_f32"), Range(static_cast<std::size_t>(elems)),
               Range(elementwise_local_size(ctx.device())), d_x, d_out, x, elems);
}

std::size_t masked_abs_mean_workspace_elements(const DeviceInfo& d) {
    return masked_abs_mean_workspace_elements(loss_params(d));
}
std::size_t masked_abs_mean_workspace_elements(const LossParams& p) {
    return 2 * static_cast<std::size_t>(std::max(p.groups, 1));
}

void masked_abs_mean(Context& ctx, const Tensor& out, const Tensor& weight_sum,
                     const Tensor& workspace, const Tensor& x, const Tensor& w, long n, float alpha,
                     bool accumulate) {
    masked_abs_mean(ctx, out, weight_sum, workspace, x, w, n, alpha, accumulate,
                    loss_params(ctx.device()));
}

void masked_abs_mean(Context& ctx, const Tensor& out, const Tensor& weight_sum,
                     const Tensor& workspace, const Tensor& x, const Tensor& w, long n, float alpha,
                     bool accumulate, const LossParams& p) {
    const char* op = "masked_abs_mean";
    check_params(p, ctx.device(), op);
    const int elems = count(x, n, op);
    check_alpha(alpha, op);
    require_elements(out, 1, DType::f32, op, "out");
    require_elements(weight_sum, 1, DType::f32, op, "weight_sum");
    require_elements(workspace, masked_abs_mean_workspace_elements(p), DType::f32, op, "workspace");
    require_elements(x, static_cast<std::size_t>(elems), DType::f32, op, "x");
    if (w)
        require_elements(w, static_cast<std::size_t>(elems), DType::f32, op, "w");
    require_disjoint(out, weight_sum, op, "out", "weight_sum");
    require_disjoint(out, workspace, op, "out", "workspace");
    require_disjoint(weight_sum, workspace, op, "weight_sum", "workspace");
    require_disjoint(workspace, x, op, "workspace", "x");
    require_disjoint(workspace, w, op, "workspace", "w");
    const auto local = static_cast<std::size_t>(p.local);
    const auto [chunk, groups] = chunks(elems, p);
    const auto defs =
        Defines().set("LS_LOCAL", p.local).list(); // LS_BLOCK keeps its accuracy default
    const Tensor& wt = w ? w : x;                  // bound but unread without weights
    if (groups > 0)
        ctx.launch(ctx.kernel("loss", "mean_partials", defs), Range(groups * local), Range(local),
                   workspace, x, wt, w ? kTermAbsWeighted : kTermAbs, 0.f, elems,
                   static_cast<int>(chunk));
    ctx.launch(ctx.kernel("loss", "mean_finish", defs), Range(local), Range(local), out, weight_sum,
               workspace, static_cast<int>(groups), alpha, accumulate ? 1 : 0);
}

void masked_abs_mean_backward(Context& ctx, const Tensor& d_x, const Tensor& d_out, const Tensor& x,
                              const Tensor& w, const Tensor& weight_sum, long n, float alpha) {
    const char* op = "masked_abs_mean_backward";
    const int elems = count(x, n, op);
    check_alpha(alpha, op);
    require_elements(d_x, static_cast<std::size_t>(elems), DType::f32, op, "d_x");
    require_elements(d_out, 1, DType::f32, op, "d_out");
    require_elements(x, static_cast<std::size_t>(elems), DType::f32, op, "x");
    if (w)
        require_elements(w, static_cast<std::size_t>(elems), DType::f32, op, "w");
    require_elements(weight_sum, 1, DType::f32, op, "weight_sum");
    // Every work-item reads the two scalars: d_x must not land on them.
    require_disjoint(d_x, d_out, op, "d_x", "d_out");
    require_disjoint(d_x, weight_sum, op, "d_x", "weight_sum");
    require_same_or_disjoint(d_x, x, op, "d_x", "x");
    require_disjoint(d_x, w, op, "d_x", "w");
    if (elems == 0)
        return;
    ctx.launch(ctx.kernel("loss", "masked_abs_mean_backward"),
               Range(static_cast<std::size_t>(elems)), Range(elementwise_local_size(ctx.device())),
               d_x, d_out, x, w ? w : x, weight_sum, w ? 1 : 0, alpha, elems);
}

void eikonal_points(Context& ctx, const Tensor& out, const Tensor& points, float h, long n) {
    const char* op = "eikonal_points";
    const int pts = point_count(points, n, 3, 18, op);
    check_step(h, op);
    require_elements(out, 18 * static_cast<std::size_t>(pts), DType::f32, op, "out");
    require_elements(points, 3 * static_cast<std::size_t>(pts), DType::f32, op, "points");
    require_disjoint(out, points, op, "out", "points");
    if (pts == 0)
        return;
    ctx.launch(ctx.kernel("loss", "eikonal_points"), Range(18 * static_cast<std::size_t>(pts)),
               Range(elementwise_local_size(ctx.device())), out, points, h, pts);
}

std::size_t eikonal_loss_workspace_elements(const DeviceInfo& d) {
    return eikonal_loss_workspace_elements(loss_params(d));
}
std::size_t eikonal_loss_workspace_elements(const LossParams& p) {
    // The partial pairs of the weighted mean, then its weight sum (the number of points).
    return masked_abs_mean_workspace_elements(p) + 1;
}

void eikonal_loss(Context& ctx, const Tensor& out, const Tensor& workspace, const Tensor& sdf6,
                  float h, long n, float alpha, bool accumulate) {
    eikonal_loss(ctx, out, workspace, sdf6, h, n, alpha, accumulate, loss_params(ctx.device()));
}

void eikonal_loss(Context& ctx, const Tensor& out, const Tensor& workspace, const Tensor& sdf6,
                  float h, long n, float alpha, bool accumulate, const LossParams& p) {
    const char* op = "eikonal_loss";
    check_params(p, ctx.device(), op);
    const int pts = point_count(sdf6, n, 6, 6, op);
    check_step(h, op);
    check_alpha(alpha, op);
    require_elements(out, 1, DType::f32, op, "out");
    require_elements(workspace, eikonal_loss_workspace_elements(p), DType::f32, op, "workspace");
    require_elements(sdf6, 6 * static_cast<std::size_t>(pts), DType::f32, op, "sdf6");
    require_disjoint(out, workspace, op, "out", "workspace");
    require_disjoint(out, sdf6, op, "out", "sdf6");
    require_disjoint(workspace, sdf6, op, "workspace", "sdf6");
    const auto local = static_cast<std::size_t>(p.local);
    const auto [chunk, groups] = chunks(pts, p);
    const auto defs = Defines().set("LS_LOCAL", p.local).list();
    const std::size_t pairs = masked_abs_mean_workspace_elements(p); // then the count
    const Tensor partials = workspace.prefix({static_cast<std::int64_t>(pairs)});
    const Tensor point_total = workspace.slice(pairs, {1});
    if (groups > 0)
        ctx.launch(ctx.kernel("loss", "mean_partials", defs), Range(groups * local), Range(local),
                   partials, sdf6, sdf6, kTermEikonal, inv_step(h), pts, static_cast<int>(chunk));
    // The mean with weights 1: sum of the terms / number of points, 0 for no points.
    ctx.launch(ctx.kernel("loss", "mean_finish", defs), Range(local), Range(local), out,
               point_total, partials, static_cast<int>(groups), alpha, accumulate ? 1 : 0);
}

void eikonal_loss_backward(Context& ctx, const Tensor& d_sdf6, const Tensor& d_out,
                           const Tensor& sdf6, float h, long n, float alpha) {
    const char* op = "eikonal_loss_backward";
    const int pts = point_count(sdf6, n, 6, 6, op);
    check_step(h, op);
    check_alpha(alpha, op);
    require_elements(d_sdf6, 6 * static_cast<std::size_t>(pts), DType::f32, op, "d_sdf6");
    require_elements(d_out, 1, DType::f32, op, "d_out");
    require_elements(sdf6, 6 * static_cast<std::size_t>(pts), DType::f32, op, "sdf6");
    // Every work-item reads d_out; each reads its own six samples before writing them.
    require_disjoint(d_sdf6, d_out, op, "d_sdf6", "d_out");
    require_same_or_disjoint(d_sdf6, sdf6, op, "d_sdf6", "sdf6");
    if (pts == 0)
        return;
    const auto scale = static_cast<float>(static_cast<double>(alpha) / pts);
    ctx.launch(ctx.kernel("loss", "eikonal_backward"), Range(static_cast<std::size_t>(pts)),
               Range(elementwise_local_size(ctx.device())), d_sdf6, d_out, sdf6, inv_step(h), scale,
               pts);
}

} // namespace gcray::ops
