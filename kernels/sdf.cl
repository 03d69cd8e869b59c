// The SDF decoder fused with the triplane lookup: F(x) = D(lookup(planes, x)), D an MLP with
// softplus(beta) hidden layers and a linear output. The features of a point never leave private
// memory in the forward pass. The backward pass recomputes the forward per point, writes the
// per-point layer inputs and pre-activation gradients of one chunk to a workspace, and the weight
// gradients are then fixed-order sums over that workspace (no atomics, bit-identical run to run).
//
// Parameters, one flat f32 array (every layer is a row-major [in + 1, out] block: weights, then the
// bias as the last row):
//   W0 [Cf, H], b0 [H], W1 [H, H], b1 [H], ..., W(L-1) [H, H], b(L-1) [H], Wout [H, 1], bout [1]
// Triplane conventions (same as kernels/triplane.cl): planes [3, R, R, C] channel-last; plane 0 =
// xy, 1 = xz, 2 = yz; texel [row = b][col = a]; u = (a / B + 1) / 2 * (R - 1) clamped to [0, R - 1]
// (zero gradient along a clamped axis); bilinear weights; planes summed (Cf = C) or concatenated
// in plane order (Cf = 3C).
// Batch: B scenes share the parameters; scene b has its own planes (planes [B, 3, R, R, C]) and
// points [B, P, 3], tight, so global point i reads the planes at (i / P) * 3 R^2 C. The point
// kernels walk the N = B P points of the whole batch; the grid kernel serves one scene per launch.

#ifndef SDF_C
#define SDF_C 16 // channels per plane
#endif
#ifndef SDF_CONCAT
#define SDF_CONCAT 0 // 1: plane features concatenated (Cf = 3C); 0: summed (Cf = C)
#endif
#ifndef SDF_H
#define SDF_H 64 // width of every hidden layer
#endif
#ifndef SDF_L
#define SDF_L 2 // number of hidden layers
#endif
#ifndef SDF_VW
#define SDF_VW 16 // vector width along the hidden dimension (1, 2, 4, 8 or 16; divides SDF_H)
#endif
#ifndef SDF_PB
#define SDF_PB 4 // points per work-item: each weight vector loaded is reused for PB points
#endif
#ifndef SDF_LOCAL_PARAMS
#define SDF_LOCAL_PARAMS 0 // 1: per-point kernels stage the parameters in local memory (GPUs)
#endif
#ifndef SDF_KB
#define SDF_KB 4 // weight-gradient kernel: parameter rows per work-item
#endif
#ifndef SDF_JV
#define SDF_JV 4 // weight-gradient kernel: column vectors per work-item (SDF_JV * SDF_VW | SDF_H)
#endif

#if SDF_CONCAT
#define SDF_CF (3 * SDF_C)
#else
#define SDF_CF SDF_C
#endif
// The feature vector padded to whole vectors (the padding stays zero).
#define SDF_KPAD (((SDF_CF + SDF_VW - 1) / SDF_VW) * SDF_VW)
#define SDF_NV (SDF_H / SDF_VW)
// Offset of layer l's weights (l = SDF_L is the output layer).
#define SDF_OFF(l) ((l) == 0 ? 0 : SDF_CF * SDF_H + SDF_H + ((l)-1) * (SDF_H * SDF_H + SDF_H))
#define SDF_NPARAMS (SDF_OFF(SDF_L) + SDF_H + 1)
// Offsets inside the transposed copy of the hidden weights used by the backward pass.
#define SDF_WT_OFF(l) ((l) == 0 ? 0 : SDF_H * SDF_KPAD + ((l)-1) * SDF_H * SDF_H)

#if SDF_NV * SDF_VW != SDF_H
#error "SDF_VW must divide SDF_H"
#endif
#if (SDF_NV / SDF_JV) * SDF_JV != SDF_NV
#error "SDF_JV * SDF_VW must divide SDF_H"
#endif

// Channel vector width of the lookup: the widest of 16/8/4/2/1 that divides C.
#if SDF_C % 16 == 0
#define SDF_CW 16
#elif SDF_C % 8 == 0
#define SDF_CW 8
#elif SDF_C % 4 == 0
#define SDF_CW 4
#elif SDF_C % 2 == 0
#define SDF_CW 2
#else
#define SDF_CW 1
#endif

#define SDF_CAT_(a, b) a##b
#define SDF_CAT(a, b) SDF_CAT_(a, b)
#if SDF_VW == 1
typedef float vec_t;
#define VLOAD(p) (*(p))
#define VSTORE(v, p) (*(p) = (v))
#define AS_IVEC(x) as_int(x)
#define AS_VEC(x) as_float(x)
#else
typedef SDF_CAT(float, SDF_VW) vec_t;
#define VLOAD(p) SDF_CAT(vload, SDF_VW)(0, (p))
#define VSTORE(v, p) SDF_CAT(vstore, SDF_VW)((v), 0, (p))
#define AS_IVEC(x) SDF_CAT(as_int, SDF_VW)(x)
#define AS_VEC(x) SDF_CAT(as_float, SDF_VW)(x)
#endif
#define HSUM SDF_CAT(hsum, SDF_VW)

