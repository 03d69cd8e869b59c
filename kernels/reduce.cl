// Deterministic reductions without atomics: column sums of a row-major [R, C] matrix accumulated
// into [C] (bias gradients), and the sum or sum of squares of a flat vector into one device scalar
// in two stages (fixed per-work-group chunks, then one work-item adding the partials in order),
// plus the gradient-clipping factor computed on the device. The summation order depends only on
// the sizes and the tunables, so repeated runs are bit-identical.

#ifndef RD_VEC
#define RD_VEC 8 // floats per vector load: 1, 2, 4, 8 or 16
#endif
#ifndef RD_LOCAL
#define RD_LOCAL 1 // flat sums: work-items per work-group (1, or a power of two: tree reduction)
#endif
#ifndef RD_BLOCK
#define RD_BLOCK 64 // flat sums: vectors per work-item summed into a block sum before the total
#endif
#ifndef CS_LX
#define CS_LX 8 // column sums: work-items along the columns per work-group (RD_VEC columns each)
#endif
#ifndef CS_UNROLL
#define CS_UNROLL 1 // column sums: consecutive vectors of RD_VEC columns per work-item
#endif
#ifndef CS_LY
#define CS_LY 1 // column sums: work-items splitting the rows per work-group (>1: local reduction)
#endif

#define RD_CAT_(a, b) a##b
#define RD_CAT(a, b) RD_CAT_(a, b)
#if RD_VEC == 1
typedef float floatv;
#define LOADV(p) (*(p))
#define STOREV(v, p) (*(p) = (v))
#define HSUM(v) (v)
#else
typedef RD_CAT(float, RD_VEC) floatv;
#define LOADV(p) RD_CAT(vload, RD_VEC)(0, (p))
#define STOREV(v, p) RD_CAT(vstore, RD_VEC)((v), 0, (p))
#define HSUM2(v) ((v).s0 + (v).s1)
#define HSUM4(v) (HSUM2((v).lo) + HSUM2((v).hi))
#define HSUM8(v) (HSUM4((v).lo) + HSUM4((v).hi))
#define HSUM16(v) (HSUM8((v).lo) + HSUM8((v).hi))
#define HSUM(v) RD_CAT(HSUM, RD_VEC)(v)
#endif

// out[c] += sum over r of in[r, c]. Each work-item owns CS_UNROLL consecutive vectors of RD_VEC
// columns (so on CPUs it streams CS_UNROLL * RD_VEC * 4 contiguous bytes per row, which the
// hardware prefetcher follows, instead of one cache line per 4 KiB page) and adds rows
// r = ly, ly + CS_LY, ... in order; the CS_LY row slices of a work-group are then added in order
// 0, 1, ... Range: (ceil(C / (RD_VEC * CS_UNROLL)), CS_LY), local (CS_LX, CS_LY).
#define CS_WIDTH (RD_VEC * CS_UNROLL)
__kernel void column_sum(__global float* out, const uint out_off,              // [C] accumulated
                         __global const float* restrict in, const uint in_off, // [R, C]
                         const int R, const int C) {
    out += out_off;
    in += in_off;
#if CS_LY > 1
    __local floatv red[CS_LY][CS_LX][CS_UNROLL];
#endif
    const int c0 = get_global_id(0) * CS_WIDTH;
    const int ly = get_local_id(1);
    floatv acc[CS_UNROLL];
    for (int u = 0; u < CS_UNROLL; ++u)
        acc[u] = 0.f;
    if (c0 + CS_WIDTH <= C) {
        for (int r = ly; r < R; r += CS_LY) {
            __global const float* row = in + (size_t)r * C + c0;
            for (int u = 0; u < CS_UNROLL; ++u)
                acc[u] += LOADV(row + u * RD_VEC);
        }
    } else if (c0 < C) {
        // The last partial block of columns: sum through a private array so the width stays
        // generic (OpenCL C has no run-time indexing of vector components).
        float part[CS_WIDTH];
        for (int j = 0; j < CS_WIDTH; ++j)
            part[j] = 0.f;
        for (int r = ly; r < R; r += CS_LY)
            for (int j = 0; c0 + j < C; ++j)
                part[j] += in[(size_t)r * C + c0 + j];
        for (int u = 0; u < CS_UNROLL; ++u)
            acc[u] = LOADV(part + u * RD_VEC);
    }
#if CS_LY > 1
    // Every work-item reaches the barrier, including those past the last column.
    const int lx = get_local_id(0);
    for (int u = 0; u < CS_UNROLL; ++u)
        red[ly][lx][u] = acc[u];
    barrier(CLK_LOCAL_MEM_FENCE);
    if (ly != 0)
        return;
    for (int s = 1; s < CS_LY; ++s)
        for (int u = 0; u < CS_UNROLL; ++u)
            acc[u] += red[s][lx][u];
#endif
    if (c0 + CS_WIDTH <= C) {
        for (int u = 0; u < CS_UNROLL; ++u)
            STOREV(LOADV(out + c0 + u * RD_VEC) + acc[u], out + c0 + u * RD_VEC);
    } else if (c0 < C) {
        float part[CS_WIDTH];
        for (int u = 0; u < CS_UNROLL; ++u)
            STOREV(acc[u], part + u * RD_VEC);
        for (int j = 0; c0 + j < C; ++j)
            out[c0 + j] += part[j];
    }
}

