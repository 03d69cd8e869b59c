// Deterministic reductions (kernels/reduce.cl): column sums for bias gradients, the sum or sum of
// squares of a flat vector into a device scalar (loss values, the gradient L2 norm), and the
// gradient-clipping factor, all without atomics and bit-identical from run to run.
//
// A clipped AdamW step without a host round trip:
//   sum_squares(ctx, sumsq, workspace, grads);      // sumsq[0] = |g|^2
//   clip_factor(ctx, factor, sumsq, max_norm);      // factor[0] = min(1, max_norm / (|g| + 1e-6))
//   adamw_step(ctx, params, grads, m, v, {..., factor});
#pragma once

#include "runtime/context.hpp"

#include <cstddef>

namespace gcray::ops {

// Tunables of kernels/reduce.cl.
struct ReduceParams {
    int vec = 8;          // floats per vector load: 1, 2, 4, 8 or 16
    int local = 1;        // flat sums: work-items per work-group (1, or a power of two)
    int groups = 32;      // flat sums: at most this many partial sums (the workspace size)
    int min_chunk = 4096; // flat sums: at least this many elements per partial sum
    int col_lx = 8;       // column sums: work-items along the columns per group (vec columns each)
    int col_ly = 1;       // column sums: work-items splitting the rows per group (1 = no barrier)
    int col_unroll = 1;   // column sums: consecutive vectors per work-item (contiguous streams)
};

// This device's defaults (vendor -> architecture -> device lookup).
ReduceParams reduce_params(const DeviceInfo& d);

// out[c] += sum over r of in[r, c] (parameter-gradient convention: accumulates).
void column_sum(Context& ctx, const Tensor& out, // [cols] accumulated
                const Tensor& in,                // [rows, cols]
                int rows, int cols);
void column_sum(Context& ctx, const Tensor& out, const Tensor& in, int rows, int cols,
                const ReduceParams& params);

// Elements of the workspace sum() and sum_squares() need on this device (any n).
std::size_t reduce_workspace(const DeviceInfo& d);
std::size_t reduce_workspace(const ReduceParams& params);

// out[0] = alpha * sum(in[0:n]), or out[0] += that with accumulate. n < 0: in.numel().
void sum(Context& ctx, const Tensor& out, // [1]
         const Tensor& workspace,         // reduce_workspace() elements
         const Tensor& in,                // [n]
         long n = -1, float alpha = 1.f, bool accumulate = false);
// out[0] = alpha * sum(in[0:n]^2), or out[0] += that with accumulate. n < 0: in.numel().
void sum_squares(Context& ctx, const Tensor& out, const Tensor& workspace, const Tensor& in,
                 long n = -1, float alpha = 1.f, bool accumulate = false);
// Both with explicit tunables.
void sum(Context& ctx, const Tensor& out, const Tensor& workspace, const Tensor& in, long n,
         float alpha, bool accumulate, const ReduceParams& params);
void sum_squares(Context& ctx, const Tensor& out, const Tensor& workspace, const Tensor& in, long n,
                 float alpha, bool accumulate, const ReduceParams& params);

// factor[0] = min(1, max_norm / (sqrt(sumsq[0]) + 1e-6)), on the device. A NaN sum of squares
// gives a NaN factor, so a broken gradient is not silently applied unclipped.
void clip_factor(Context& ctx, const Tensor& factor, // [1]
                 const Tensor& sumsq,                // [1] sum of squared gradients
                 float max_norm);

} // namespace gcray::ops
