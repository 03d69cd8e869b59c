// Elementwise kernels over flat f32 arrays: fill, copy, scaled add, multiply.
// One work-item per element; n is bound-checked because the global size is rounded up.

__kernel void fill_f32(__global float* restrict out, const uint out_off, // [n]
                       const float value, const int n) {
    out += out_off;
    const int i = get_global_id(0);
    if (i < n)
        out[i] = value;
}

__kernel void copy_f32(__global float* restrict out, const uint out_off,     // [n]
                       __global const float* restrict in, const uint in_off, // [n]
                       const int n) {
    out += out_off;
    in += in_off;
    const int i = get_global_id(0);
    if (i < n)
        out[i] = in[i];
}

// out = alpha * a + beta * b (out may alias a or b).
__kernel void axpby_f32(__global float* out, const uint out_off,   // [n]
                        __global const float* a, const uint a_off, // [n]
                        __global const float* b, const uint b_off, // [n]
                        const float alpha, const float beta, const int n) {
    out += out_off;
    a += a_off;
    b += b_off;
    const int i = get_global_id(0);
    if (i < n)
        out[i] = alpha * a[i] + beta * b[i];
}

// out = a * b (out may alias a or b).
__kernel void mul_f32(__global float* out, const uint out_off,   // [n]
                      __global const float* a, const uint a_off, // [n]
                      __global const float* b, const uint b_off, // [n]
                      const int n) {
    out += out_off;
    a += a_off;
    b += b_off;
    const int i = get_global_id(0);
    if (i < n)
        out[i] = a[i] * b[i];
}

// out = alpha * in (out may alias in).
__kernel void scale_f32(__global float* out, const uint out_off,     // [n]
                        __global const float* in, const uint in_off, // [n]
                        const float alpha, const int n) {
    out += out_off;
    in += in_off;
    const int i = get_global_id(0);
    if (i < n)
        out[i] = alpha * in[i];
}

// ---------------------------------------------------------------------------------------------
// Broadcast ops of the transformer blocks. Range (ceil(cols / EW_VEC), rows) with a local size of
// (L, 1): each work-item handles EW_VEC consecutive columns of one row with vector loads (the
// last partial vector through a private array), and the row is uniform in a work-group.
// Per-sample vectors (adaLN shift, scale, gate) live in a [B, ld] matrix at `off`: element (b, c)
// is v[off + b * ld + c], so the chunks of one [B, 6C] projection are used in place.

#ifndef EW_VEC
#define EW_VEC 8 // broadcast ops: floats per work-item (vector loads): 1, 2, 4, 8 or 16
#endif

#define EW_CAT_(a, b) a##b
#define EW_CAT(a, b) EW_CAT_(a, b)
#if EW_VEC == 1
typedef float floatv;
#define LOADV(p) (*(p))
#define STOREV(v, p) (*(p) = (v))
#else
typedef EW_CAT(float, EW_VEC) floatv;
#define LOADV(p) EW_CAT(vload, EW_VEC)(0, (p))
#define STOREV(v, p) EW_CAT(vstore, EW_VEC)((v), 0, (p))
#endif

// The count valid elements at p (count <= EW_VEC) as a vector, zero-padded, and the way back.
floatv load_part(__global const float* p, const int count) {
    if (count == EW_VEC)
        return LOADV(p);
    float b[EW_VEC];
    for (int j = 0; j < EW_VEC; ++j)
        b[j] = j < count ? p[j] : 0.f;
    return LOADV(b);
}
void store_part(const floatv x, __global float* p, const int count) {
    if (count == EW_VEC) {
        STOREV(x, p);
        return;
    }
    float b[EW_VEC];
    STOREV(x, b);
    for (int j = 0; j < count; ++j)
        p[j] = b[j];
}

// out[r, c] = x[r, c] + bias[r % period, c]: a bias (period 1) or positional embeddings
// (period T over [B * T, C]). out may alias x.
__kernel void add_rows_f32(__global float* out, const uint out_off,         // [rows, cols]
                           __global const float* x, const uint x_off,       // [rows, cols]
                           __global const float* bias, const uint bias_off, // [period, cols]
                           const int rows, const int cols, const int period) {
    out += out_off;
    x += x_off;
    bias += bias_off;
    const int c = get_global_id(0) * EW_VEC, r = get_global_id(1);
    if (c >= cols || r >= rows)
        return;
    const int count = min(EW_VEC, cols - c);
    const size_t i = (size_t)r * cols + c;
    store_part(load_part(x + i, count) + load_part(bias + (size_t)(r % period) * cols + c, count),
               out + i, count);
}

// adaLN modulation: out[b, t, c] = x[b, t, c] * (1 + scale[b, c]) + shift[b, c]. out may alias x.
__kernel void modulate_f32(__global float* out, const uint out_off,   // [B * T, C]
                           __global const float* x, const uint x_off, // [B * T, C]
                           __global const float* restrict shift,
                           const uint shift_off, // [B, shift_ld] at shift_at
                           __global const float* restrict scale,
                           const uint scale_off, // [B, scale_ld] at scale_at
                           const int B, const int T, const int C, const int shift_ld,
                           const int shift_at, const int scale_ld, const int scale_at) {
    out += out_off;
    x += x_off;
    shift += shift_off;
    scale += scale_off;
    const int c = get_global_id(0) * EW_VEC, r = get_global_id(1);
    if (c >= C || r >= B * T)
        return;
    const int b = r / T, count = min(EW_VEC, C - c);
    const size_t i = (size_t)r * C + c;
    const floatv s1 = 1.f + load_part(scale + scale_at + b * scale_ld + c, count);
    store_part(load_part(x + i, count) * s1 + load_part(shift + shift_at + b * shift_ld + c, count),
               out + i, count);
}

