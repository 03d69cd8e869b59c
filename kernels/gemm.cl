// GEMM: C[b] = epi(alpha * op(A[b]) * op(B[b]) + beta * C[b] (+ bias)), row-major, f32.
//
// Two compute paths share one epilogue and one panel-packing step:
//  * gemm_reg (CPUs, PoCL): every work-item owns an MR x NR register tile held as float vectors
//    along N, so the inner loop is MR broadcasts of A times NV vectors of B (AVX-512: one FMA
//    per zmm). A is read in place (row-major) or from packed panels; B always from packed panels
//    [K][NR], which makes the inner loop stream and pads the N tail with zeros.
//  * gemm_tiled (GPUs): a work-group stages KWG-deep slices of packed A and B panels in __local
//    memory and every work-item accumulates an (MWG/MDIMC) x (NWG/NDIMC) tile in registers.
// The packing kernels take care of transposes, leading dimensions and batch strides, so the
// compute kernels see one layout. Tunables are -D defines set from GemmParams (runtime/ops/gemm.*).

#ifndef GEMM_TILED
#define GEMM_TILED 0 // 1: packs for gemm_tiled (panel widths MWG/NWG, K padded to KWG)
#endif
#ifndef GEMM_MR
#define GEMM_MR 12 // gemm_reg: rows of the register tile
#endif
#ifndef GEMM_VW
#define GEMM_VW 16 // gemm_reg: float vector width along N (16 = one AVX-512 register)
#endif
#ifndef GEMM_NV
#define GEMM_NV 2 // gemm_reg: vectors per tile row, so the tile has NR = VW * NV columns
#endif
#ifndef GEMM_MWG
#define GEMM_MWG 64 // gemm_tiled: rows of C per work-group
#endif
#ifndef GEMM_NWG
#define GEMM_NWG 64 // gemm_tiled: columns of C per work-group
#endif
#ifndef GEMM_KWG
#define GEMM_KWG 16 // gemm_tiled: depth of the K slice staged in local memory
#endif
#ifndef GEMM_MDIMC
#define GEMM_MDIMC 16 // gemm_tiled: work-items along M (local dimension 1)
#endif
#ifndef GEMM_NDIMC
#define GEMM_NDIMC 16 // gemm_tiled: work-items along N (local dimension 0, contiguous in C)
#endif

#define GEMM_CAT2(a, b) a##b
#define GEMM_CAT(a, b) GEMM_CAT2(a, b)
#define GEMM_NR (GEMM_VW * GEMM_NV)
#define VECF GEMM_CAT(float, GEMM_VW)
#define VLOADF GEMM_CAT(vload, GEMM_VW)
#define VSTOREF GEMM_CAT(vstore, GEMM_VW)

#if GEMM_TILED
#define GEMM_PANEL_A GEMM_MWG
#define GEMM_PANEL_B GEMM_NWG
#else
#define GEMM_PANEL_A GEMM_MR
#define GEMM_PANEL_B GEMM_NR
#endif

// Epilogue flags (runtime, uniform over the launch).
#define GEMM_EPI_BIAS 1 // add bias[n]
#define GEMM_EPI_GELU 2 // apply GELU last
#define GEMM_EPI_PRE 4  // store the value before GELU in pre

// GELU, tanh approximation, written as x * sigmoid(2u) = x / (1 + exp(-2u)) with
// u = sqrt(2/pi) (x + 0.044715 x^3): equal to 0.5 x (1 + tanh(u)) in exact arithmetic, but it does
// not cancel for large negative x (some drivers' tanh saturates short of -1), and it is the same
// expression as kernels/activation.cl, so the fused epilogue and the standalone op agree.
float gemm_gelu(const float x) {
    const float u = 0.7978845608028654f * fma(0.044715f * x, x * x, x); // sqrt(2/pi) (...)
    return x / (1.0f + exp(-2.0f * u));
}

VECF gemm_gelu_v(const VECF x) {
    const VECF u = 0.7978845608028654f * fma(0.044715f * x, x * x, x);
    return x / (1.0f + exp(-2.0f * u));
}

