// Row-wise softmax of a row-major [R, C] matrix, forward and backward, numerically stable (the row
// maximum is subtracted before exponentiating).
//
// Work layout as in layernorm.cl: dimension 1 of the range is the row, dimension 0 is SM_LOCAL
// work-items sharing it. SM_LOCAL == 1: one work-item loops over the row, no barriers (CPUs);
// SM_LOCAL > 1: local-memory tree reductions (GPUs). With SM_LOCAL > 1 the launch covers the rows
// exactly (local size 1 along them), so no work-item returns before a barrier: an early return
// ahead of barriers makes PoCL 3.1's loop vectoriser peel work-items and miscompile (out-of-bounds
// gathers), even when the whole group would return together.
// Every element is read and written by the same work-item in every pass, and all reads of the
// whole row happen before the reduction that precedes the first write, so the output may alias
// the input.

#ifndef SM_LOCAL
#define SM_LOCAL 1 // work-items per row: 1, or a power of two (local-memory tree reduction)
#endif
#ifndef SM_VEC
#define SM_VEC 8 // floats per vector load along the row: 1, 2, 4, 8 or 16
#endif

#define SM_CAT_(a, b) a##b
#define SM_CAT(a, b) SM_CAT_(a, b)
#if SM_VEC == 1
typedef float floatv;
#define LOADV(p) (*(p))
#define STOREV(v, p) (*(p) = (v))
#define HSUM(v) (v)
#define HMAX(v) (v)
#else
typedef SM_CAT(float, SM_VEC) floatv;
#define LOADV(p) SM_CAT(vload, SM_VEC)(0, (p))
#define STOREV(v, p) SM_CAT(vstore, SM_VEC)((v), 0, (p))
#define HSUM2(v) ((v).s0 + (v).s1)
#define HSUM4(v) (HSUM2((v).lo) + HSUM2((v).hi))
#define HSUM8(v) (HSUM4((v).lo) + HSUM4((v).hi))
#define HSUM16(v) (HSUM8((v).lo) + HSUM8((v).hi))
#define HSUM(v) SM_CAT(HSUM, SM_VEC)(v)
#define HMAX2(v) fmax((v).s0, (v).s1)
#define HMAX4(v) fmax(HMAX2((v).lo), HMAX2((v).hi))
#define HMAX8(v) fmax(HMAX4((v).lo), HMAX4((v).hi))
#define HMAX16(v) fmax(HMAX8((v).lo), HMAX8((v).hi))
#define HMAX(v) SM_CAT(HMAX, SM_VEC)(v)
#endif

#if SM_LOCAL > 1
// Sum or maximum of v over the work-group's dimension 0 in a fixed tree order. red: [SM_LOCAL].
float group_reduce(float v, __local float* red, const int is_max) {
    const int t = get_local_id(0);
    red[t] = v;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (int s = SM_LOCAL / 2; s > 0; s >>= 1) {
        if (t < s)
            red[t] = is_max ? fmax(red[t], red[t + s]) : red[t] + red[t + s];
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    const float total = red[0];
    barrier(CLK_LOCAL_MEM_FENCE); // red is reused by the next reduction
    return total;
}
#define ROW_SUM(v) group_reduce((v), red, 0)
#define ROW_MAX(v) group_reduce((v), red, 1)
#else
#define ROW_SUM(v) (v)
#define ROW_MAX(v) (v)
#endif

// out[r, :] = softmax(scale * in[r, :]). Elements equal to -inf give 0; a row that is entirely
// -inf (fully masked) gives zeros rather than NaN.
__kernel void softmax_forward(__global float* out, const uint out_off,     // [R, C]
                              __global const float* in, const uint in_off, // [R, C]
                              const int R, const int C, const float scale) {
    out += out_off;
    in += in_off;
#if SM_LOCAL > 1
    __local float red[SM_LOCAL];
#endif
    const int row = get_global_id(1);
#if SM_LOCAL == 1
    if (row >= R)
        return;
#endif
    const int t = get_local_id(0);
    const int nv = C / SM_VEC;
    __global const float* inr = in + (size_t)row * C;
    __global float* outr = out + (size_t)row * C;

    floatv vmax = -INFINITY;
    float tmax = -INFINITY;
    for (int v = t; v < nv; v += SM_LOCAL)
        vmax = fmax(vmax, scale * LOADV(inr + v * SM_VEC));
    for (int c = nv * SM_VEC + t; c < C; c += SM_LOCAL)
        tmax = fmax(tmax, scale * inr[c]);
    float m = ROW_MAX(fmax(HMAX(vmax), tmax));
    if (m == -INFINITY)
        m = 0.f; // fully masked row: exp(-inf - 0) = 0 everywhere instead of exp(NaN)

    // The exponentials go to out and are rescaled in place, so exp runs once per element.
    floatv vsum = 0.f;
    float tsum = 0.f;
    for (int v = t; v < nv; v += SM_LOCAL) {
        const floatv e = exp(scale * LOADV(inr + v * SM_VEC) - m);
        STOREV(e, outr + v * SM_VEC);
        vsum += e;
    }
    for (int c = nv * SM_VEC + t; c < C; c += SM_LOCAL) {
        const float e = exp(scale * inr[c] - m);
        outr[c] = e;
        tsum += e;
    }
    const float total = ROW_SUM(HSUM(vsum) + tsum);
    const float inv = total > 0.f ? 1.f / total : 0.f;
    for (int v = t; v < nv; v += SM_LOCAL)
        STOREV(LOADV(outr + v * SM_VEC) * inv, outr + v * SM_VEC);
    for (int c = nv * SM_VEC + t; c < C; c += SM_LOCAL)
        outr[c] *= inv;
}

// d_in[r, c] = scale * out[r, c] * (d_out[r, c] - sum_j d_out[r, j] * out[r, j]); d_in may alias
// d_out.
__kernel void softmax_backward(__global float* d_in, const uint d_in_off,         // [R, C] assigned
                               __global const float* d_out, const uint d_out_off, // [R, C]
                               __global const float* restrict out,
                               const uint out_off, // [R, C] forward output
                               const int R, const int C, const float scale) {
    d_in += d_in_off;
    d_out += d_out_off;
    out += out_off;
#if SM_LOCAL > 1
    __local float red[SM_LOCAL];
#endif
    const int row = get_global_id(1);
#if SM_LOCAL == 1
    if (row >= R)
        return;
#endif
    const int t = get_local_id(0);
    const int nv = C / SM_VEC;
    __global const float* dor = d_out + (size_t)row * C;
    __global const float* yr = out + (size_t)row * C;
    __global float* dir = d_in + (size_t)row * C;

    floatv vdot = 0.f;
    float tdot = 0.f;
    for (int v = t; v < nv; v += SM_LOCAL)
        vdot += LOADV(dor + v * SM_VEC) * LOADV(yr + v * SM_VEC);
    for (int c = nv * SM_VEC + t; c < C; c += SM_LOCAL)
        tdot += dor[c] * yr[c];
    const float dot = ROW_SUM(HSUM(vdot) + tdot);

    for (int v = t; v < nv; v += SM_LOCAL) {
        const int c = v * SM_VEC;
        STOREV(scale * LOADV(yr + c) * (LOADV(dor + c) - dot), dir + c);
    }
    for (int c = nv * SM_VEC + t; c < C; c += SM_LOCAL)
        dir[c] = scale * yr[c] * (dor[c] - dot);
}
