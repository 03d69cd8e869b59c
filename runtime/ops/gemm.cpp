// Launchers for kernels/gemm.cl: argument and size checks, panel packing into the context's scratch
// buffers, then one compute launch (gemm_reg on CPUs, gemm_tiled on GPUs).
#include "runtime/ops/gemm.hpp"

#include "runtime/tunables.hpp"

#include <algorithm>
#include <climits>
#include <cstdint>
#include <memory>

namespace gcray::ops {
namespace {

[[noreturn]] void fail(const std::string& what) {
    throw InvalidArgument("gemm: " + what);
}

std::int64_t ceil_div(std::int64_t a, std::int64_t b) {
    return (a + b - 1) / b;
}

// Elements a row-major rows x cols matrix with leading dimension ld spans.
std::int64_t span(std::int64_t rows, std::int64_t cols, std::int64_t ld) {
    return (rows - 1) * ld + cols;
}

// Elements `batch` items of `one` elements each, `stride` apart (0 = one shared item), span.
std::int64_t batched_span(int batch, long stride, std::int64_t one) {
    return stride == 0 ? one : (batch - 1) * static_cast<std::int64_t>(stride) + one;
}

int checked_int(std::int64_t v, const char* what) {
    if (v > INT_MAX)
        fail(std::string(what) + " of " + std::to_string(v) +
             " elements exceeds the 32-bit index range of the kernels");
    return static_cast<int>(v);
}

void require(const Tensor& t, std::int64_t elements, const char* arg) {
    checked_int(elements, arg);
    require_elements(t, static_cast<std::size_t>(elements), DType::f32, "gemm", arg);
}

int local_size(const Kernel& k, std::size_t want) {
    return static_cast<int>(std::max<std::size_t>(1, std::min(want, k.max_work_group_size)));
}

} // namespace

void validate_gemm_params(const GemmParams& p) {
    auto bad = [](const std::string& what) { fail("invalid GemmParams: " + what); };
    if (p.tiled != 0 && p.tiled != 1)
        bad("tiled must be 0 or 1");
    if (p.tiled == 0) {
        if (p.mr < 1 || p.mr > 32)
            bad("mr must be in [1, 32]");
        if (p.vw != 4 && p.vw != 8 && p.vw != 16)
            bad("vw must be 4, 8 or 16");
        if (p.nv < 1 || p.nv > 8)
            bad("nv must be in [1, 8]");
        if (p.wg < 1 || p.wg > 1024)
            bad("wg must be in [1, 1024]");
        if (p.group_m < 0)
            bad("group_m must not be negative");
        if (p.l2_kib < 1)
            bad("l2_kib must be positive");
        if (p.pack_t16 != 0 && p.pack_t16 != 1)
            bad("pack_t16 must be 0 or 1");
        if (p.pack_a != 0 && p.pack_a != 1)
            bad("pack_a must be 0 or 1");
    } else {
        if (p.mdimc < 1 || p.ndimc < 1 || p.mdimc * p.ndimc > 1024)
            bad("mdimc and ndimc must be positive with mdimc * ndimc <= 1024");
        if (p.mwg < 1 || p.mwg % p.mdimc != 0)
            bad("mwg must be a positive multiple of mdimc");
        if (p.nwg < 1 || p.nwg % p.ndimc != 0)
            bad("nwg must be a positive multiple of ndimc");
        if (p.kwg < 1 || p.kwg > 256)
            bad("kwg must be in [1, 256]");
    }
}

std::vector<std::string> gemm_defines(const GemmParams& p) {
    Defines d;
    d.set("GEMM_TILED", p.tiled);
    if (p.tiled == 0) {
        d.set("GEMM_MR", p.mr).set("GEMM_VW", p.vw).set("GEMM_NV", p.nv);
    } else {
        d.set("GEMM_MWG", p.mwg).set("GEMM_NWG", p.nwg).set("GEMM_KWG", p.kwg);
        d.set("GEMM_MDIMC", p.mdimc).set("GEMM_NDIMC", p.ndimc);
    }
    return d.list();
}

namespace {

// The packed panels one call needs: B always, A when it is transposed, the tiled path runs, or
// the parameters ask for it.
struct PackPlan {
    int panel_a = 0, panel_b = 0, Kp = 0, panels_a = 0, panels_b = 0;
    int batch_a = 1, batch_b = 1;
    bool pack_a = false;
    std::int64_t packed_a_one = 0, packed_b_one = 0; // elements per batch item
    std::int64_t b_elements() const { return packed_b_one * batch_b; }
    std::int64_t a_offset() const { return static_cast<std::int64_t>(round_up(b_elements(), 16)); }
    std::int64_t elements() const { return a_offset() + (pack_a ? packed_a_one * batch_a : 0); }
};

PackPlan pack_plan(const GemmDesc& d, const GemmParams& p) {
    PackPlan pl;
    pl.panel_a = p.tiled ? p.mwg : p.mr;
    pl.panel_b = p.tiled ? p.nwg : p.vw * p.nv;
    pl.Kp = p.tiled ? static_cast<int>(round_up(d.K, p.kwg)) : d.K;
    pl.panels_a = static_cast<int>(ceil_div(d.M, pl.panel_a));
    pl.panels_b = static_cast<int>(ceil_div(d.N, pl.panel_b));
    pl.batch_b = d.stride_b == 0 ? 1 : d.batch;
    pl.batch_a = d.stride_a == 0 ? 1 : d.batch;
    pl.pack_a = p.tiled == 1 || d.trans_a || p.pack_a == 1;
    pl.packed_b_one = static_cast<std::int64_t>(pl.panels_b) * pl.Kp * pl.panel_b;
    pl.packed_a_one = static_cast<std::int64_t>(pl.panels_a) * pl.Kp * pl.panel_a;
    checked_int(pl.packed_b_one * pl.batch_b, "packed B");
    checked_int(pl.packed_a_one * pl.batch_a, "packed A");
    return pl;
}

} // namespace

std::size_t gemm_workspace_elements(const GemmDesc& d, const GemmParams& p) {
    validate_gemm_params(p);
    if (d.M < 1 || d.N < 1 || d.K < 1 || d.batch < 1)
        fail("gemm_workspace_elements: M, N, K and batch must be positive");
    return static_cast<std::size_t>(pack_plan(d, p).elements());
}

std::size_t gemm_workspace_elements(const DeviceInfo& device, const GemmDesc& d) {
    return gemm_workspace_elements(d, gemm_default_params(device));
}

void gemm(Context& ctx, const GemmDesc& d, const Tensor& C, const Tensor& A, const Tensor& B) {
    gemm(ctx, d, C, nullptr, nullptr, A, B, nullptr);
}

void gemm(Context& ctx, const GemmDesc& desc, const Tensor& C, const Tensor* pre_gelu,
          const Tensor* workspace, const Tensor& A, const Tensor& B, const Tensor* bias,
          const GemmParams* params) {
    const GemmParams p = params != nullptr ? *params : gemm_default_params(ctx.device());
    validate_gemm_params(p);
    const int M = desc.M, N = desc.N, K = desc.K, batch = desc.batch;
    if (M < 1 || N < 1 || K < 1)
        fail("M, N and K must be positive (got M=" + std::to_string(M) +
             ", N=" + std::to_string(N) + ", K=" + std::to_string(K) + ")");
    if (batch < 1)
        fail("batch must be positive (got " + std::to_string(batch) + ")");
    const int a_rows = desc.trans_a ? K : M, a_cols = desc.trans_a ? M : K;
    const int b_rows = desc.trans_b ? N : K, b_cols = desc.trans_b ? K : N;
    const int lda = desc.lda == 0 ? a_cols : desc.lda;
    const int ldb = desc.ldb == 0 ? b_cols : desc.ldb;
    const int ldc = desc.ldc == 0 ? N : desc.ldc;
    if (lda < a_cols)
        fail("lda=" + std::to_string(lda) + " is smaller than the " + std::to_string(a_cols) +
             " columns A is stored with");
    if (ldb < b_cols)
        fail("ldb=" + std::to_string(ldb) + " is smaller than the " + std::to_string(b_cols) +
             " columns B is stored with");
    if (ldc < N)
        fail("ldc=" + std::to_string(ldc) + " is smaller than N=" + std::to_string(N));
    if (desc.stride_a < 0 || desc.stride_b < 0 || desc.stride_c < 0)
        fail("batch strides must not be negative");
    const std::int64_t c_one = span(M, N, ldc);
    // Items of C must be disjoint: either stacked (each starts after the previous one ends) or
    // interleaved within rows (every item's N columns of a row fit in one ldc-wide row), as when
    // per-head outputs are written straight into a token-major [T, H*D] tensor.
    const bool stacked = desc.stride_c >= c_one;
    const bool interleaved = desc.stride_c >= N && (batch - 1) * desc.stride_c + N <= ldc;
    if (batch > 1 && !stacked && !interleaved)
        fail("stride_c=" + std::to_string(desc.stride_c) + " makes the " + std::to_string(batch) +
             " items of C overlap: it must be at least " + std::to_string(c_one) +
             " (stacked), or at least N=" + std::to_string(N) +
             " with (batch-1)*stride_c+N <= ldc=" + std::to_string(ldc) + " (interleaved)");
    const int stride_a = checked_int(desc.stride_a, "stride_a");
    const int stride_b = checked_int(desc.stride_b, "stride_b");
    const int stride_c = checked_int(desc.stride_c, "stride_c");

    require(A, batched_span(batch, desc.stride_a, span(a_rows, a_cols, lda)), "A");
    require(B, batched_span(batch, desc.stride_b, span(b_rows, b_cols, ldb)), "B");
    require(C, batched_span(batch, desc.stride_c, c_one), "C");
    if (C.overlaps(A) || C.overlaps(B))
        fail("C must not overlap A or B");

    int flags = 0;
    if (desc.epilogue != GemmEpilogue::none) {
        if (bias == nullptr)
            fail("the bias epilogues need a bias tensor");
        require(*bias, N, "bias");
        flags |= 1;
    } else if (bias != nullptr) {
        fail("a bias tensor was given but the epilogue is none");
    }
    if (desc.epilogue == GemmEpilogue::bias_gelu)
        flags |= 2;
    if (pre_gelu != nullptr) {
        if (desc.epilogue != GemmEpilogue::bias_gelu)
            fail("pre_gelu is only written by the bias_gelu epilogue");
        require(*pre_gelu, batched_span(batch, desc.stride_c, c_one), "pre_gelu");
        if (pre_gelu->overlaps(C) || pre_gelu->overlaps(A) || pre_gelu->overlaps(B))
            fail("pre_gelu must not overlap A, B or C");
        flags |= 4;
    }
    const Tensor& bias_t = bias != nullptr ? *bias : C; // never read without the flag
    const Tensor& pre_t = pre_gelu != nullptr ? *pre_gelu : C;

    const std::vector<std::string> defines = gemm_defines(p);
    const PackPlan plan = pack_plan(desc, p);
    const int panel_a = plan.panel_a, panel_b = plan.panel_b, Kp = plan.Kp;
    const int panels_a = plan.panels_a, panels_b = plan.panels_b;
    // The caller's workspace (packed B, then packed A), else the Context's counted scratch.
    Tensor ws;
    if (workspace != nullptr) {
        require(*workspace, plan.elements(), "workspace");
        if (workspace->overlaps(A) || workspace->overlaps(B) || workspace->overlaps(C) ||
            (bias != nullptr && workspace->overlaps(*bias)) ||
            (pre_gelu != nullptr && workspace->overlaps(*pre_gelu)))
            fail("the workspace must not overlap A, B, C, bias or pre_gelu");
        ws = *workspace;
    } else {
        ws = ctx.scratch("gemm.packed", static_cast<std::size_t>(plan.elements()));
    }

    // B is always packed: panels of panel_b columns, K-major, zero beyond N (and K).
    const int batch_b = plan.batch_b;
    const int packed_b_one = static_cast<int>(plan.packed_b_one);
    const Tensor Bp = ws.slice(0, {plan.b_elements()});
    // Packs a source whose K dimension is contiguous ("kc": B^T, row-major A).
    auto pack_kc = [&](const char* family_kernel, const Tensor& src, const Tensor& dst, int P,
                       int W, int ld, int src_stride, int items) {
        const std::string name = family_kernel;
        if (p.pack_t16 == 1 && W % 16 == 0) {
            const Kernel& k = ctx.kernel("gemm", name + "16", defines);
            ctx.launch(k, Range(ceil_div(P, W) * (W / 16), ceil_div(Kp, 16), items),
                       Range(1, local_size(k, 16), 1), src, dst, P, K, Kp, ld, src_stride);
        } else {
            const Kernel& k = ctx.kernel("gemm", name, defines);
            ctx.launch(k, Range(Kp, ceil_div(P, W), items), Range(local_size(k, 64), 1, 1), src,
                       dst, P, K, Kp, ld, src_stride);
        }
    };
    if (desc.trans_b) {
        pack_kc("gemm_pack_b_kc", B, Bp, N, panel_b, ldb, stride_b, batch_b);
    } else {
        const Kernel& k = ctx.kernel("gemm", "gemm_pack_b_pc", defines);
        ctx.launch(k, Range(panels_b, Kp, batch_b), Range(1, local_size(k, 64), 1), B, Bp, N, K, Kp,
                   ldb, stride_b);
    }

    // A is read in place by gemm_reg when row-major; otherwise packed like B.
    const bool pack_a = plan.pack_a;
    const int batch_a = plan.batch_a;
    Tensor Ap = A;
    int a_stride = stride_a;
    if (pack_a) {
        const int packed_a_one = static_cast<int>(plan.packed_a_one);
        Ap =
            ws.slice(static_cast<std::size_t>(plan.a_offset()), {plan.packed_a_one * plan.batch_a});
        a_stride = desc.stride_a == 0 ? 0 : packed_a_one;
        if (desc.trans_a) {
            const Kernel& k = ctx.kernel("gemm", "gemm_pack_a_pc", defines);
            ctx.launch(k, Range(panels_a, Kp, batch_a), Range(1, local_size(k, 64), 1), A, Ap, M, K,
                       Kp, lda, stride_a);
        } else {
            pack_kc("gemm_pack_a_kc", A, Ap, M, panel_a, lda, stride_a, batch_a);
        }
    }
    const int b_stride = desc.stride_b == 0 ? 0 : packed_b_one;

    if (p.tiled) {
        const Kernel& k = ctx.kernel("gemm", "gemm_tiled", defines);
        ctx.launch(k,
                   Range(static_cast<std::size_t>(panels_b) * p.ndimc,
                         static_cast<std::size_t>(panels_a) * p.mdimc, batch),
                   Range(p.ndimc, p.mdimc, 1), Ap, Bp, C, bias_t, pre_t, M, N, Kp, ldc, a_stride,
                   b_stride, stride_c, desc.alpha, desc.beta, flags);
    } else {
        const Kernel& k =
            ctx.kernel("gemm", pack_a ? "gemm_reg_packed" : "gemm_reg_direct", defines);
        const int tiles_m = static_cast<int>(ceil_div(M, p.mr));
        int group_m = p.group_m;
        if (group_m == 0) {
            // The group's rows of A (group_m * mr rows of K floats) take about half of l2_kib,
            // leaving the rest for the B panel in use and C.
            const std::int64_t row_bytes = static_cast<std::int64_t>(p.mr) * K * 4;
            group_m = static_cast<int>(
                std::max<std::int64_t>(1, static_cast<std::int64_t>(p.l2_kib) * 512 / row_bytes));
        }
        group_m = std::min(group_m, tiles_m);
        const std::size_t tiles = static_cast<std::size_t>(tiles_m) * panels_b;
        checked_int(static_cast<std::int64_t>(tiles), "tile count");
        ctx.launch(k, Range(tiles, 1, batch), Range(p.wg, 1, 1), Ap, Bp, C, bias_t, pre_t, M, N, K,
                   lda, ldc, a_stride, b_stride, stride_c, desc.alpha, desc.beta, flags, group_m);
    }
}

} // namespace gcray::ops
