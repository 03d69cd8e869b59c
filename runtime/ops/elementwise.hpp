// Elementwise ops on flat f32 tensors: fill, copy, axpby, mul, scale; and the broadcast ops of
// the transformer blocks: row-broadcast add (bias, positional embeddings), adaLN modulation and
// the adaLN-Zero gated residual, with their backwards.
#pragma once

#include "runtime/context.hpp"

namespace gcray::ops {

// out[0:n] = value. n defaults to out.numel().
void fill(Context& ctx, const Tensor& out, float value, long n = -1);
// out[0:n] = in[0:n].
void copy(Context& ctx, const Tensor& out, const Tensor& in, long n = -1);
// out = alpha * a + beta * b over n elements (out may alias a or b).
void axpby(Context& ctx, const Tensor& out, float alpha, const Tensor& a, float beta,
           const Tensor& b, long n = -1);
// out = a * b over n elements (out may alias a or b).
void mul(Context& ctx, const Tensor& out, const Tensor& a, const Tensor& b, long n = -1);
// out = alpha * in over n elements (out may alias in).
void scale(Context& ctx, const Tensor& out, const Tensor& in, float alpha, long n = -1);

// Per-sample vectors inside a [B, ld] matrix: element (b, c) is t[offset + b * ld + c]. The chunks
// of a DiT block's [B, 6C] adaLN projection are {proj, 6C, k * C} for k = 0..5, used in place.
struct RowVectors {
    Tensor t;
    int ld = 0;     // elements between consecutive samples (>= the vector length); 0 = one
                    // vector broadcast to every sample (inputs only)
    int offset = 0; // element of (0, 0)
};

// out[r, c] = x[r, c] + bias[r % period, c] over [rows, cols]: a bias (period 1) or positional
// embeddings [T, cols] added to [B * T, cols] (period T). out may alias x.
void add_rows(Context& ctx, const Tensor& out, // [rows, cols]
              const Tensor& x,                 // [rows, cols]
              const Tensor& bias,              // [period, cols]
              int rows, int cols, int period = 1);
// d_bias[p, c] += sum over r with r % period == p of d_out[r, c] (parameter gradient:
// accumulates; deterministic). rows must be a multiple of period. d_x is d_out itself.
void add_rows_backward(Context& ctx, const Tensor& d_bias, // [period, cols] accumulated
                       const Tensor& d_out,                // [rows, cols]
                       int rows, int cols, int period = 1);

// adaLN modulation over [B, T, C]: out = x * (1 + scale[b]) + shift[b]. out may alias x.
void modulate(Context& ctx, const Tensor& out, // [B * T, C]
              const Tensor& x,                 // [B * T, C]
              const RowVectors& shift,         // [B, C] vectors
              const RowVectors& scale,         // [B, C] vectors
              int B, int T, int C);
// dx = d_out * (1 + scale[b]) (assigned; may alias d_out); d_shift[b] = sum_t d_out and
// d_scale[b] = sum_t d_out * x (assigned: activation gradients of the adaLN projection).
void modulate_backward(Context& ctx, const Tensor& dx, // [B * T, C]
                       const RowVectors& d_shift,      // [B, C] vectors, assigned
                       const RowVectors& d_scale,      // [B, C] vectors, assigned
                       const Tensor& d_out,            // [B * T, C]
                       const Tensor& x,                // [B * T, C] forward input
                       const RowVectors& scale,        // [B, C] vectors
                       int B, int T, int C);

// adaLN-Zero gated residual over [B, T, C]: out = resid + gate[b] * y. out may alias resid.
void gated_add(Context& ctx, const Tensor& out, // [B * T, C]
               const Tensor& resid,             // [B * T, C]
               const RowVectors& gate,          // [B, C] vectors
               const Tensor& y,                 // [B * T, C]
               int B, int T, int C);
// d_y = d_out * gate[b] (assigned; may alias d_out); d_gate[b] = sum_t d_out * y (assigned).
// The residual's gradient is d_out itself.
void gated_add_backward(Context& ctx, const Tensor& d_y, // [B * T, C]
                        const RowVectors& d_gate,        // [B, C] vectors, assigned
                        const Tensor& d_out,             // [B * T, C]
                        const Tensor& y,                 // [B * T, C] forward input
                        const RowVectors& gate,          // [B, C] vectors
                        int B, int T, int C);

// The work-group size used for 1-D elementwise launches on this device.
std::size_t elementwise_local_size(const DeviceInfo& d);

} // namespace gcray::ops