#if SDF_CW == 1
typedef float cvec_t;
#define CLOAD(p) (*(p))
#define CSTORE(v, p) (*(p) = (v))
#else
typedef SDF_CAT(float, SDF_CW) cvec_t;
#define CLOAD(p) SDF_CAT(vload, SDF_CW)(0, (p))
#define CSTORE(v, p) SDF_CAT(vstore, SDF_CW)((v), 0, (p))
#endif
#define CHSUM SDF_CAT(hsum, SDF_CW)

// The helpers are forced inline: their loop bounds then become constants, the loops unroll and the
// private arrays live in registers.
#define SDF_INLINE inline __attribute__((always_inline))

#if SDF_LOCAL_PARAMS
#define PARAM_AS __local
#else
#define PARAM_AS __global
#endif

SDF_INLINE float hsum1(float v) {
    return v;
}
SDF_INLINE float hsum2(float2 v) {
    return v.x + v.y;
}
SDF_INLINE float hsum4(float4 v) {
    return hsum2(v.lo + v.hi);
}
SDF_INLINE float hsum8(float8 v) {
    return hsum4(v.lo + v.hi);
}
SDF_INLINE float hsum16(float16 v) {
    return hsum8(v.lo + v.hi);
}

// exp(-t) for t >= 0, to ~1 ulp: Cody-Waite reduction t = n ln2 - x, |x| <= ln2 / 2, and the
// Cephes expf polynomial; 2^-n is built from its exponent bits. t > 80 gives 0, so that no
// subnormal ever enters the arithmetic (the dropped value is below 2e-35). NaN stays NaN. Written
// out because the drivers' vector exp/log1p are far slower than the matrix work around them.
SDF_INLINE vec_t exp_neg(vec_t t) {
    // Round t log2(e) to an integer by adding 1.5 * 2^23 (exact under round-to-nearest, and
    // cheaper than rint on some drivers); the integer is then also in the low mantissa bits.
    const vec_t shifted = fma(t, (vec_t)(1.44269504088896341f), (vec_t)(12582912.f));
    const vec_t n = shifted - 12582912.f;
    const vec_t x = fma(n, (vec_t)(0.693359375f), -t) + n * -2.12194440e-4f;
    vec_t p = fma(x, (vec_t)(1.9875691500e-4f), (vec_t)(1.3981999507e-3f));
    p = fma(p, x, (vec_t)(8.3334519073e-3f));
    p = fma(p, x, (vec_t)(4.1665795894e-2f));
    p = fma(p, x, (vec_t)(1.6666665459e-1f));
    p = fma(p, x, (vec_t)(5.0000001201e-1f));
    p = fma(p, x * x, x + 1.f);
    const vec_t two_n = AS_VEC((0x4B400000 + 127 - AS_IVEC(shifted)) << 23);
    return select(p * two_n, (vec_t)(0.f), t > 80.f);
}

// log(1 + e) for e in [0, 1], to ~1 ulp: for e <= sqrt(2) - 1 the Cephes logf polynomial at x = e
// itself (exact for small e); above, log 2 + log((1 + e) / 2) at x = (e - 1) / 2.
SDF_INLINE vec_t log1p_unit(vec_t e) {
    const vec_t big = select((vec_t)(0.f), (vec_t)(1.f), e > 0.41421356f);
    const vec_t x = select(e, (e - 1.f) * 0.5f, e > 0.41421356f);
    // Below 2^-26, log1p(x) = x to float precision; dropping the polynomial there keeps x^2 from
    // going subnormal (subnormal arithmetic is two orders of magnitude slower on CPUs).
    const vec_t xp = select(x, (vec_t)(0.f), fabs(x) < 1.4901161e-8f);
    const vec_t z = xp * xp;
    vec_t p = fma(xp, (vec_t)(7.0376836292e-2f), (vec_t)(-1.1514610310e-1f));
    p = fma(p, xp, (vec_t)(1.1676998740e-1f));
    p = fma(p, xp, (vec_t)(-1.2420140846e-1f));
    p = fma(p, xp, (vec_t)(1.4249322787e-1f));
    p = fma(p, xp, (vec_t)(-1.6668057665e-1f));
    p = fma(p, xp, (vec_t)(2.0000714765e-1f));
    p = fma(p, xp, (vec_t)(-2.4999993993e-1f));
    p = fma(p, xp, (vec_t)(3.3333331174e-1f));
    vec_t y = p * xp * z;
    y = fma(big, (vec_t)(-2.12194440e-4f), y);
    y = fma(z, (vec_t)(-0.5f), y);
    return fma(big, (vec_t)(0.693359375f), x + y);
}

