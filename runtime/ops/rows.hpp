// Row ops (kernels/rows.cl): gather table rows by an i32 index with its deterministic scatter-add
// backward (the view-0 marker embedding; the schedule coefficients of each sample's timestep),
// per-row scaling by a device vector with its backward (per-sample diffusion coefficients when a
// batch mixes timesteps), and out = a[r] x + b[r] y (the forward noising in one launch).
//
// Forward noising of B samples with timesteps t[B] (i32) and schedule tables [T] on the device:
//   gather_rows(ctx, a, t, sqrt_abar, B, T, 1);          // a[b] = sqrt(abar[t_b])
//   gather_rows(ctx, s, t, sqrt_one_minus_abar, B, T, 1);
//   axpby_rows(ctx, R_t, a, R_0, s, eps, B, N * S * S * 7);
#pragma once

#include "runtime/context.hpp"

namespace gcray::ops {

// Tunables of kernels/rows.cl.
struct RowsParams {
    int backward_local = 1; // scale_rows_backward: work-items per row (1, or a power of two)
};

// This device's defaults (vendor -> architecture -> device lookup).
RowsParams rows_params(const DeviceInfo& d);

// out[i, :] = table[idx[i], :] for i < n; an index outside [0, rows) gives a row of zeros (never
// an out-of-bounds read). out must not overlap table or idx.
void gather_rows(Context& ctx, const Tensor& out, // [n, cols]
                 const Tensor& idx,               // [n] i32
                 const Tensor& table,             // [rows, cols]
                 int n, int rows, int cols);
// The backward of gather_rows: d_table[r, :] += sum over i with idx[i] == r of d_out[i, :]
// (parameter gradient: ACCUMULATES; out-of-range indices contribute nothing). Deterministic: each
// table element adds its terms in ascending i. Cost O(rows * cols * n) index reads — for small
// tables (a 2-row embedding, a 100-step schedule), not for a vocabulary. d_table must not overlap
// d_out or idx.
void scatter_add_rows(Context& ctx, const Tensor& d_table, // [rows, cols] accumulated
                      const Tensor& d_out,                 // [n, cols]
                      const Tensor& idx,                   // [n] i32
                      int n, int rows, int cols);

// out[r, :] = s[r] * x[r, :] (out may be x itself, not a shifted view of it).
void scale_rows(Context& ctx, const Tensor& out, // [rows, cols]
                const Tensor& x,                 // [rows, cols]
                const Tensor& s,                 // [rows]
                int rows, int cols);
// d_x[r, :] = s[r] * d_out[r, :] and d_s[r] = sum_c d_out[r, c] * x[r, c], both ASSIGNED (x and s
// are inputs: activation gradients). d_x may be d_out itself; d_s must not overlap anything.
// Deterministic (fixed summation order per row).
void scale_rows_backward(Context& ctx, const Tensor& d_x, // [rows, cols] assigned
                         const Tensor& d_s,               // [rows] assigned
                         const Tensor& d_out,             // [rows, cols]
                         const Tensor& x,                 // [rows, cols] forward input
                         const Tensor& s,                 // [rows]
                         int rows, int cols);
void scale_rows_backward(Context& ctx, const Tensor& d_x, const Tensor& d_s, const Tensor& d_out,
                         const Tensor& x, const Tensor& s, int rows, int cols,
                         const RowsParams& params);

// out[r, :] = a[r] * x[r, :] + b[r] * y[r, :] (out may be x or y itself). Its backward is two
// scale_rows (d_x = a d_out, d_y = b d_out); the coefficients are schedule constants.
void axpby_rows(Context& ctx, const Tensor& out, // [rows, cols]
                const Tensor& a,                 // [rows]
                const Tensor& x,                 // [rows, cols]
                const Tensor& b,                 // [rows]
                const Tensor& y,                 // [rows, cols]
                int rows, int cols);

} // namespace gcray::ops
