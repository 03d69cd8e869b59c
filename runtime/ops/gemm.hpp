// GEMM on f32 row-major matrices: four transpose combinations, strided batches, alpha/beta,
// leading dimensions and a fused bias / bias+GELU epilogue. Kernels: kernels/gemm.cl.
#pragma once

#include "runtime/context.hpp"

#include <string>
#include <vector>

namespace gcray::ops {

enum class GemmEpilogue { none, bias, bias_gelu };

struct GemmDesc {
    int M = 0, N = 0, K = 0;
    bool trans_a =
        false; // false: A stored [M, K] row-major (lda >= K); true: A stored [K, M] (lda >= M)
    bool trans_b = false; // false: B stored [K, N] (ldb >= N); true: B stored [N, K] (ldb >= K)
    int lda = 0, ldb = 0, ldc = 0; // leading dimensions in elements; 0 = tight
    int batch = 1;
    long stride_a = 0, stride_b = 0,
         stride_c = 0; // elements between batch items; 0 = the same
                       // matrix for every item (not allowed for C if batch > 1)
    float alpha = 1.f, beta = 0.f;
    GemmEpilogue epilogue = GemmEpilogue::none;
};

// Kernel tunables. Fields marked (-D) become defines of kernels/gemm.cl; the others shape the
// launch. Defaults per device come from gemm_default_params().
struct GemmParams {
    int tiled = 0; // (-D GEMM_TILED) 0: register-blocked gemm_reg (CPUs); 1: gemm_tiled (GPUs)
    // gemm_reg: each work-item owns an mr x (vw*nv) tile of C in float vectors.
    int mr = 12; // (-D GEMM_MR) rows of the register tile
    int vw = 16; // (-D GEMM_VW) vector width along N: 4, 8 or 16
    int nv = 2;  // (-D GEMM_NV) vectors per tile row
    int wg = 1;  // tiles per work-group (consecutive in tile order; PoCL runs a group as a loop)
    // Tile order: groups of group_m row tiles, row tile fastest inside a group (see gemm.cl);
    // 0 = as many as make group_m * mr rows of A fill half of l2_kib.
    int group_m = 0;
    int l2_kib = 1024;
    int pack_a = 0; // 1: pack row-major A too (transposed A is always packed)
    // Transposing packs (B^T, and row-major A when packed) by 16 x 16 register blocks instead of
    // element copies; needs panel widths that are multiples of 16 (others use element copies).
    int pack_t16 = 1;
    // gemm_tiled: a work-group computes mwg x nwg of C from kwg-deep local-memory slices with
    // mdimc x ndimc work-items.
    int mwg = 64;   // (-D GEMM_MWG)
    int nwg = 64;   // (-D GEMM_NWG)
    int kwg = 16;   // (-D GEMM_KWG)
    int mdimc = 16; // (-D GEMM_MDIMC)
    int ndimc = 16; // (-D GEMM_NDIMC)
};

// Per-device defaults (runtime/ops/gemm_tuning.cpp): the tuning database entry for this exact
// device ($GCRAY_TUNING_FILE, then the shipped runtime/tuning/devices.tuning), else the built-in
// vendor -> architecture table (PoCL/CPU tuned on an AVX-512 machine, GPUs on the tiled path).
GemmParams gemm_default_params(const DeviceInfo& device);
// Throws InvalidArgument when the parameters cannot form a valid kernel.
void validate_gemm_params(const GemmParams& p);
// The -D list kernels/gemm.cl is built with for these parameters.
std::vector<std::string> gemm_defines(const GemmParams& p);

// Elements of the workspace gemm() packs its panels into for this call shape (packed B, then
// packed A when A is packed).
std::size_t gemm_workspace_elements(const GemmDesc& d, const GemmParams& params);
std::size_t gemm_workspace_elements(const DeviceInfo& device, const GemmDesc& d);

// Row-major C[b] = epi(alpha * op(A[b]) * op(B[b]) + beta * C[b] (+ bias[N] broadcast over rows)).
// bias_gelu applies GELU (tanh approximation: 0.5x(1+tanh(sqrt(2/pi)(x+0.044715x^3)))) last; when
// pre_gelu is given, the value before GELU is also stored there (same layout as C) for backward.
// With beta == 0, C is not read. C, pre_gelu and the workspace must not overlap each other, A, B
// or bias. workspace: gemm_workspace_elements() f32 elements from the caller's arena, or null for
// the Context's scratch (grows once, counted). params: null for gemm_default_params().
void gemm(Context& ctx, const GemmDesc& d,
          const Tensor& C,         // [batch][M][ldc] at stride_c, written
          const Tensor* pre_gelu,  // like C, saved for the backward (bias_gelu), or null
          const Tensor* workspace, // packed panels, or null
          const Tensor& A,         // op(A) [M, K] per item
          const Tensor& B,         // op(B) [K, N] per item
          const Tensor* bias,      // [N] for the bias epilogues, else null
          const GemmParams* params = nullptr);
// The plain product, C = alpha op(A) op(B) + beta C, on the Context's scratch.
void gemm(Context& ctx, const GemmDesc& d, const Tensor& C, const Tensor& A, const Tensor& B);

} // namespace gcray::ops