// One texel axis of a plane: the cell index (left texel) in [0, R - 2], the fraction inside the
// cell, and du/da (zero where the coordinate was clamped to the plane's edge). u = a * scale +
// offset with scale = (R - 1) / (2B), offset = (R - 1) / 2, written as in kernels/triplane.cl so
// that both lookups round alike.
SDF_INLINE void texel_axis(float a, float scale, float offset, int R, int* cell, float* frac,
                           float* slope) {
    const float last = (float)(R - 1);
    const float u = a * scale + offset;
    // fmax/fmin also map NaN to the lower edge, so the texel reads stay in bounds.
    const float uc = fmin(fmax(u, 0.f), last);
    const int i = min((int)uc, R - 2);
    *cell = i;
    *frac = uc - (float)i;
    *slope = (u >= 0.f && u <= last) ? scale : 0.f;
}

// feat[0:Cf] = lookup(planes, point); feat[Cf:KPAD] = 0.
SDF_INLINE void lookup(__global const float* planes, int R, float scale, float offset,
                       const float* pt, float* feat) {
#pragma unroll
    for (int c = 0; c < SDF_KPAD; ++c)
        feat[c] = 0.f;
#pragma unroll
    for (int pl = 0; pl < 3; ++pl) {
        const int axis_a = pl == 2 ? 1 : 0;
        const int axis_b = pl == 0 ? 1 : 2;
        int ia, ib;
        float fa, fb, sa, sb;
        texel_axis(pt[axis_a], scale, offset, R, &ia, &fa, &sa);
        texel_axis(pt[axis_b], scale, offset, R, &ib, &fb, &sb);
        const float w00 = (1.f - fa) * (1.f - fb), w01 = fa * (1.f - fb);
        const float w10 = (1.f - fa) * fb, w11 = fa * fb;
        __global const float* t00 = planes + ((size_t)(pl * R + ib) * R + ia) * SDF_C;
        __global const float* t10 = t00 + (size_t)R * SDF_C;
#if SDF_CONCAT
        float* out = feat + pl * SDF_C;
#else
        float* out = feat;
#endif
#pragma unroll
        for (int c = 0; c < SDF_C; c += SDF_CW) {
            const cvec_t f =
                ((w00 * CLOAD(t00 + c) + w01 * CLOAD(t00 + SDF_C + c)) + w10 * CLOAD(t10 + c)) +
                w11 * CLOAD(t10 + SDF_C + c);
            CSTORE(CLOAD(out + c) + f, out + c);
        }
    }
}

// d_point[0:3] = d(lookup)/d(point)^T g, g = d_feat[0:Cf].
SDF_INLINE void lookup_backward_point(__global const float* planes, int R, float scale,
                                      float offset, const float* pt, const float* g,
                                      float* d_point) {
    d_point[0] = d_point[1] = d_point[2] = 0.f;
#pragma unroll
    for (int pl = 0; pl < 3; ++pl) {
        const int axis_a = pl == 2 ? 1 : 0;
        const int axis_b = pl == 0 ? 1 : 2;
        int ia, ib;
        float fa, fb, sa, sb;
        texel_axis(pt[axis_a], scale, offset, R, &ia, &fa, &sa);
        texel_axis(pt[axis_b], scale, offset, R, &ib, &fb, &sb);
        __global const float* t00 = planes + ((size_t)(pl * R + ib) * R + ia) * SDF_C;
        __global const float* t10 = t00 + (size_t)R * SDF_C;
#if SDF_CONCAT
        const float* gp = g + pl * SDF_C;
#else
        const float* gp = g;
#endif
        cvec_t da = (cvec_t)(0.f), db = (cvec_t)(0.f);
#pragma unroll
        for (int c = 0; c < SDF_C; c += SDF_CW) {
            const cvec_t v00 = CLOAD(t00 + c), v01 = CLOAD(t00 + SDF_C + c);
            const cvec_t v10 = CLOAD(t10 + c), v11 = CLOAD(t10 + SDF_C + c);
            const cvec_t g = CLOAD(gp + c);
            da += g * ((1.f - fb) * (v01 - v00) + fb * (v11 - v10));
            db += g * ((1.f - fa) * (v10 - v00) + fa * (v11 - v01));
        }
        d_point[axis_a] += CHSUM(da) * sa;
        d_point[axis_b] += CHSUM(db) * sb;
    }
}

