// L1 loss pieces (DESIGN.md §6): |x| and its sign backward, and the weighted mean
// sum_i |x_i| w_i / sum_i w_i (L_sdf with x = F - s and no weights, L_surf with x = F(e) and the
// foreground mask as weights) into a device scalar with its backward, which reads the device
// scalars, so a step needs no host round trip; and the eikonal term L_eik by central differences,
// its sample points, its mean (the same reduction, over other terms) and backward. The mean is a
// two-stage reduction without atomics (fixed chunks per work-group, then one work-group adding the
// partials in order): the summation order depends only on n and the tunables, so repeated runs
// are bit-identical.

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

// The terms of the means' stage 1 (the kind argument): |x_i| with weight 1, |x_i| w_i with weight
// w_i, or the eikonal term (|g_i| - 1)^2 of x = sdf6 [n, 6] with weight 1.
#define LS_TERM_ABS 0
#define LS_TERM_ABS_WEIGHTED 1
#define LS_TERM_EIKONAL 2

// (g_0, g_1, g_2) of an eikonal point: the central differences of its six samples s (sdf6[i, :]:
// F(x + h e_0), F(x - h e_0), ..., F(x - h e_2)), times 1 / (2h).
inline float3 eikonal_gradient(__global const float* s, const float inv_2h) {
    return (float3)(s[0] - s[1], s[2] - s[3], s[4] - s[5]) * inv_2h;
}

// Stage 1: partial[2 g] = sum of the terms and partial[2 g + 1] = sum of their weights over
// i in [g * chunk, min(n, (g + 1) * chunk)) (w is read for LS_TERM_ABS_WEIGHTED only; inv_2h =
// 1 / (2h) for LS_TERM_EIKONAL only). Work-item t of the group takes i = begin + t,
// begin + t + LS_LOCAL, ... (coalesced on GPUs) in blocks of LS_BLOCK terms, which bounds the
// rounding error by n / LS_BLOCK + LS_BLOCK terms. Weights of 1 sum exactly (below 2^24 points).
__kernel void mean_partials(__global float* restrict partial,
                            const uint partial_off,                             // [2 groups]
                            __global const float* restrict x, const uint x_off, // [n] or [n, 6]
                            __global const float* restrict w, const uint w_off, // [n]
                            const int kind, const float inv_2h, const int n, const int chunk) {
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
            if (kind == LS_TERM_EIKONAL) {
                const float r = length(eikonal_gradient(x + 6 * i, inv_2h)) - 1.f;
                bn += r * r;
                bd += 1.f;
            } else {
                const float wi = kind == LS_TERM_ABS_WEIGHTED ? w[i] : 1.f;
                bn += fabs(x[i]) * wi;
                bd += wi;
            }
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
// tree adds those. weight_sum[0] = sum w; out[0] = alpha * (sum of the terms / sum w), 0 when
// sum w is not > 0 (an empty mask or no points is no loss, not NaN), plus out[0] when accumulate.
__kernel void mean_finish(__global float* restrict out, const uint out_off, // [1]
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

// ---------------------------------------------------------------------------------------------
// Eikonal loss by central differences (DESIGN.md §6, docs/model.md "Losses"): for point i with
// samples s = sdf6[i, 0..5] = F(x_i + h e_0), F(x_i - h e_0), ..., F(x_i - h e_2),
// g_k = (s[2k] - s[2k+1]) / (2h) and the term (|g| - 1)^2; L = alpha * mean_i of the terms, by
// mean_partials (LS_TERM_EIKONAL, weights 1) and mean_finish.

// out[i, 2k] = x_i + h e_k, out[i, 2k + 1] = x_i - h e_k (k = 0, 1, 2 = x, y, z); the other two
// coordinates are copied. One work-item per output float: e = (i * 6 + 2k + side) * 3 + j.
__kernel void eikonal_points(__global float* restrict out, const uint out_off, // [n, 6, 3]
                             __global const float* restrict points, const uint points_off, // [n, 3]
                             const float h, const int n) {
    out += out_off;
    points += points_off;
    const int e = get_global_id(0);
    if (e >= 18 * n)
        return;
    const int i = e / 18, s = (e % 18) / 3, j = e % 3;
    const float x = points[3 * i + j];
    out[e] = j == s / 2 ? ((s & 1) ? x - h : x + h) : x;
}

// d_sdf6[i, 2k] = -d_sdf6[i, 2k + 1] = scale d_out[0] 2 (|g| - 1) (g_k / |g|) / (2h) with
// scale = alpha / n (assigned). At |g| = 0 the direction g / |g| takes the subgradient 0, so the
// point's gradient is 0. One work-item per point; d_sdf6 may alias sdf6 (each work-item reads its
// six samples before writing them).
__kernel void eikonal_backward(__global float* d_sdf6, const uint d_sdf6_off,              // [n, 6]
                               __global const float* restrict d_out, const uint d_out_off, // [1]
                               __global const float* sdf6, const uint sdf6_off,            // [n, 6]
                               const float inv_2h, const float scale, const int n) {
    d_sdf6 += d_sdf6_off;
    d_out += d_out_off;
    sdf6 += sdf6_off;
    const int i = get_global_id(0);
    if (i >= n)
        return;
    const float3 g = eikonal_gradient(sdf6 + 6 * i, inv_2h);
    const float len = length(g);
    // d term / d s[2k] = 2 (|g| - 1) (g_k / |g|) / (2h): the chain through |g| and g_k.
    const float3 d =
        len > 0.f ? (2.f * scale * d_out[0] * inv_2h * (len - 1.f)) * (g / len) : (float3)(0.f);
    __global float* o = d_sdf6 + 6 * i;
    o[0] = d.x;
    o[1] = -d.x;
    o[2] = d.y;
    o[3] = -d.y;
    o[4] = d.z;
    o[5] = -d.z;
}
