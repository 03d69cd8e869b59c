// Layer normalisation over the rows of a row-major [R, C] matrix: forward (saving mean and rstd
// per row) and backward (dx assigned; dgamma and dbeta accumulated through per-block partial sums
// in a workspace, reduced in a fixed order, so results are bit-identical run to run).
//
// Work layout: dimension 1 of the range is the row (forward) or row block (backward); dimension 0
// is LN_LOCAL work-items sharing one row. With LN_LOCAL == 1 one work-item loops over the row and
// no barrier is executed (CPU drivers run a work-group as one thread, where barriers cost); with
// LN_LOCAL > 1 the row is split over the work-group and reduced through local memory (GPUs).
// With LN_LOCAL > 1 the launch covers the rows (blocks) exactly, with a local size of 1 along
// them, so no work-item returns before a barrier: an early return ahead of barriers makes PoCL
// 3.1's loop vectoriser peel work-items and miscompile, even when the whole group returns.

#ifndef LN_LOCAL
#define LN_LOCAL 1 // work-items per row: 1, or a power of two (local-memory tree reduction)
#endif
#ifndef LN_VEC
#define LN_VEC 8 // floats per vector load along the row: 1, 2, 4, 8 or 16
#endif

#ifndef LN_PG_LY
#define LN_PG_LY 1 // parameter gradients: block slices per work-group (1 = no barrier)
#endif
#ifndef LN_PG_LX
#define LN_PG_LX 64 // parameter gradients: work-items along the columns per work-group
#endif

#define LN_CAT_(a, b) a##b
#define LN_CAT(a, b) LN_CAT_(a, b)
#if LN_VEC == 1
typedef float floatv;
#define LOADV(p) (*(p))
#define STOREV(v, p) (*(p) = (v))
#define HSUM(v) (v)
#else
typedef LN_CAT(float, LN_VEC) floatv;
#define LOADV(p) LN_CAT(vload, LN_VEC)(0, (p))
#define STOREV(v, p) LN_CAT(vstore, LN_VEC)((v), 0, (p))
#define HSUM2(v) ((v).s0 + (v).s1)
#define HSUM4(v) (HSUM2((v).lo) + HSUM2((v).hi))
#define HSUM8(v) (HSUM4((v).lo) + HSUM4((v).hi))
#define HSUM16(v) (HSUM8((v).lo) + HSUM8((v).hi))
#define HSUM(v) LN_CAT(HSUM, LN_VEC)(v)
#endif