// A hidden layer for PB points: out[p] = softplus_beta(b + in[p] W), W [K, H] row-major, in[p]
// at in + p * in_stride. When sig is non-null it receives sigmoid(beta z), the activation's slope.
SDF_INLINE void dense_softplus(PARAM_AS const float* W, int K, const float* in, int in_stride,
                               float* out, float* sig, float beta) {
    vec_t acc[SDF_PB][SDF_NV];
    PARAM_AS const float* bias = W + K * SDF_H;
#pragma unroll
    for (int v = 0; v < SDF_NV; ++v) {
        const vec_t b = VLOAD(bias + v * SDF_VW);
#pragma unroll
        for (int p = 0; p < SDF_PB; ++p)
            acc[p][v] = b;
    }
    for (int k = 0; k < K; ++k) {
        vec_t x[SDF_PB];
#pragma unroll
        for (int p = 0; p < SDF_PB; ++p)
            x[p] = (vec_t)(in[p * in_stride + k]);
#pragma unroll
        for (int v = 0; v < SDF_NV; ++v) {
            const vec_t w = VLOAD(W + k * SDF_H + v * SDF_VW);
#pragma unroll
            for (int p = 0; p < SDF_PB; ++p)
                acc[p][v] = fma(x[p], w, acc[p][v]);
        }
    }
    const float inv_beta = 1.f / beta;
#pragma unroll
    for (int p = 0; p < SDF_PB; ++p) {
#pragma unroll
        for (int v = 0; v < SDF_NV; ++v) {
            const vec_t z = acc[p][v];
            // softplus(z) = max(z, 0) + log1p(exp(-beta |z|)) / beta: exact, and never overflows.
            // (select rather than fmax keeps a NaN visible.)
            const vec_t e = exp_neg(beta * fabs(z));
            VSTORE(select(z, (vec_t)(0.f), z < 0.f) + log1p_unit(e) * inv_beta,
                   out + p * SDF_H + v * SDF_VW);
            if (sig) {
                // The slope sigmoid(beta z); below e^-30 it is written as 0, so that products of
                // several such slopes in the backward never go subnormal (see log1p_unit).
                const vec_t es = select(e, (vec_t)(0.f), beta * fabs(z) > 30.f);
                VSTORE(select((vec_t)(1.f), es, z < 0.f) / (1.f + es),
                       sig + p * SDF_H + v * SDF_VW);
            }
        }
    }
}

// The linear output layer: s[p] = bout + a[p] . Wout, a [PB, H].
SDF_INLINE void dense_out(PARAM_AS const float* Wo, const float* a, float* s) {
    vec_t acc[SDF_PB];
#pragma unroll
    for (int p = 0; p < SDF_PB; ++p)
        acc[p] = (vec_t)(0.f);
#pragma unroll
    for (int v = 0; v < SDF_NV; ++v) {
        const vec_t w = VLOAD(Wo + v * SDF_VW);
#pragma unroll
        for (int p = 0; p < SDF_PB; ++p)
            acc[p] = fma(VLOAD(a + p * SDF_H + v * SDF_VW), w, acc[p]);
    }
#pragma unroll
    for (int p = 0; p < SDF_PB; ++p)
        s[p] = HSUM(acc[p]) + Wo[SDF_H];
}

// Back through a layer's weights: out[p][0:KO] = sum_j dz[p][j] WT[j][0:KO], WT [H, KO] the
// transposed weights (KO a multiple of SDF_VW), dz [PB, H]. One function per KO, so that every
// loop bound is a constant even before inlining.
#define SDF_DENSE_BACK(name, KO)                                                                   \
    SDF_INLINE void name(__global const float* WT, const float* dz, float* out) {                  \
        vec_t acc[SDF_PB][(KO) / SDF_VW];                                                          \
        _Pragma("unroll") for (int p = 0; p < SDF_PB; ++p)                                         \
            _Pragma("unroll") for (int v = 0; v < (KO) / SDF_VW; ++v) acc[p][v] = (vec_t)(0.f);    \
        for (int j = 0; j < SDF_H; ++j) {                                                          \
            vec_t g[SDF_PB];                                                                       \
            _Pragma("unroll") for (int p = 0; p < SDF_PB; ++p) g[p] = (vec_t)(dz[p * SDF_H + j]);  \
            _Pragma("unroll") for (int v = 0; v < (KO) / SDF_VW; ++v) {                            \
                const vec_t w = VLOAD(WT + j * (KO) + v * SDF_VW);                                 \
                _Pragma("unroll") for (int p = 0; p < SDF_PB; ++p) acc[p][v] =                     \
                    fma(g[p], w, acc[p][v]);                                                       \
            }                                                                                      \
        }                                                                                          \
        _Pragma("unroll") for (int p = 0; p < SDF_PB; ++p)                                         \
            _Pragma("unroll") for (int v = 0; v < (KO) / SDF_VW; ++v)                              \
                VSTORE(acc[p][v], out + p * (KO) + v * SDF_VW);                                    \
    }