// ---------------------------------------------------------------------------------------------
// Packing. op(X) is viewed as P x K (P = M for A, N for B) with element (p, k) at
// src[p * sp + k * sk]; it is copied to panels dst[panel][kp][W] for kp < Kp, with zeros for
// p >= P and k >= K. "pc" kernels serve sources whose panel dimension is contiguous (sp = 1),
// "kc" kernels those whose K dimension is contiguous (sk = 1).

// One work-item copies one panel row (W contiguous source floats): global (panels, Kp, batch).
void gemm_pack_pc(__global const float* restrict src, __global float* restrict dst, const int W,
                  const int P, const int K, const int Kp, const int sk,
                  const int src_batch_stride) {
    const int panel = get_global_id(0), k = get_global_id(1), b = get_global_id(2);
    const int panels = (P + W - 1) / W;
    if (panel >= panels || k >= Kp)
        return;
    const int p0 = panel * W;
    __global float* d = dst + ((long)b * panels + panel) * Kp * W + (long)k * W;
    __global const float* s = src + (long)b * src_batch_stride + (long)k * sk + p0;
    if (k < K && p0 + W <= P) {
        // Whole float4s where the width allows (every panel width the defaults use).
        const int w4 = W & ~3;
        for (int j = 0; j < w4; j += 4)
            vstore4(vload4(0, s + j), 0, d + j);
        for (int j = w4; j < W; ++j)
            d[j] = s[j];
    } else {
        for (int j = 0; j < W; ++j)
            d[j] = (k < K && p0 + j < P) ? s[j] : 0.0f;
    }
}

// One work-item copies one k of a panel, reading W strided floats; neighbouring work-items
// read neighbouring k, so loads coalesce (GPUs) or vectorise across work-items (PoCL):
// global (Kp, panels, batch).
void gemm_pack_kc(__global const float* restrict src, __global float* restrict dst, const int W,
                  const int P, const int K, const int Kp, const int sp,
                  const int src_batch_stride) {
    const int k = get_global_id(0), panel = get_global_id(1), b = get_global_id(2);
    const int panels = (P + W - 1) / W;
    if (panel >= panels || k >= Kp)
        return;
    const int p0 = panel * W;
    __global float* d = dst + ((long)b * panels + panel) * Kp * W + (long)k * W;
    __global const float* s = src + (long)b * src_batch_stride + (long)p0 * sp + k;
    for (int j = 0; j < W; ++j)
        d[j] = (k < K && p0 + j < P) ? s[(long)j * sp] : 0.0f;
}

// The same copy for panel widths that are multiples of 16, by 16 x 16 blocks transposed in
// registers: one work-item loads 16 source rows of 16 consecutive k and stores 16 panel rows of
// 16 consecutive p. Four rounds of "even halves | odd halves" interleaving transpose a 16 x 16
// block (each output vector is one two-source permute on AVX-512), which beats 256 strided
// scalar stores. Edge blocks fall back to element copies: global (P/16 blocks, Kp/16, batch).
void gemm_pack_kc16(__global const float* restrict src, __global float* restrict dst, const int W,
                    const int P, const int K, const int Kp, const int sp,
                    const int src_batch_stride) {
    const int jb = get_global_id(0), kb = get_global_id(1), b = get_global_id(2);
    const int panels = (P + W - 1) / W, per_panel = W / 16;
    if (jb >= panels * per_panel || kb * 16 >= Kp)
        return;
    const int panel = jb / per_panel, j0 = (jb - panel * per_panel) * 16;
    const int p0 = panel * W + j0, k0 = kb * 16;
    __global float* d = dst + ((long)b * panels + panel) * Kp * W + (long)k0 * W + j0;
    __global const float* s = src + (long)b * src_batch_stride + (long)p0 * sp + k0;
    if (p0 + 16 <= P && k0 + 16 <= K) {
        float16 x[16], y[16];
#pragma unroll
        for (int j = 0; j < 16; ++j)
            x[j] = vload16(0, s + (long)j * sp);
#pragma unroll
        for (int round = 0; round < 4; ++round) {
#pragma unroll
            for (int i = 0; i < 8; ++i) {
                y[i] = (float16)(x[2 * i].even, x[2 * i + 1].even);
                y[8 + i] = (float16)(x[2 * i].odd, x[2 * i + 1].odd);
            }
#pragma unroll
            for (int i = 0; i < 16; ++i)
                x[i] = y[i];
        }
#pragma unroll
        for (int kk = 0; kk < 16; ++kk)
            vstore16(x[kk], 0, d + (long)kk * W);
    } else {
        for (int kk = 0; kk < 16 && k0 + kk < Kp; ++kk)
            for (int j = 0; j < 16; ++j)
                d[(long)kk * W + j] = (k0 + kk < K && p0 + j < P) ? s[(long)j * sp + kk] : 0.0f;
    }
}