// Sum (squares == 0) or sum of squares (squares == 1) of in[begin, end). Each work-item adds its
// vectors in blocks of RD_BLOCK into a block sum before adding that to its total: the rounding
// error then grows with n / RD_BLOCK + RD_BLOCK terms instead of n, at no extra memory traffic.
float chunk_sum(__global const float* restrict in, const int begin, const int end,
                const int squares) {
    const int t = get_local_id(0);
    floatv acc = 0.f;
    float tail = 0.f;
    const int nv = (end - begin) / RD_VEC;
    for (int v0 = t; v0 < nv; v0 += RD_BLOCK * RD_LOCAL) {
        const int v1 = min(nv, v0 + RD_BLOCK * RD_LOCAL);
        floatv block = 0.f;
        for (int v = v0; v < v1; v += RD_LOCAL) {
            const floatv x = LOADV(in + begin + v * RD_VEC);
            block += squares ? x * x : x;
        }
        acc += block;
    }
    for (int i = begin + nv * RD_VEC + t; i < end; i += RD_LOCAL) {
        const float x = in[i];
        tail += squares ? x * x : x;
    }
    return HSUM(acc) + tail;
}

#if RD_LOCAL > 1
// Sum over the work-group in a fixed tree order. red: [RD_LOCAL].
float group_sum(float v, __local float* red) {
    const int t = get_local_id(0);
    red[t] = v;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (int s = RD_LOCAL / 2; s > 0; s >>= 1) {
        if (t < s)
            red[t] += red[t + s];
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    return red[0];
}
#endif

// Stage 1: partial[g] = sum (or sum of squares) of in[g * chunk, min(n, (g + 1) * chunk)).
// One work-group per chunk; chunk is a multiple of RD_VEC so vector loads stay in one chunk.
__kernel void flat_partials(__global float* restrict partial, const uint partial_off, // [groups]
                            __global const float* restrict in, const uint in_off,     // [n]
                            const int n, const int chunk, const int groups, const int squares) {
    partial += partial_off;
    in += in_off;
#if RD_LOCAL > 1
    __local float red[RD_LOCAL];
#endif
    // The launch has exactly `groups` work-groups: no early return ahead of the barriers (which
    // PoCL 3.1's loop vectoriser miscompiles, see layernorm.cl).
    const int g = get_group_id(0);
    const int begin = min(n, g * chunk);
    const int end = min(n, begin + chunk);
    float s = chunk_sum(in, begin, end, squares);
#if RD_LOCAL > 1
    s = group_sum(s, red);
#endif
    if (get_local_id(0) == 0)
        partial[g] = s;
}

// Stage 2, one work-group of RD_LOCAL work-items: work-item t adds partials t, t + RD_LOCAL, ...
// in order, then the fixed tree adds those; out[0] = alpha * total (+ out[0] when accumulate).
// (One work-item adding a few hundred partials alone would wait on each load in turn on a GPU.)
__kernel void flat_finish(__global float* restrict out, const uint out_off, // [1]
                          __global const float* restrict partial,
                          const uint partial_off, // [groups]
                          const int groups, const float alpha, const int accumulate) {
    out += out_off;
    partial += partial_off;
#if RD_LOCAL > 1
    __local float red[RD_LOCAL];
#endif
    const int t = get_local_id(0);
    float s = 0.f;
    for (int g = t; g < groups; g += RD_LOCAL)
        s += partial[g];
#if RD_LOCAL > 1
    s = group_sum(s, red);
#endif
    if (t == 0)
        out[0] = alpha * s + (accumulate ? out[0] : 0.f);
}

// factor[0] = min(1, max_norm / (sqrt(sumsq[0]) + 1e-6)): the gradient-clipping factor that AdamW
// multiplies into the gradient, computed where the sum of squares already is. A NaN norm gives a
// NaN factor (not 1), so a broken step shows up in the parameters instead of being hidden.
__kernel void clip_factor(__global float* restrict factor, const uint factor_off, // [1]
                          __global const float* restrict sumsq,
                          const uint sumsq_off, // [1] sum of squared gradients
                          const float max_norm) {
    factor += factor_off;
    sumsq += sumsq_off;
    if (get_global_id(0) != 0)
        return;
    const float ratio = max_norm / (sqrt(sumsq[0]) + 1e-6f);
    factor[0] = ratio >= 1.f ? 1.f : ratio;
}