SDF_DENSE_BACK(dense_back_features, SDF_KPAD)
SDF_DENSE_BACK(dense_back_hidden, SDF_H)

// s[p] for the PB points pts[p][0:3]; feat receives their features [PB, KPAD].
// scene[p] is the scene of point p (its planes start scene[p] 3 R^2 C floats into `planes`).
SDF_INLINE void eval_points(__global const float* planes, PARAM_AS const float* prm, int R,
                            float scale, float offset, float beta, const float* pts,
                            const int* scene, float* feat, float* s) {
    float act[2][SDF_PB * SDF_H];
    const size_t plane_n = (size_t)(3 * R * R * SDF_C);
#pragma unroll
    for (int p = 0; p < SDF_PB; ++p)
        lookup(planes + (size_t)scene[p] * plane_n, R, scale, offset, pts + 3 * p,
               feat + p * SDF_KPAD);
    dense_softplus(prm, SDF_CF, feat, SDF_KPAD, act[0], 0, beta);
#pragma unroll
    for (int l = 1; l < SDF_L; ++l)
        dense_softplus(prm + SDF_OFF(l), SDF_H, act[(l - 1) & 1], SDF_H, act[l & 1], 0, beta);
    dense_out(prm + SDF_OFF(SDF_L), act[(SDF_L - 1) & 1], s);
}

#if SDF_LOCAL_PARAMS
#define SDF_STAGE_PARAMS(params)                                                                   \
    __local float staged[SDF_NPARAMS];                                                             \
    for (int i = get_local_id(0); i < SDF_NPARAMS; i += get_local_size(0))                         \
        staged[i] = params[i];                                                                     \
    barrier(CLK_LOCAL_MEM_FENCE);                                                                  \
    __local const float* prm = staged
#else
#define SDF_STAGE_PARAMS(params) __global const float* prm = params
#endif

// sdf[i] = F(points[i]); features[i] = lookup(points[i]) when write_features. i < P counts the
// points of the whole batch; scene_points is P per scene.
__kernel void sdf_forward(__global float* restrict sdf, const uint sdf_off, // [N]
                          __global float* restrict features,
                          const uint features_off, // [N, Cf] (unused unless asked)
                          __global const float* restrict points, const uint points_off, // [N, 3]
                          __global const float* restrict planes,
                          const uint planes_off, // [B, 3, R, R, C]
                          __global const float* restrict params, const uint params_off, // [NPARAMS]
                          const int P, const int scene_points, const int R, const float scale,
                          const float offset, const float beta, const int write_features) {
    planes += planes_off;
    params += params_off;
    points += points_off;
    sdf += sdf_off;
    features += features_off;
    SDF_STAGE_PARAMS(params);
    const int base = (int)get_global_id(0) * SDF_PB;
    if (base >= P)
        return;
    float pts[SDF_PB * 3], feat[SDF_PB * SDF_KPAD], s[SDF_PB];
    int scene[SDF_PB];
#pragma unroll
    for (int p = 0; p < SDF_PB; ++p) {
        // Trailing lanes evaluate the last point again and write nothing.
        const int i = min(base + p, P - 1);
        scene[p] = i / scene_points;
        for (int a = 0; a < 3; ++a)
            pts[3 * p + a] = points[3 * i + a];
    }
    eval_points(planes, prm, R, scale, offset, beta, pts, scene, feat, s);
#pragma unroll
    for (int p = 0; p < SDF_PB; ++p) {
        const int i = base + p;
        if (i < P) {
            sdf[i] = s[p];
            if (write_features)
                for (int c = 0; c < SDF_CF; ++c)
                    features[(size_t)i * SDF_CF + c] = feat[p * SDF_KPAD + c];
        }
    }
}

// grid[i] = F(lattice point i) for i in [first, first + count): lattice G^3 over [-B, B]^3, x
// fastest, then y, then z; coordinate -B + i * step with step = 2B / (G - 1), rounded once (fma).
__kernel void sdf_grid(__global float* restrict grid, const uint grid_off,           // [G, G, G]
                       __global const float* restrict planes, const uint planes_off, // [3, R, R, C]
                       __global const float* restrict params, const uint params_off, // [NPARAMS]
                       const int G, const int first, const int count, const int R,
                       const float scale, const float offset, const float bound, const float step,
                       const float beta) {
    planes += planes_off;
    params += params_off;
    grid += grid_off;
    SDF_STAGE_PARAMS(params);
    const int base = (int)get_global_id(0) * SDF_PB;
    if (base >= count)
        return;
    float pts[SDF_PB * 3], feat[SDF_PB * SDF_KPAD], s[SDF_PB];
    int scene[SDF_PB];
#pragma unroll
    for (int p = 0; p < SDF_PB; ++p) {
        scene[p] = 0; // one scene per launch
        const int i = first + min(base + p, count - 1);
        pts[3 * p + 0] = fma((float)(i % G), step, -bound);
        pts[3 * p + 1] = fma((float)((i / G) % G), step, -bound);
        pts[3 * p + 2] = fma((float)(i / (G * G)), step, -bound);
    }
    eval_points(planes, prm, R, scale, offset, beta, pts, scene, feat, s);
#pragma unroll
    for (int p = 0; p < SDF_PB; ++p)
        if (base + p < count)
            grid[first + base + p] = s[p];
}

