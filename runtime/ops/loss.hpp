// L1 loss pieces (kernels/loss.cl, DESIGN.md §6): |x| with its sign backward, and the weighted
// mean |x| into a device scalar with a backward that reads device scalars only (no host sync):
//   L_sdf  = mean |F(x) - s(x)| at the sample points: axpby(r, 1, F, -1, s), then
//            masked_abs_mean(ctx, loss, wsum, ws, r, Tensor(), n)           (no weights)
//   L_surf = mean |F(e(R_0))| over foreground rays:
//            masked_abs_mean(ctx, loss, wsum, ws, F_e, mask, n)             (mask in {0, 1})
// and, for the gradient, masked_abs_mean_backward(ctx, d_F, d_loss, F_e, mask, wsum, n).
// The eikonal term by central differences (the kernels have no second derivatives):
//   L_eik  = mean (|g| - 1)^2 at the eikonal points x_i, g_k = (F(x + h e_k) - F(x - h e_k)) / 2h:
//            eikonal_points(ctx, p6, x, h, n); F of the 6 n points p6 -> F6 [n, 6];
//            eikonal_loss(ctx, loss, ws, F6, h, n); eikonal_loss_backward(ctx, d_F6, d_loss, F6,
//            h, n) -> the gradient flows on through F's backward at p6 (the points themselves are
//            samples and take no gradient, so eikonal_points has no backward).
#pragma once

#include "runtime/context.hpp"

#include <cstddef>

namespace gcray::ops {

// Tunables of the weighted mean in kernels/loss.cl.
struct LossParams {
    int local = 1;        // work-items per work-group (1, or a power of two: tree reduction)
    int groups = 32;      // at most this many partial sums (the workspace holds 2 per group)
    int min_chunk = 4096; // at least this many elements per partial sum
};

// This device's defaults (vendor -> architecture -> device lookup).
LossParams loss_params(const DeviceInfo& d);

// out = |x| over n elements (out may alias x). n < 0: x.numel().
void abs_forward(Context& ctx, const Tensor& out, const Tensor& x, long n = -1);
// d_x = d_out * sign(x) with sign(0) = 0 (assigned; d_x may alias d_out or x). A NaN x gives NaN.
void abs_backward(Context& ctx, const Tensor& d_x, const Tensor& d_out, const Tensor& x,
                  long n = -1);

// Elements of the workspace masked_abs_mean() needs on this device (any n).
std::size_t masked_abs_mean_workspace_elements(const DeviceInfo& d);
std::size_t masked_abs_mean_workspace_elements(const LossParams& params);

// out[0] = alpha * sum_i |x_i| w_i / sum_i w_i (or out[0] += that with accumulate), and
// weight_sum[0] = sum_i w_i (saved for the backward). Weights must be >= 0; an empty (null) w
// means w_i = 1. A weight sum that is not > 0 (an all-zero mask) gives a mean of 0, not NaN.
// Deterministic: bit-identical run to run on one device with the same tunables.
void masked_abs_mean(Context& ctx, const Tensor& out, // [1]
                     const Tensor& weight_sum,        // [1] saved
                     const Tensor& workspace,         // masked_abs_mean_workspace_elements()
                     const Tensor& x,                 // [n]
                     const Tensor& w,                 // [n] weights, or Tensor() for all ones
                     long n = -1, float alpha = 1.f, bool accumulate = false);
void masked_abs_mean(Context& ctx, const Tensor& out, const Tensor& weight_sum,
                     const Tensor& workspace, const Tensor& x, const Tensor& w, long n, float alpha,
                     bool accumulate, const LossParams& params);

// d_x[i] = alpha * d_out[0] * w_i * sign(x_i) / weight_sum[0] (assigned; 0 where the weight sum
// is not > 0), with the forward's alpha, x, w and saved weight_sum. Reads d_out and weight_sum on
// the device. d_x may alias x.
void masked_abs_mean_backward(Context& ctx, const Tensor& d_x, // [n] assigned
                              const Tensor& d_out,             // [1]
                              const Tensor& x,                 // [n] forward input
                              const Tensor& w,                 // [n] or Tensor()
                              const Tensor& weight_sum,        // [1] saved by the forward
                              long n = -1, float alpha = 1.f);

// The 6 central-difference samples of n points: out[i, 2k] = x_i + h e_k and
// out[i, 2k + 1] = x_i - h e_k for k = 0, 1, 2 (x, y, z), rounded to float. No backward (the points
// are samples, not activations). out must not overlap points. n < 0: points.numel() / 3.
void eikonal_points(Context& ctx, const Tensor& out, // [n, 6, 3]
                    const Tensor& points,            // [n, 3]
                    float h,                         // > 0, finite
                    long n = -1);

// Elements of the workspace eikonal_loss() needs on this device (any n).
std::size_t eikonal_loss_workspace_elements(const DeviceInfo& d);
std::size_t eikonal_loss_workspace_elements(const LossParams& params);

// out[0] = alpha * (1 / n) sum_i (|g_i| - 1)^2 (or out[0] += that with accumulate), with
// g_ik = (sdf6[i, 2k] - sdf6[i, 2k + 1]) / (2h) (computed as a product with 1 / (2h)): F at the
// points of eikonal_points() in its order. n = 0 gives 0 (no points is no loss). Deterministic like
// masked_abs_mean (it is that mean with weights 1: same tunables, chunking and finish; the
// workspace also keeps the point count, a float sum that is exact below 2^24 points). out,
// workspace and sdf6 must not overlap.
// n < 0: sdf6.numel() / 6.
void eikonal_loss(Context& ctx, const Tensor& out, // [1]
                  const Tensor& workspace,         // eikonal_loss_workspace_elements()
                  const Tensor& sdf6,              // [n, 6] F at the 6 samples of each point
                  float h,                         // the step of eikonal_points(), > 0, finite
                  long n = -1, float alpha = 1.f, bool accumulate = false);
void eikonal_loss(Context& ctx, const Tensor& out, const Tensor& workspace, const Tensor& sdf6,
                  float h, long n, float alpha, bool accumulate, const LossParams& params);

// The exact gradient of eikonal_loss (with its h, n and alpha), reading d_out on the device:
// d_sdf6[i, 2k] = -d_sdf6[i, 2k + 1] = alpha d_out[0] / n * 2 (|g_i| - 1) (g_ik / |g_i|) / (2h)
// (assigned). Where |g_i| = 0 the direction g / |g| is not defined and takes the subgradient 0, so
// the point's six gradients are 0. d_sdf6 may be sdf6 itself (in place) but not a shifted view of
// it, and must not overlap d_out.
void eikonal_loss_backward(Context& ctx, const Tensor& d_sdf6, // [n, 6] assigned
                           const Tensor& d_out,                // [1]
                           const Tensor& sdf6,                 // [n, 6] forward input
                           float h, long n = -1, float alpha = 1.f);

} // namespace gcray::ops
