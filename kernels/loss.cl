// L1 loss pieces (DESIGN.md §6): |x| and its sign backward, and the weighted mean
// sum_i |x_i| w_i / sum_i w_i (L_sdf with x = F - s and no weights, L_surf with x = F(e) and the
// foreground mask as weights) into a device scalar with its backward, which reads the device
// scalars, so a step needs no host round trip. The mean is a two-stage reduction without atomics
// (fixed chunks per work-group, then one work-group adding the partials in order): the summation
// order depends only on n and the tunables, so repeated runs are bit-identical.

#ifndef LS_LOCAL
#define LS_LOCAL 1 // work-items per work-group of the mean (1, or a power of two: tree reduction)
#endif
#ifndef LS_BLOCK
#define LS_BLOCK 64 // terms per work-item summed into a block sum before its running total
#endif

// sign(x) with sign(0) = 0 and NaN kept (OpenCL's sign() maps NaN to 0, hiding a broken step).
inline float l1_sign(const float x) {
    return x > 0.f ? 1.f : x < 0.f ? -1.f : x == 0.f ? 0.f : x;
}

// out = |x| (out may alias x).
__kernel void abs_f32(__global float* out, const uint out_off,   // [n]
                      __global const float* x, const uint x_off, // [n]
                      const int n) {
    out += out_off;
    x += x_off;
    const int i = get_global_id(0);
    if (i < n)
        out[i] = fabs(x[i]);
}

// d_x = d_out * sign(x), sign(0) = 0 (assigned; d_x may alias d_out or x).
__kernel void abs_backward_f32(__global float* d_x, const uint d_x_off,           // [n]
                               __global const float* d_out, const uint d_out_off, // [n]
                               __global const float* x, const uint x_off,         // [n]
                               const int n) {
    d_x += d_x_off;
    d_out += d_out_off;
    x += x_off;
    const int i = get_global_id(0);
    if (i < n)
        d_x[i] = d_out[i] * l1_sign(x[i]);
}

#if LS_LOCAL > 1
// Sum over the work-group in a fixed tree order. red: [LS_LOCAL].
float l1_group_sum(const float v, __local float* red) {
    const int t = get_local_id(0);
    red[t] = v;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (int s = LS_LOCAL / 2; s > 0; s >>= 1) {
        if (t < s)
            red[t] += red[t + s];
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    const float total = red[0];
    barrier(CLK_LOCAL_MEM_FENCE); // red is reused by the next call
    return total;
}
#endif

// Stage 1: partial[2 g] = sum |x_i| w_i and partial[2 g + 1] = sum w_i over
// i in [g * chunk, min(n, (g + 1) * chunk)); w_i = 1 without weights (has_w == 0, w unused).
// Work-item t of the group takes i = begin + t, begin + t + LS_LOCAL, ... (coalesced on GPUs) in
// blocks of LS_BLOCK terms, which bounds the rounding error by n / LS_BLOCK + LS_BLOCK terms.
__kernel void masked_abs_partials(__global float* restrict partial,
                                  const uint partial_off,                             // [2 groups]
                                  __global const float* restrict x, const uint x_off, // [n]
                                  __global const float* restrict w, const uint w_off, // [n]
                                  const int has_w, const int n, const int chunk) {
    partial += partial_off;
    x += x_off;
    w += w_off;
#if LS_LOCAL > 1
    __local float red[LS_LOCAL];
#endif
    // The launch has exactly `groups` work-groups: no early return ahead of the barriers.
    const int g = get_group_id(0), t = get_local_id(0);
    const int begin = min(n, g * chunk), end = min(n, begin + chunk);
    float num = 0.f, den = 0.f;
    for (int i0 = begin + t; i0 < end; i0 += LS_BLOCK * LS_LOCAL) {
        const int i1 = min(end, i0 + LS_BLOCK * LS_LOCAL);
        float bn = 0.f, bd = 0.f;
        for (int i = i0; i < i1; i += LS_LOCAL) {
            const float wi = has_w ? w[i] : 1.f;
            bn += fabs(x[i]) * wi;
            bd += wi;
        }
        num += bn;
        den += bd;
    }
#if LS_LOCAL > 1
    num = l1_group_sum(num, red);
    den = l1_group_sum(den, red);
#endif
    if (t == 0) {
        partial[2 * g] = num;
        partial[2 * g + 1] = den;
    }
}

// Stage 2, one work-group: work-item t adds partials t, t + LS_LOCAL, ... in order, then the fixed
// tree adds those. weight_sum[0] = sum w; out[0] = alpha * (sum |x| w / sum w), 0 when sum w is
// not > 0 (an empty mask is no loss, not NaN), plus out[0] when accumulate.
__kernel void masked_abs_finish(__global float* restrict out, const uint out_off, // [1]
                                __global float* restrict weight_sum,
                                const uint weight_sum_off, // [1]
                                __global const float* restrict partial,
                                const uint partial_off, // [2 groups]
                                const int groups, const float alpha, const int accumulate) {
    out += out_off;
    weight_sum += weight_sum_off;
    partial += partial_off;
#if LS_LOCAL > 1
    __local float red[LS_LOCAL];
#endif
    const int t = get_local_id(0);
    float num = 0.f, den = 0.f;
    for (int g = t; g < groups; g += LS_LOCAL) {
        num += partial[2 * g];
        den += partial[2 * g + 1];
    }
#if LS_LOCAL > 1
    num = l1_group_sum(num, red);
    den = l1_group_sum(den, red);
#endif
    if (t == 0) {
        const float mean = den > 0.f ? num / den : 0.f;
        out[0] = alpha * mean + (accumulate ? out[0] : 0.f);
        weight_sum[0] = den;
    }
}

// d_x[i] = alpha * d_out[0] * w_i * sign(x_i) / weight_sum[0] (assigned), 0 when the weight sum
// is not > 0, matching the forward. d_x may alias x.
__kernel void masked_abs_mean_backward(__global float* d_x, const uint d_x_off, // [n]
                                       __global const float* restrict d_out,
                                       const uint d_out_off,                      // [1]
                                       __global const float* x, const uint x_off, // [n]
                                       __global const float* restrict w,
                                       const uint w_off, // [n]
                                       __global const float* restrict weight_sum,
                                       const uint weight_sum_off, // [1]
                                       const int has_w, const float alpha, const int n) {
    d_x += d_x_off;
    d_out += d_out_off;
    x += x_off;
    w += w_off;
    weight_sum += weight_sum_off;
    const int i = get_global_id(0);
    if (i >= n)
        return;
    const float den = weight_sum[0];
    const float scale = den > 0.f ? alpha * d_out[0] / den : 0.f;
    d_x[i] = scale * (has_w ? w[i] : 1.f) * l1_sign(x[i]);
}