// The backward pass's copy of the hidden weights, transposed so that back-propagation through a
// layer reads contiguous vectors: WT0 [H, KPAD] (zero columns past Cf), WTl [H, H] for l >= 1.
__kernel void sdf_transpose_weights(__global float* restrict wt, const uint wt_off, // [WT_OFF(L)]
                                    __global const float* restrict params,
                                    const uint params_off) { // [NPARAMS]
    params += params_off;
    wt += wt_off;
    const int i = get_global_id(0);
    if (i >= SDF_WT_OFF(SDF_L))
        return;
    if (i < SDF_H * SDF_KPAD) {
        const int j = i / SDF_KPAD, k = i % SDF_KPAD;
        wt[i] = k < SDF_CF ? params[k * SDF_H + j] : 0.f;
    } else {
        const int r = i - SDF_H * SDF_KPAD;
        const int l = 1 + r / (SDF_H * SDF_H), rr = r % (SDF_H * SDF_H);
        const int j = rr / SDF_H, k = rr % SDF_H;
        wt[i] = params[SDF_OFF(l) + k * SDF_H + j];
    }
}

// Per point of one chunk [p0, p0 + n) of the batch's points (scene_points per scene): recomputes
// the forward pass, then back-propagates d_sdf. Writes to `saved` (chunk capacity np rows per
// block) the inputs of every layer, A0 [np, Cf] and Al [np, H] (l = 1..L), and the pre-activation
// gradients DZl [np, H] (l = 0..L-1); writes the feature gradient (plus the upstream d_features_in
// when has_dfeat_in) and, when want_dpoints, the point gradient.
__kernel void sdf_backward_points(
    __global float* restrict d_points, const uint d_points_off,       // [N, 3] or unused
    __global float* restrict dfeat_out, const uint dfeat_out_off,     // [N, Cf]
    __global float* restrict saved, const uint saved_off,             // [np, Cf + 2 L H]
    __global const float* restrict d_sdf, const uint d_sdf_off,       // [N]
    __global const float* restrict dfeat_in, const uint dfeat_in_off, // [N, Cf] or unused
    __global const float* restrict points, const uint points_off,     // [N, 3]
    __global const float* restrict planes, const uint planes_off,     // [B, 3, R, R, C]
    __global const float* restrict params, const uint params_off,     // [NPARAMS]
    __global const float* restrict wt, const uint wt_off,             // [WT_OFF(L)]
    const int p0, const int n, const int np, const int scene_points, const int R, const float scale,
    const float offset, const float beta, const int has_dfeat_in, const int want_dpoints) {
    planes += planes_off;
    params += params_off;
    wt += wt_off;
    points += points_off;
    d_sdf += d_sdf_off;
    dfeat_in += dfeat_in_off;
    saved += saved_off;
    dfeat_out += dfeat_out_off;
    d_points += d_points_off;
    SDF_STAGE_PARAMS(params);
    const int base = (int)get_global_id(0) * SDF_PB;
    if (base >= n)
        return;
    float pts[SDF_PB * 3], feat[SDF_PB * SDF_KPAD];
    float act[2][SDF_PB * SDF_H], sig[SDF_L][SDF_PB * SDF_H], dz[2][SDF_PB * SDF_H];
    __global const float* pl[SDF_PB]; // each point's scene's planes
#pragma unroll
    for (int p = 0; p < SDF_PB; ++p) {
        const int i = p0 + min(base + p, n - 1);
        pl[p] = planes + (size_t)(i / scene_points) * (size_t)(3 * R * R * SDF_C);
        for (int a = 0; a < 3; ++a)
            pts[3 * p + a] = points[3 * i + a];
        lookup(pl[p], R, scale, offset, pts + 3 * p, feat + p * SDF_KPAD);
    }
    __global float* A0 = saved;
    for (int p = 0; p < SDF_PB && base + p < n; ++p)
        for (int c = 0; c < SDF_CF; ++c)
            A0[(size_t)(base + p) * SDF_CF + c] = feat[p * SDF_KPAD + c];

// Forward, keeping each layer's slope; the output value itself is not needed.
#pragma unroll
    for (int l = 0; l < SDF_L; ++l) {
        if (l == 0)
            dense_softplus(prm, SDF_CF, feat, SDF_KPAD, act[0], sig[0], beta);
        else
            dense_softplus(prm + SDF_OFF(l), SDF_H, act[(l - 1) & 1], SDF_H, act[l & 1], sig[l],
                           beta);
        __global float* Al = saved + (size_t)np * SDF_CF + (size_t)l * np * SDF_H;
        for (int p = 0; p < SDF_PB && base + p < n; ++p)
            for (int j = 0; j < SDF_H; ++j)
                Al[(size_t)(base + p) * SDF_H + j] = act[l & 1][p * SDF_H + j];
    }

    // Backward: dz(L-1) = Wout * d_sdf . sig(L-1), then down through the hidden layers.
    PARAM_AS const float* Wo = prm + SDF_OFF(SDF_L);
#pragma unroll
    for (int p = 0; p < SDF_PB; ++p) {
        const float ds = d_sdf[p0 + min(base + p, n - 1)];
        for (int j = 0; j < SDF_H; ++j)
            dz[(SDF_L - 1) & 1][p * SDF_H + j] = Wo[j] * ds * sig[SDF_L - 1][p * SDF_H + j];
    }
#pragma unroll
    for (int l = SDF_L - 1; l >= 0; --l) {
        __global float* DZl =
            saved + (size_t)np * SDF_CF + (size_t)SDF_L * np * SDF_H + (size_t)l * np * SDF_H;
        const float* g = dz[l & 1];
        for (int p = 0; p < SDF_PB && base + p < n; ++p)
            for (int j = 0; j < SDF_H; ++j)
                DZl[(size_t)(base + p) * SDF_H + j] = g[p * SDF_H + j];
        if (l > 0) {
            float* da = dz[(l - 1) & 1];
            dense_back_hidden(wt + SDF_WT_OFF(l), g, da);
            for (int q = 0; q < SDF_PB * SDF_H; ++q)
                da[q] *= sig[l - 1][q];
        } else {
            dense_back_features(wt, g, feat); // feat now holds the feature gradient
        }
    }

    for (int p = 0; p < SDF_PB && base + p < n; ++p) {
        const size_t i = (size_t)(p0 + base + p);
        float* g = feat + p * SDF_KPAD;
        if (has_dfeat_in)
            for (int c = 0; c < SDF_CF; ++c)
                g[c] += dfeat_in[i * SDF_CF + c];
        for (int c = 0; c < SDF_CF; ++c)
            dfeat_out[i * SDF_CF + c] = g[c];
        if (want_dpoints) {
            float dp[3];
            lookup_backward_point(pl[p], R, scale, offset, pts + 3 * p, g, dp);
            for (int a = 0; a < 3; ++a)
                d_points[3 * i + a] = dp[a];
        }
    }
}

