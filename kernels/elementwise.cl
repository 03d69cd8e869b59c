// Elementwise kernels over flat f32 arrays: fill, copy, scaled add, multiply.
// One work-item per element; n is bound-checked because the global size is rounded up.

__kernel void fill_f32(__global float* restrict out, // [n]
                       const float value, const int n) {
    const int i = get_global_id(0);
    if (i < n)
        out[i] = value;
}

__kernel void copy_f32(__global float* restrict out,      // [n]
                       __global const float* restrict in, // [n]
                       const int n) {
    const int i = get_global_id(0);
    if (i < n)
        out[i] = in[i];
}

// out = alpha * a + beta * b (out may alias a or b).
__kernel void axpby_f32(__global float* out,     // [n]
                        __global const float* a, // [n]
                        __global const float* b, // [n]
                        const float alpha, const float beta, const int n) {
    const int i = get_global_id(0);
    if (i < n)
        out[i] = alpha * a[i] + beta * b[i];
}

// out = a * b (out may alias a or b).
__kernel void mul_f32(__global float* out,     // [n]
                      __global const float* a, // [n]
                      __global const float* b, // [n]
                      const int n) {
    const int i = get_global_id(0);
    if (i < n)
        out[i] = a[i] * b[i];
}

// out = alpha * in (out may alias in).
__kernel void scale_f32(__global float* out,      // [n]
                        __global const float* in, // [n]
                        const float alpha, const int n) {
    const int i = get_global_id(0);
    if (i < n)
        out[i] = alpha * in[i];
}

// ---------------------------------------------------------------------------------------------
// Broadcast ops of the transformer blocks. Range (cols, rows) with a local size of (L, 1): the
// row index is uniform in a work-group and consecutive work-items touch consecutive columns.
// Per-sample vectors (adaLN shift, scale, gate) live in a [B, ld] matrix at `off`: element (b, c)
// is v[off + b * ld + c], so the chunks of one [B, 6C] projection are used in place.

// out[r, c] = x[r, c] + bias[r % period, c]: a bias (period 1) or positional embeddings
// (period T over [B * T, C]). out may alias x.
__kernel void add_rows_f32(__global float* out,        // [rows, cols]
                           __global const float* x,    // [rows, cols]
                           __global const float* bias, // [period, cols]
                           const int rows, const int cols, const int period) {
    const int c = get_global_id(0), r = get_global_id(1);
    if (c < cols && r < rows) {
        const size_t i = (size_t)r * cols + c;
        out[i] = x[i] + bias[(size_t)(r % period) * cols + c];
    }
}

// adaLN modulation: out[b, t, c] = x[b, t, c] * (1 + scale[b, c]) + shift[b, c]. out may alias x.
__kernel void modulate_f32(__global float* out,                  // [B * T, C]
                           __global const float* x,              // [B * T, C]
                           __global const float* restrict shift, // [B, shift_ld] at shift_off
                           __global const float* restrict scale, // [B, scale_ld] at scale_off
                           const int B, const int T, const int C, const int shift_ld,
                           const int shift_off, const int scale_ld, const int scale_off) {
    const int c = get_global_id(0), r = get_global_id(1);
    if (c < C && r < B * T) {
        const int b = r / T;
        const size_t i = (size_t)r * C + c;
        out[i] = x[i] * (1.f + scale[scale_off + b * scale_ld + c]) +
                 shift[shift_off + b * shift_ld + c];
    }
}

// Backward of modulate_f32, one work-item per (c, b) looping over t in order:
// dx = dy * (1 + scale) (assigned; may alias dy), d_shift[b, c] = sum_t dy, d_scale[b, c] =
// sum_t dy * x (assigned: they are activation gradients of the adaLN projection).
__kernel void modulate_backward_f32(__global float* dx,                   // [B * T, C]
                                    __global float* restrict d_shift,     // [B, ds_ld] at ds_off
                                    __global float* restrict d_scale,     // [B, dc_ld] at dc_off
                                    __global const float* dy,             // [B * T, C]
                                    __global const float* restrict x,     // [B * T, C]
                                    __global const float* restrict scale, // [B, sc_ld] at sc_off
                                    const int B, const int T, const int C, const int ds_ld,
                                    const int ds_off, const int dc_ld, const int dc_off,
                                    const int sc_ld, const int sc_off) {
    const int c = get_global_id(0), b = get_global_id(1);
    if (c >= C || b >= B)
        return;
    const float s1 = 1.f + scale[sc_off + b * sc_ld + c];
    float sum_dy = 0.f, sum_dyx = 0.f;
    for (int t = 0; t < T; ++t) {
        const size_t i = ((size_t)b * T + t) * C + c;
        const float g = dy[i];
        sum_dy += g;
        sum_dyx += g * x[i];
        dx[i] = g * s1;
    }
    d_shift[ds_off + b * ds_ld + c] = sum_dy;
    d_scale[dc_off + b * dc_ld + c] = sum_dyx;
}

// Gated residual of adaLN-Zero: out[b, t, c] = resid[b, t, c] + gate[b, c] * y[b, t, c]. out may
// alias resid.
__kernel void gated_add_f32(__global float* out,                 // [B * T, C]
                            __global const float* resid,         // [B * T, C]
                            __global const float* restrict gate, // [B, gate_ld] at gate_off
                            __global const float* restrict y,    // [B * T, C]
                            const int B, const int T, const int C, const int gate_ld,
                            const int gate_off) {
    const int c = get_global_id(0), r = get_global_id(1);
    if (c < C && r < B * T) {
        const size_t i = (size_t)r * C + c;
        out[i] = resid[i] + gate[gate_off + (r / T) * gate_ld + c] * y[i];
    }
}

// Backward of gated_add_f32 (d_resid is d_out itself): dy = d_out * gate (assigned; may alias
// d_out), d_gate[b, c] = sum_t d_out * y (assigned), one work-item per (c, b), t in order.
__kernel void gated_add_backward_f32(__global float* dy,                  // [B * T, C]
                                     __global float* restrict d_gate,     // [B, dg_ld] at dg_off
                                     __global const float* d_out,         // [B * T, C]
                                     __global const float* restrict y,    // [B * T, C]
                                     __global const float* restrict gate, // [B, g_ld] at g_off
                                     const int B, const int T, const int C, const int dg_ld,
                                     const int dg_off, const int g_ld, const int g_off) {
    const int c = get_global_id(0), b = get_global_id(1);
    if (c >= C || b >= B)
        return;
    const float gv = gate[g_off + b * g_ld + c];
    float sum = 0.f;
    for (int t = 0; t < T; ++t) {
        const size_t i = ((size_t)b * T + t) * C + c;
        const float g = d_out[i];
        sum += g * y[i];
        dy[i] = g * gv;
    }
    d_gate[dg_off + b * dg_ld + c] = sum;
}