// Backward of modulate_f32, one work-item per (EW_VEC columns, b) looping over t in order:
// dx = dy * (1 + scale) (assigned; may alias dy), d_shift[b, c] = sum_t dy, d_scale[b, c] =
// sum_t dy * x (assigned: they are activation gradients of the adaLN projection).
__kernel void modulate_backward_f32(
    __global float* dx, const uint dx_off,                      // [B * T, C]
    __global float* restrict d_shift, const uint d_shift_off,   // [B, ds_ld] at ds_at
    __global float* restrict d_scale, const uint d_scale_off,   // [B, dc_ld] at dc_at
    __global const float* dy, const uint dy_off,                // [B * T, C]
    __global const float* restrict x, const uint x_off,         // [B * T, C]
    __global const float* restrict scale, const uint scale_off, // [B, sc_ld] at sc_at
    const int B, const int T, const int C, const int ds_ld, const int ds_at, const int dc_ld,
    const int dc_at, const int sc_ld, const int sc_at) {
    dx += dx_off;
    d_shift += d_shift_off;
    d_scale += d_scale_off;
    dy += dy_off;
    x += x_off;
    scale += scale_off;
    const int c = get_global_id(0) * EW_VEC, b = get_global_id(1);
    if (c >= C || b >= B)
        return;
    const int count = min(EW_VEC, C - c);
    const floatv s1 = 1.f + load_part(scale + sc_at + b * sc_ld + c, count);
    floatv sum_dy = 0.f, sum_dyx = 0.f;
    for (int t = 0; t < T; ++t) {
        const size_t i = ((size_t)b * T + t) * C + c;
        const floatv g = load_part(dy + i, count);
        sum_dy += g;
        sum_dyx += g * load_part(x + i, count);
        store_part(g * s1, dx + i, count);
    }
    store_part(sum_dy, d_shift + ds_at + b * ds_ld + c, count);
    store_part(sum_dyx, d_scale + dc_at + b * dc_ld + c, count);
}

// Gated residual of adaLN-Zero: out[b, t, c] = resid[b, t, c] + gate[b, c] * y[b, t, c]. out may
// alias resid.
__kernel void gated_add_f32(__global float* out, const uint out_off,           // [B * T, C]
                            __global const float* resid, const uint resid_off, // [B * T, C]
                            __global const float* restrict gate,
                            const uint gate_off, // [B, gate_ld] at gate_at
                            __global const float* restrict y, const uint y_off, // [B * T, C]
                            const int B, const int T, const int C, const int gate_ld,
                            const int gate_at) {
    out += out_off;
    resid += resid_off;
    gate += gate_off;
    y += y_off;
    const int c = get_global_id(0) * EW_VEC, r = get_global_id(1);
    if (c >= C || r >= B * T)
        return;
    const int count = min(EW_VEC, C - c);
    const size_t i = (size_t)r * C + c;
    const floatv g = load_part(gate + gate_at + (r / T) * gate_ld + c, count);
    store_part(load_part(resid + i, count) + g * load_part(y + i, count), out + i, count);
}

// Backward of gated_add_f32 (d_resid is d_out itself): dy = d_out * gate (assigned; may alias
// d_out), d_gate[b, c] = sum_t d_out * y (assigned), one work-item per (EW_VEC columns, b), t in
// order.
__kernel void gated_add_backward_f32(
    __global float* dy, const uint dy_off,                    // [B * T, C]
    __global float* restrict d_gate, const uint d_gate_off,   // [B, dg_ld] at dg_at
    __global const float* d_out, const uint d_out_off,        // [B * T, C]
    __global const float* restrict y, const uint y_off,       // [B * T, C]
    __global const float* restrict gate, const uint gate_off, // [B, g_ld] at g_at
    const int B, const int T, const int C, const int dg_ld, const int dg_at, const int g_ld,
    const int g_at) {
    dy += dy_off;
    d_gate += d_gate_off;
    d_out += d_out_off;
    y += y_off;
    gate += gate_off;
    const int c = get_global_id(0) * EW_VEC, b = get_global_id(1);
    if (c >= C || b >= B)
        return;
    const int count = min(EW_VEC, C - c);
    const floatv gv = load_part(gate + g_at + b * g_ld + c, count);
    floatv sum = 0.f;
    for (int t = 0; t < T; ++t) {
        const size_t i = ((size_t)b * T + t) * C + c;
        const floatv g = load_part(d_out + i, count);
        sum += g * load_part(y + i, count);
        store_part(g * gv, dy + i, count);
    }
    store_part(sum, d_gate + dg_at + b * dg_ld + c, count);
}