// Weight gradients over one chunk. Work-items are laid out layer after layer: blocks of SDF_KB
// rows x SDF_JV column vectors of layer 0's [Cf + 1, H] block, of each hidden layer's [H + 1, H]
// block, then the output layer's H / VW weight vectors and its bias. Dimension 1 is the segment
// s: each work-item sums the points q of [s seg_len, (s + 1) seg_len) in ascending order, so every
// entry is one work-item's fixed-order sum. accumulate = 1 (one segment): out = d_params, the sum
// is added to it; otherwise out = partial [S, NPARAMS] and the sums are stored.
#define SDF_COL_BLOCKS (SDF_NV / SDF_JV)
#define SDF_ITEMS_IN (((SDF_CF + SDF_KB) / SDF_KB) * SDF_COL_BLOCKS)
#define SDF_ITEMS_HIDDEN (((SDF_H + SDF_KB) / SDF_KB) * SDF_COL_BLOCKS)
#define SDF_ITEMS_OUT_START (SDF_ITEMS_IN + (SDF_L - 1) * SDF_ITEMS_HIDDEN)
#define SDF_GRAD_ITEMS (SDF_ITEMS_OUT_START + SDF_NV + 1)

// One block of a layer with K inputs: rows k0.. of [A, 1]^T DZ (the row k = K is the bias).
SDF_INLINE void grad_block(__global const float* A, __global const float* DZ, int K, int item,
                           int q0, int q1, __global float* out, int accumulate) {
    const int k0 = (item / SDF_COL_BLOCKS) * SDF_KB;
    const int c0 = (item % SDF_COL_BLOCKS) * SDF_JV * SDF_VW;
    int row[SDF_KB];
    float mask[SDF_KB], one[SDF_KB];
#pragma unroll
    for (int r = 0; r < SDF_KB; ++r) {
        row[r] = min(k0 + r, K - 1);
        mask[r] = k0 + r < K ? 1.f : 0.f;
        one[r] = k0 + r == K ? 1.f : 0.f;
    }
    vec_t acc[SDF_KB][SDF_JV];
#pragma unroll
    for (int r = 0; r < SDF_KB; ++r)
#pragma unroll
        for (int v = 0; v < SDF_JV; ++v)
            acc[r][v] = (vec_t)(0.f);
    for (int q = q0; q < q1; ++q) {
        vec_t d[SDF_JV];
#pragma unroll
        for (int v = 0; v < SDF_JV; ++v)
            d[v] = VLOAD(DZ + (size_t)q * SDF_H + c0 + v * SDF_VW);
#pragma unroll
        for (int r = 0; r < SDF_KB; ++r) {
            const vec_t a = (vec_t)(fma(A[(size_t)q * K + row[r]], mask[r], one[r]));
#pragma unroll
            for (int v = 0; v < SDF_JV; ++v)
                acc[r][v] = fma(a, d[v], acc[r][v]);
        }
    }
#pragma unroll
    for (int r = 0; r < SDF_KB; ++r)
        if (k0 + r <= K)
#pragma unroll
            for (int v = 0; v < SDF_JV; ++v) {
                __global float* o = out + (k0 + r) * SDF_H + c0 + v * SDF_VW;
                VSTORE(accumulate ? VLOAD(o) + acc[r][v] : acc[r][v], o);
            }
}