#if LN_LOCAL > 1
// Sum of v over the work-group's dimension 0, in a fixed tree order. red: [LN_LOCAL].
float group_sum(float v, __local float* red) {
    const int t = get_local_id(0);
    red[t] = v;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (int s = LN_LOCAL / 2; s > 0; s >>= 1) {
        if (t < s)
            red[t] += red[t + s];
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    const float total = red[0];
    barrier(CLK_LOCAL_MEM_FENCE); // red is reused by the next reduction
    return total;
}
#define ROW_SUM(v) group_sum((v), red)
#else
#define ROW_SUM(v) (v)
#endif

// out = (x - mean) * rstd * gamma + beta per row; out may alias x (every element is read by the
// work-item that writes it, after the row's statistics are complete).
__kernel void layernorm_forward(__global float* out, const uint out_off,            // [R, C]
                                __global float* restrict mean, const uint mean_off, // [R]
                                __global float* restrict rstd, const uint rstd_off, // [R]
                                __global const float* x, const uint x_off,          // [R, C]
                                __global const float* restrict gamma, const uint gamma_off, // [C]
                                __global const float* restrict beta, const uint beta_off,   // [C]
                                const int R, const int C, const float eps) {
    out += out_off;
    mean += mean_off;
    rstd += rstd_off;
    x += x_off;
    gamma += gamma_off;
    beta += beta_off;
#if LN_LOCAL > 1
    __local float red[LN_LOCAL];
#endif
    const int row = get_global_id(1);
#if LN_LOCAL == 1
    if (row >= R)
        return;
#endif
    const int t = get_local_id(0);
    const int nv = C / LN_VEC; // full vectors; the last C % LN_VEC elements go one by one
    __global const float* xr = x + (size_t)row * C;
    __global float* outr = out + (size_t)row * C;

    floatv acc = 0.f;
    float tail = 0.f;
    for (int v = t; v < nv; v += LN_LOCAL)
        acc += LOADV(xr + v * LN_VEC);
    for (int c = nv * LN_VEC + t; c < C; c += LN_LOCAL)
        tail += xr[c];
    const float mu = ROW_SUM(HSUM(acc) + tail) / (float)C;

    // Second pass over the (cache-resident) row: the centred sum of squares does not lose the
    // variance to cancellation the way E[x^2] - E[x]^2 does.
    acc = 0.f;
    tail = 0.f;
    for (int v = t; v < nv; v += LN_LOCAL) {
        const floatv d = LOADV(xr + v * LN_VEC) - mu;
        acc += d * d;
    }
    for (int c = nv * LN_VEC + t; c < C; c += LN_LOCAL) {
        const float d = xr[c] - mu;
        tail += d * d;
    }
    const float rs = rsqrt(ROW_SUM(HSUM(acc) + tail) / (float)C + eps);

    for (int v = t; v < nv; v += LN_LOCAL) {
        const int c = v * LN_VEC;
        const floatv y = (LOADV(xr + c) - mu) * rs * LOADV(gamma + c) + LOADV(beta + c);
        STOREV(y, outr + c);
    }
    for (int c = nv * LN_VEC + t; c < C; c += LN_LOCAL)
        outr[c] = (xr[c] - mu) * rs * gamma[c] + beta[c];
    if (t == 0) {
        mean[row] = mu;
        rstd[row] = rs;
    }
}

// dx = rstd * (g - mean(g) - xhat * mean(g * xhat)) with g = dy * gamma, xhat = (x - mean) * rstd.
// Work-group b handles rows [b * rows_per_block, (b + 1) * rows_per_block) in order and writes the
// block's sums of dy * xhat and dy into partial; layernorm_param_grads adds them up. dx may alias
// dy.
__kernel void layernorm_backward(__global float* dx, const uint dx_off, // [R, C] assigned
                                 __global float* restrict partial,
                                 const uint partial_off,                      // [2, nblocks, C]
                                 __global const float* dy, const uint dy_off, // [R, C]
                                 __global const float* restrict x, const uint x_off,       // [R, C]
                                 __global const float* restrict mean, const uint mean_off, // [R]
                                 __global const float* restrict rstd, const uint rstd_off, // [R]
                                 __global const float* restrict gamma, const uint gamma_off, // [C]
                                 const int R, const int C, const int rows_per_block) {
    dx += dx_off;
    partial += partial_off;
    dy += dy_off;
    x += x_off;
    mean += mean_off;
    rstd += rstd_off;
    gamma += gamma_off;
#if LN_LOCAL > 1
    __local float red[LN_LOCAL];
#endif
    const int block = get_global_id(1);
    const int nblocks = (R + rows_per_block - 1) / rows_per_block;
#if LN_LOCAL == 1
    if (block >= nblocks)
        return;
#endif
    const int t = get_local_id(0);
    const int nv = C / LN_VEC;
    const int r0 = block * rows_per_block;
    const int r1 = min(R, r0 + rows_per_block);
    // Each work-item owns the same columns in every row, so its partial entries are its own.
    __global float* pg = partial + (size_t)block * C;             // block's sum of dy * xhat
    __global float* pb = partial + (size_t)(nblocks + block) * C; // block's sum of dy

    for (int row = r0; row < r1; ++row) {
        const float mu = mean[row], rs = rstd[row];
        __global const float* xr = x + (size_t)row * C;
        __global const float* dyr = dy + (size_t)row * C;
        __global float* dxr = dx + (size_t)row * C;

        floatv acc_g = 0.f, acc_gx = 0.f;
        float tail_g = 0.f, tail_gx = 0.f;
        for (int v = t; v < nv; v += LN_LOCAL) {
            const int c = v * LN_VEC;
            const floatv g = LOADV(dyr + c) * LOADV(gamma + c);
            acc_g += g;
            acc_gx += g * ((LOADV(xr + c) - mu) * rs);
        }
        for (int c = nv * LN_VEC + t; c < C; c += LN_LOCAL) {
            const float g = dyr[c] * gamma[c];
            tail_g += g;
            tail_gx += g * ((xr[c] - mu) * rs);
        }
        const float mean_g = ROW_SUM(HSUM(acc_g) + tail_g) / (float)C;
        const float mean_gx = ROW_SUM(HSUM(acc_gx) + tail_gx) / (float)C;

        const int first = row == r0;
        for (int v = t; v < nv; v += LN_LOCAL) {
            const int c = v * LN_VEC;
            const floatv d = LOADV(dyr + c);
            const floatv xhat = (LOADV(xr + c) - mu) * rs;
            const floatv sg = first ? d * xhat : LOADV(pg + c) + d * xhat;
            const floatv sb = first ? d : LOADV(pb + c) + d;
            STOREV(sg, pg + c);
            STOREV(sb, pb + c);
            STOREV(rs * (d * LOADV(gamma + c) - mean_g - xhat * mean_gx), dxr + c);
        }
        for (int c = nv * LN_VEC + t; c < C; c += LN_LOCAL) {
            const float d = dyr[c];
            const float xhat = (xr[c] - mu) * rs;
            pg[c] = first ? d * xhat : pg[c] + d * xhat;
            pb[c] = first ? d : pb[c] + d;
            dxr[c] = rs * (d * gamma[c] - mean_g - xhat * mean_gx);
        }
    }
}

// dgamma += sum over blocks of the dy * xhat partials, dbeta += the same for dy. Work-item
// (x, y) of a (LN_PG_LX, LN_PG_LY) group owns LN_VEC columns and adds blocks y, y + LN_PG_LY, ...
// in order; the LN_PG_LY slices are then added in order 0, 1, ... (GPUs need the slices: a few
// hundred blocks summed by one thread each would serialise on memory latency).
__kernel void layernorm_param_grads(__global float* restrict dgamma,
                                    const uint dgamma_off, // [C] accumulated
                                    __global float* restrict dbeta,
                                    const uint dbeta_off, // [C] accumulated
                                    __global const float* restrict partial,
                                    const uint partial_off, // [2, nblocks, C]
                                    const int nblocks, const int C) {
    dgamma += dgamma_off;
    dbeta += dbeta_off;
    partial += partial_off;
#if LN_PG_LY > 1
    __local floatv red_g[LN_PG_LY][LN_PG_LX], red_b[LN_PG_LY][LN_PG_LX];
#endif
    const int c0 = get_global_id(0) * LN_VEC;
    const int ly = get_local_id(1);
    __global const float* pg = partial;
    __global const float* pb = partial + (size_t)nblocks * C;
    const int full = c0 + LN_VEC <= C;
    floatv sg = 0.f, sb = 0.f;
    if (full) {
        for (int b = ly; b < nblocks; b += LN_PG_LY) {
            sg += LOADV(pg + (size_t)b * C + c0);
            sb += LOADV(pb + (size_t)b * C + c0);
        }
    } else if (c0 < C) {
        // The last partial vector: through private arrays (no run-time vector indexing).
        float ag[LN_VEC], ab[LN_VEC];
        for (int j = 0; j < LN_VEC; ++j)
            ag[j] = ab[j] = 0.f;
        for (int b = ly; b < nblocks; b += LN_PG_LY)
            for (int j = 0; c0 + j < C; ++j) {
                ag[j] += pg[(size_t)b * C + c0 + j];
                ab[j] += pb[(size_t)b * C + c0 + j];
            }
        sg = LOADV(ag);
        sb = LOADV(ab);
    }
#if LN_PG_LY > 1
    // Every work-item reaches the barrier, including those past the last column.
    const int lx = get_local_id(0);
    red_g[ly][lx] = sg;
    red_b[ly][lx] = sb;
    barrier(CLK_LOCAL_MEM_FENCE);
    if (ly != 0)
        return;
    for (int s = 1; s < LN_PG_LY; ++s) {
        sg += red_g[s][lx];
        sb += red_b[s][lx];
    }
#endif
    if (full) {
        STOREV(LOADV(dgamma + c0) + sg, dgamma + c0);
        STOREV(LOADV(dbeta + c0) + sb, dbeta + c0);
    } else if (c0 < C) {
        float ag[LN_VEC], ab[LN_VEC];
        STOREV(sg, ag);
        STOREV(sb, ab);
        for (int j = 0; c0 + j < C; ++j) {
            dgamma[c0 + j] += ag[j];
            dbeta[c0 + j] += ab[j];
        }
    }
}
