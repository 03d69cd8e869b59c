// L1 loss pieces (kernels/loss.cl, DESIGN.md §6): |x| with its sign backward, and the weighted
// mean |x| into a device scalar with a backward that reads device scalars only (no host sync):
//   L_sdf  = mean |F(x) - s(x)| at the sample points: axpby(r, 1, F, -1, s), then
//            masked_abs_mean(ctx, loss, wsum, ws, r, Tensor(), n)           (no weights)
//   L_surf = mean |F(e(R_0))| over foreground rays:
//            masked_abs_mean(ctx, loss, wsum, ws, F_e, mask, n)             (mask in {0, 1})
// and, for the gradient, masked_abs_mean_backward(ctx, d_F, d_loss, F_e, mask, wsum, n).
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

} // namespace gcray::ops