__kernel void sdf_weight_grad(__global float* restrict out,
                              const uint out_off, // d_params [NPARAMS] or [S, NPARAMS]
                              __global const float* restrict saved,
                              const uint saved_off, // A0 [np, Cf], Al, DZl
                              __global const float* restrict d_sdf, const uint d_sdf_off, // [N]
                              const int p0, const int n, const int np, const int seg_len,
                              const int accumulate) {
    saved += saved_off;
    d_sdf += d_sdf_off;
    out += out_off;
    const int item = get_global_id(0), s = get_global_id(1);
    if (item >= SDF_GRAD_ITEMS)
        return;
    const int q0 = s * seg_len, q1 = min(n, (s + 1) * seg_len);
    __global float* dst = accumulate ? out : out + (size_t)s * SDF_NPARAMS;
    __global const float* DZ0 = saved + (size_t)np * SDF_CF + (size_t)SDF_L * np * SDF_H;
    if (item < SDF_ITEMS_IN) {
        grad_block(saved, DZ0, SDF_CF, item, q0, q1, dst, accumulate);
    } else if (item < SDF_ITEMS_OUT_START) {
        const int l = 1 + (item - SDF_ITEMS_IN) / SDF_ITEMS_HIDDEN;
        __global const float* Al = saved + (size_t)np * SDF_CF + (size_t)(l - 1) * np * SDF_H;
        grad_block(Al, DZ0 + (size_t)l * np * SDF_H, SDF_H,
                   (item - SDF_ITEMS_IN) % SDF_ITEMS_HIDDEN, q0, q1, dst + SDF_OFF(l), accumulate);
    } else {
        // Output layer: d Wout[j] = sum_q A_L[q][j] d_sdf[q], d bout = sum_q d_sdf[q].
        const int v = item - SDF_ITEMS_OUT_START;
        __global const float* AL = saved + (size_t)np * SDF_CF + (size_t)(SDF_L - 1) * np * SDF_H;
        __global float* o = dst + SDF_OFF(SDF_L);
        if (v < SDF_NV) {
            vec_t acc = (vec_t)(0.f);
            for (int q = q0; q < q1; ++q)
                acc = fma((vec_t)(d_sdf[p0 + q]), VLOAD(AL + (size_t)q * SDF_H + v * SDF_VW), acc);
            VSTORE(accumulate ? VLOAD(o + v * SDF_VW) + acc : acc, o + v * SDF_VW);
        } else {
            float acc = 0.f;
            for (int q = q0; q < q1; ++q)
                acc += d_sdf[p0 + q];
            o[SDF_H] = accumulate ? o[SDF_H] + acc : acc;
        }
    }
}

// d_params[e] += sum_s partial[s][e], summed in segment order.
__kernel void sdf_reduce_partials(__global float* restrict d_params,
                                  const uint d_params_off, // [NPARAMS]
                                  __global const float* restrict partial,
                                  const uint partial_off, // [S, NPARAMS]
                                  const int segments) {
    d_params += d_params_off;
    partial += partial_off;
    const int e = get_global_id(0);
    if (e >= SDF_NPARAMS)
        return;
    float acc = 0.f;
    for (int s = 0; s < segments; ++s)
        acc += partial[(size_t)s * SDF_NPARAMS + e];
    d_params[e] += acc;
}