__kernel void gemm_pack_a_pc(__global const float* restrict src,
                             const uint src_off, // A[b] stored [K][lda] (trans_a)
                             __global float* restrict dst,
                             const uint dst_off, // [batch][panels][Kp][PANEL_A]
                             const int M, const int K, const int Kp, const int lda,
                             const int src_batch_stride) {
    src += src_off;
    dst += dst_off;
    gemm_pack_pc(src, dst, GEMM_PANEL_A, M, K, Kp, lda, src_batch_stride);
}

__kernel void
gemm_pack_a_kc(__global const float* restrict src, const uint src_off, // A[b] stored [M][lda]
               __global float* restrict dst, const uint dst_off, // [batch][panels][Kp][PANEL_A]
               const int M, const int K, const int Kp, const int lda, const int src_batch_stride) {
    src += src_off;
    dst += dst_off;
    gemm_pack_kc(src, dst, GEMM_PANEL_A, M, K, Kp, lda, src_batch_stride);
}

__kernel void gemm_pack_a_kc16(__global const float* restrict src,
                               const uint src_off, // A[b] stored [M][lda]
                               __global float* restrict dst,
                               const uint dst_off, // [batch][panels][Kp][PANEL_A]
                               const int M, const int K, const int Kp, const int lda,
                               const int src_batch_stride) {
    src += src_off;
    dst += dst_off;
    gemm_pack_kc16(src, dst, GEMM_PANEL_A, M, K, Kp, lda, src_batch_stride);
}

__kernel void
gemm_pack_b_pc(__global const float* restrict src, const uint src_off, // B[b] stored [K][ldb]
               __global float* restrict dst, const uint dst_off, // [batch][panels][Kp][PANEL_B]
               const int N, const int K, const int Kp, const int ldb, const int src_batch_stride) {
    src += src_off;
    dst += dst_off;
    gemm_pack_pc(src, dst, GEMM_PANEL_B, N, K, Kp, ldb, src_batch_stride);
}

__kernel void gemm_pack_b_kc(__global const float* restrict src,
                             const uint src_off, // B[b] stored [N][ldb] (trans_b)
                             __global float* restrict dst,
                             const uint dst_off, // [batch][panels][Kp][PANEL_B]
                             const int N, const int K, const int Kp, const int ldb,
                             const int src_batch_stride) {
    src += src_off;
    dst += dst_off;
    gemm_pack_kc(src, dst, GEMM_PANEL_B, N, K, Kp, ldb, src_batch_stride);
}

__kernel void gemm_pack_b_kc16(__global const float* restrict src,
                               const uint src_off, // B[b] stored [N][ldb]
                               __global float* restrict dst,
                               const uint dst_off, // [batch][panels][Kp][PANEL_B]
                               const int N, const int K, const int Kp, const int ldb,
                               const int src_batch_stride) {
    src += src_off;
    dst += dst_off;
    gemm_pack_kc16(src, dst, GEMM_PANEL_B, N, K, Kp, ldb, src_batch_stride);
}

// ---------------------------------------------------------------------------------------------
// Epilogue of one element: alpha * acc (+ beta * C) (+ bias), then GELU. C is not read when
// beta == 0, so it may hold anything (even NaN) on entry, as in BLAS.
void gemm_store1(__global float* c, __global float* pre, __global const float* bias, const long idx,
                 const int n, const float acc, const float alpha, const float beta,
                 const int flags) {
    float v = alpha * acc;
    if (beta != 0.0f)
        v = fma(beta, c[idx], v);
    if (flags & GEMM_EPI_BIAS)
        v += bias[n];
    if (flags & GEMM_EPI_GELU) {
        if (flags & GEMM_EPI_PRE)
            pre[idx] = v;
        v = gemm_gelu(v);
    }
    c[idx] = v;
}

