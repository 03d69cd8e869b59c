// Row-wise softmax of a [rows, cols] matrix (kernels/softmax.cl), forward and backward.
#pragma once

#include "runtime/context.hpp"

namespace gcray::ops {

// Tunables of kernels/softmax.cl.
struct SoftmaxParams {
    int row_local = 1;      // work-items per row: 1 (loop, no barriers) or a power of two
    int vec = 8;            // floats per vector load: 1, 2, 4, 8 or 16
    int rows_per_group = 4; // with row_local == 1: rows (one per work-item) per work-group
};

// This device's defaults (vendor -> architecture -> device lookup).
SoftmaxParams softmax_params(const DeviceInfo& d);
// The work-items per row a launch uses for rows of `cols`: row_local, but no wider than the
// row's vectors need (at least 32, a warp), so short rows do not idle most of a work-group.
int softmax_row_local(const SoftmaxParams& params, int cols);

// Row-wise over a [rows, cols] row-major matrix: out[r, :] = softmax(scale * in[r, :]). out may
// alias in. The row maximum is subtracted first; -inf entries give 0 and a row of only -inf gives
// zeros.
void softmax_forward(Context& ctx, const Tensor& out, const Tensor& in, int rows, int cols,
                     float scale = 1.f);
void softmax_forward(Context& ctx, const Tensor& out, const Tensor& in, int rows, int cols,
                     float scale, const SoftmaxParams& params);

// d_in[r, c] = scale * out[r, c] * (d_out[r, c] - sum_j d_out[r, j] * out[r, j]). d_in may alias
// d_out.
void softmax_backward(Context& ctx, const Tensor& d_in, const Tensor& d_out, const Tensor& out,
                      int rows, int cols, float scale = 1.f);
void softmax_backward(Context& ctx, const Tensor& d_in, const Tensor& d_out, const Tensor& out,
                      int rows, int cols, float scale, const SoftmaxParams& params);

} // namespace gcray::ops
