// Layer normalisation over the rows of a [rows, cols] matrix (kernels/layernorm.cl), llm.c style:
// the forward saves mean and rstd per row; the backward assigns dx and accumulates dgamma, dbeta.
#pragma once

#include "runtime/context.hpp"

#include <cstddef>

namespace gcray::ops {

// Tunables of kernels/layernorm.cl.
struct LayerNormParams {
    int row_local = 1;      // work-items per row: 1 (loop, no barriers) or a power of two
    int vec = 8;            // floats per vector load: 1, 2, 4, 8 or 16
    int rows_per_group = 4; // forward with row_local == 1: rows (one per work-item) per group
    int blocks = 32;        // backward: at most this many row blocks with their own partial sums
    int grads_ly = 1;       // backward: block slices per group summing dgamma, dbeta (GPUs: 8)
};

// This device's defaults (vendor -> architecture -> device lookup).
LayerNormParams layernorm_params(const DeviceInfo& d);
// The work-items per row a launch uses for rows of `cols`: row_local, but no wider than the
// row's vectors need (at least 32, a warp), so short rows do not idle most of a work-group.
int layernorm_row_local(const LayerNormParams& params, int cols);

// out[r, :] = (x[r, :] - mean[r]) * rstd[r] * gamma + beta with rstd = 1 / sqrt(var + eps), the
// biased variance. out may alias x.
void layernorm_forward(Context& ctx, const Tensor& out, // [rows, cols]
                       const Tensor& mean,              // [rows] saved for the backward
                       const Tensor& rstd,              // [rows] saved for the backward
                       const Tensor& x,                 // [rows, cols]
                       const Tensor& gamma,             // [cols]
                       const Tensor& beta,              // [cols]
                       int rows, int cols, float eps = 1e-5f);
void layernorm_forward(Context& ctx, const Tensor& out, const Tensor& mean, const Tensor& rstd,
                       const Tensor& x, const Tensor& gamma, const Tensor& beta, int rows, int cols,
                       float eps, const LayerNormParams& params);

// Elements of the workspace layernorm_backward needs for this shape on this device.
std::size_t layernorm_backward_workspace(const DeviceInfo& d, int rows, int cols);
std::size_t layernorm_backward_workspace(const LayerNormParams& params, int rows, int cols);

// dx = d/dx (assigned; may alias dy); dgamma += sum_r dy * xhat; dbeta += sum_r dy. The parameter
// gradients go through per-row-block partial sums in `workspace`, added in a fixed order, so the
// result is bit-identical from run to run without atomics.
void layernorm_backward(Context& ctx, const Tensor& dx, // [rows, cols] assigned
                        const Tensor& dgamma,           // [cols] accumulated
                        const Tensor& dbeta,            // [cols] accumulated
                        const Tensor& workspace,        // layernorm_backward_workspace() elements
                        const Tensor& dy,               // [rows, cols]
                        const Tensor& x,                // [rows, cols] forward input
                        const Tensor& mean,             // [rows] from the forward
                        const Tensor& rstd,             // [rows] from the forward
                        const Tensor& gamma,            // [cols]
                        int rows, int cols);
void layernorm_backward(Context& ctx, const Tensor& dx, const Tensor& dgamma, const Tensor& dbeta,
                        const Tensor& workspace, const Tensor& dy, const Tensor& x,
                        const Tensor& mean, const Tensor& rstd, const Tensor& gamma, int rows,
                        int cols, const LayerNormParams& params);

} // namespace gcray::ops