// ---------------------------------------------------------------------------------------------
// Register-blocked path. Work-item (t, 0, b) computes the tile (mt, nt) = gemm_tile_of(t): rows
// mt*MR.. and columns nt*NR.. of C[b].
void gemm_reg_tile(const int a_packed, __global const float* restrict A,
                   __global const float* restrict Bp, __global float* C,
                   __global const float* restrict bias, __global float* pre, const int M,
                   const int N, const int K, const int lda, const int ldc, const int a_stride,
                   const int b_stride, const int c_stride, const float alpha, const float beta,
                   const int flags, const int nt, const int mt, const int b) {
    const int m0 = mt * GEMM_MR, n0 = nt * GEMM_NR;
    if (m0 >= M || n0 >= N)
        return;
    __global const float* bp = Bp + (long)b * b_stride + (long)nt * K * GEMM_NR;

    VECF acc[GEMM_MR][GEMM_NV];
#pragma unroll
    for (int r = 0; r < GEMM_MR; ++r)
#pragma unroll
        for (int v = 0; v < GEMM_NV; ++v)
            acc[r][v] = (VECF)(0.0f);

    if (a_packed) {
        // Panels [K][MR]: the MR values of one k are adjacent.
        __global const float* ap = A + (long)b * a_stride + (long)mt * K * GEMM_MR;
        for (int k = 0; k < K; ++k) {
            VECF bv[GEMM_NV];
#pragma unroll
            for (int v = 0; v < GEMM_NV; ++v)
                bv[v] = VLOADF(v, bp);
#pragma unroll
            for (int r = 0; r < GEMM_MR; ++r) {
                const VECF av = (VECF)(ap[r]);
#pragma unroll
                for (int v = 0; v < GEMM_NV; ++v)
                    acc[r][v] = fma(av, bv[v], acc[r][v]);
            }
            ap += GEMM_MR;
            bp += GEMM_NR;
        }
    } else {
        // Row-major A read in place; rows past M repeat row M-1 (computed, never stored).
        __global const float* ar[GEMM_MR];
#pragma unroll
        for (int r = 0; r < GEMM_MR; ++r)
            ar[r] = A + (long)b * a_stride + (long)min(m0 + r, M - 1) * lda;
        for (int k = 0; k < K; ++k) {
            VECF bv[GEMM_NV];
#pragma unroll
            for (int v = 0; v < GEMM_NV; ++v)
                bv[v] = VLOADF(v, bp);
#pragma unroll
            for (int r = 0; r < GEMM_MR; ++r) {
                const VECF av = (VECF)(ar[r][k]);
#pragma unroll
                for (int v = 0; v < GEMM_NV; ++v)
                    acc[r][v] = fma(av, bv[v], acc[r][v]);
            }
            bp += GEMM_NR;
        }
    }

    __global float* cb = C + (long)b * c_stride;
    __global float* pb = pre + (long)b * c_stride;
    const int rows = min(GEMM_MR, M - m0);
    if (n0 + GEMM_NR <= N) {
#pragma unroll
        for (int r = 0; r < GEMM_MR; ++r) {
            if (r < rows) {
                const long row = (long)(m0 + r) * ldc + n0;
#pragma unroll
                for (int v = 0; v < GEMM_NV; ++v) {
                    VECF x = alpha * acc[r][v];
                    if (beta != 0.0f)
                        x = fma((VECF)(beta), VLOADF(v, cb + row), x);
                    if (flags & GEMM_EPI_BIAS)
                        x += VLOADF(v, bias + n0);
                    if (flags & GEMM_EPI_GELU) {
                        if (flags & GEMM_EPI_PRE)
                            VSTOREF(x, v, pb + row);
                        x = gemm_gelu_v(x);
                    }
                    VSTOREF(x, v, cb + row);
                }
            }
        }
    } else {
        // The last column tile: spill the row to private memory and store what is inside N.
        // Rows are unrolled with constant indices so acc stays in registers.
        const int cols = N - n0;
#pragma unroll
        for (int r = 0; r < GEMM_MR; ++r) {
            if (r < rows) {
                float t[GEMM_NR];
#pragma unroll
                for (int v = 0; v < GEMM_NV; ++v)
                    VSTOREF(acc[r][v], v, t);
                const long row = (long)(m0 + r) * ldc + n0;
                for (int j = 0; j < cols; ++j)
                    gemm_store1(cb, pb, bias, row + j, n0 + j, t[j], alpha, beta, flags);
            }
        }
    }
}

// Tile order. PoCL runs work-groups in order of their linear id, each thread taking chunks of
// consecutive ids, so the order decides what stays in cache: tiles come in groups of group_m
// row tiles; inside a group the row tile changes fastest, so a packed B panel is reused from L1/L2
// by group_m tiles in a row while the group's rows of A (sized to fit L2) are reused by every
// column tile. group_m = 1 walks along rows of C, group_m >= the row-tile count down columns.
void gemm_tile_of(const int t, const int tiles_m, const int tiles_n, const int group_m, int* mt,
                  int* nt) {
    const int per_group = group_m * tiles_n;
    const int g = t / per_group;
    const int base = g * group_m;
    const int rows = min(group_m, tiles_m - base);
    const int r = t - g * per_group;
    *nt = r / rows;
    *mt = base + r % rows;
}

#define GEMM_REG_ARGS                                                                              \
    __global const float *restrict A, const uint A_off, __global const float *restrict Bp,         \
        const uint Bp_off, __global float *C, const uint C_off,                                    \
        __global const float *restrict bias, const uint bias_off, __global float *pre,             \
        const uint pre_off, const int M, const int N, const int K, const int lda, const int ldc,   \
        const int a_stride, const int b_stride, const int c_stride, const float alpha,             \
        const float beta, const int flags, const int group_m
#define GEMM_REG_VIEWS                                                                             \
    A += A_off;                                                                                    \
    Bp += Bp_off;                                                                                  \
    C += C_off;                                                                                    \
    bias += bias_off;                                                                              \
    pre += pre_off

// A[b] row-major [M][lda] read in place (a_stride: elements between batch items, 0 = shared).
// Bp: [batch_b][N/NR panels][K][NR] (b_stride elements per item, 0 = shared); C, pre: [M][ldc]
// per item at c_stride; bias: [N].
__kernel void gemm_reg_direct(GEMM_REG_ARGS) {
    GEMM_REG_VIEWS;
    const int tiles_m = (M + GEMM_MR - 1) / GEMM_MR, tiles_n = (N + GEMM_NR - 1) / GEMM_NR;
    const int t = get_global_id(0);
    if (t >= tiles_m * tiles_n)
        return;
    int mt, nt;
    gemm_tile_of(t, tiles_m, tiles_n, group_m, &mt, &nt);
    gemm_reg_tile(0, A, Bp, C, bias, pre, M, N, K, lda, ldc, a_stride, b_stride, c_stride, alpha,
                  beta, flags, nt, mt, get_global_id(2));
}

// The same with A packed: [batch_a][M/MR panels][K][MR] (lda unused).
__kernel void gemm_reg_packed(GEMM_REG_ARGS) {
    GEMM_REG_VIEWS;
    const int tiles_m = (M + GEMM_MR - 1) / GEMM_MR, tiles_n = (N + GEMM_NR - 1) / GEMM_NR;
    const int t = get_global_id(0);
    if (t >= tiles_m * tiles_n)
        return;
    int mt, nt;
    gemm_tile_of(t, tiles_m, tiles_n, group_m, &mt, &nt);
    gemm_reg_tile(1, A, Bp, C, bias, pre, M, N, K, lda, ldc, a_stride, b_stride, c_stride, alpha,
                  beta, flags, nt, mt, get_global_id(2));
}

// ---------------------------------------------------------------------------------------------
// Local-memory tiled path (GPUs). Ap: [batch_a][M/MWG panels][Kp][MWG], Bp: [batch_b][N/NWG
// panels][Kp][NWG], Kp a multiple of KWG, both zero-padded, so the tile loads need no bounds
// checks and read KWG*MWG contiguous floats (coalesced). Work-item (tn, tm) owns the rows
// tm + i*MDIMC and columns tn + j*NDIMC of the work-group tile: strided ownership keeps
// neighbouring work-items on neighbouring local-memory words and C addresses.
#define GEMM_MWI (GEMM_MWG / GEMM_MDIMC)
#define GEMM_NWI (GEMM_NWG / GEMM_NDIMC)

__kernel __attribute__((reqd_work_group_size(GEMM_NDIMC, GEMM_MDIMC, 1))) void
gemm_tiled(__global const float* restrict Ap, const uint Ap_off, __global const float* restrict Bp,
           const uint Bp_off, __global float* C, const uint C_off,   // [batch][M][ldc] at c_stride
           __global const float* restrict bias, const uint bias_off, // [N]
           __global float* pre, const uint pre_off,                  // like C
           const int M, const int N, const int Kp, const int ldc, const int a_stride,
           const int b_stride, const int c_stride, const float alpha, const float beta,
           const int flags) {
    Ap += Ap_off;
    Bp += Bp_off;
    C += C_off;
    bias += bias_off;
    pre += pre_off;
    __local float as[GEMM_KWG * GEMM_MWG];
    __local float bs[GEMM_KWG * GEMM_NWG];
    const int tn = get_local_id(0), tm = get_local_id(1);
    const int nt = get_group_id(0), mt = get_group_id(1), b = get_group_id(2);
    const int tid = tm * GEMM_NDIMC + tn;
    __global const float* ap = Ap + (long)b * a_stride + (long)mt * Kp * GEMM_MWG;
    __global const float* bp = Bp + (long)b * b_stride + (long)nt * Kp * GEMM_NWG;

    float acc[GEMM_MWI][GEMM_NWI];
#pragma unroll
    for (int i = 0; i < GEMM_MWI; ++i)
#pragma unroll
        for (int j = 0; j < GEMM_NWI; ++j)
            acc[i][j] = 0.0f;

    for (int k0 = 0; k0 < Kp; k0 += GEMM_KWG) {
        barrier(CLK_LOCAL_MEM_FENCE);
        for (int i = tid; i < GEMM_KWG * GEMM_MWG; i += GEMM_MDIMC * GEMM_NDIMC)
            as[i] = ap[i];
        for (int i = tid; i < GEMM_KWG * GEMM_NWG; i += GEMM_MDIMC * GEMM_NDIMC)
            bs[i] = bp[i];
        barrier(CLK_LOCAL_MEM_FENCE);
        ap += GEMM_KWG * GEMM_MWG;
        bp += GEMM_KWG * GEMM_NWG;
#pragma unroll
        for (int kk = 0; kk < GEMM_KWG; ++kk) {
            float av[GEMM_MWI], bv[GEMM_NWI];
#pragma unroll
            for (int i = 0; i < GEMM_MWI; ++i)
                av[i] = as[kk * GEMM_MWG + tm + i * GEMM_MDIMC];
#pragma unroll
            for (int j = 0; j < GEMM_NWI; ++j)
                bv[j] = bs[kk * GEMM_NWG + tn + j * GEMM_NDIMC];
#pragma unroll
            for (int i = 0; i < GEMM_MWI; ++i)
#pragma unroll
                for (int j = 0; j < GEMM_NWI; ++j)
                    acc[i][j] = fma(av[i], bv[j], acc[i][j]);
        }
    }

    __global float* cb = C + (long)b * c_stride;
    __global float* pb = pre + (long)b * c_stride;
#pragma unroll
    for (int i = 0; i < GEMM_MWI; ++i) {
        const int m = mt * GEMM_MWG + tm + i * GEMM_MDIMC;
#pragma unroll
        for (int j = 0; j < GEMM_NWI; ++j) {
            const int n = nt * GEMM_NWG + tn + j * GEMM_NDIMC;
            if (m < M && n < N)
                gemm_store1(cb, pb, bias, (long)m * ldc + n, n, acc[i][j], alpha, beta, flags);
        }
    }
}
