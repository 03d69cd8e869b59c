// GEMM against a double-precision host reference: the four transposes over odd shapes, loose
// leading dimensions, strided and broadcast batches, alpha/beta, the bias and bias+GELU
// epilogues (with the pre-GELU output), sentinel guards, bit-identical repeats, both compute
// paths (the GPU's tiled kernel runs here too, with small tiles), and the argument checks.
//
// Tolerance: inputs are uniform in [-1, 1], so a dot product of K terms has partial sums of
// typical size sqrt(K) and its float rounding error grows like K * 2^-24 * sqrt(K) in the worst
// ordering; we allow atol = 2e-6 * K (about 30x the error bound's typical value and far below
// the O(1) error of any indexing mistake) plus rtol = 1e-5 for GELU's tanh and the beta term.
#include "runtime/ops/gemm.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <tuple>

using namespace gcray;
using ops::GemmDesc;
using ops::GemmEpilogue;
using ops::GemmParams;

namespace {

struct Layout {
    int a_rows, a_cols, lda, b_rows, b_cols, ldb, ldc;
    long a_elems, b_elems, c_elems;
};

// Resolved leading dimensions and the element counts each tensor must hold.
Layout layout(const GemmDesc& d) {
    Layout l{};
    l.a_rows = d.trans_a ? d.K : d.M;
    l.a_cols = d.trans_a ? d.M : d.K;
    l.b_rows = d.trans_b ? d.N : d.K;
    l.b_cols = d.trans_b ? d.K : d.N;
    l.lda = d.lda ? d.lda : l.a_cols;
    l.ldb = d.ldb ? d.ldb : l.b_cols;
    l.ldc = d.ldc ? d.ldc : d.N;
    auto extent = [&](long stride, long one) {
        return stride ? (d.batch - 1) * stride + one : one;
    };
    l.a_elems = extent(d.stride_a, long(l.a_rows - 1) * l.lda + l.a_cols);
    l.b_elems = extent(d.stride_b, long(l.b_rows - 1) * l.ldb + l.b_cols);
    l.c_elems = extent(d.stride_c, long(d.M - 1) * l.ldc + d.N);
    return l;
}

double gelu(double x) {
    return 0.5 * x * (1.0 + std::tanh(std::sqrt(2.0 / M_PI) * (x + 0.044715 * x * x * x)));
}

// The reference writes only the elements GEMM defines; everything else keeps its initial value,
// so writes into the gaps between rows (ldc > N) or batch items are caught too.
void reference(const GemmDesc& d, const std::vector<float>& A, const std::vector<float>& B,
               const std::vector<float>& bias, std::vector<double>& C, std::vector<double>& pre) {
    const Layout l = layout(d);
    for (int b = 0; b < d.batch; ++b) {
        const float* a = A.data() + b * d.stride_a;
        const float* bm = B.data() + b * d.stride_b;
        for (int m = 0; m < d.M; ++m)
            for (int n = 0; n < d.N; ++n) {
                double s = 0;
                for (int k = 0; k < d.K; ++k) {
                    const double av = d.trans_a ? a[long(k) * l.lda + m] : a[long(m) * l.lda + k];
                    const double bv = d.trans_b ? bm[long(n) * l.ldb + k] : bm[long(k) * l.ldb + n];
                    s += av * bv;
                }
                const long idx = b * d.stride_c + long(m) * l.ldc + n;
                double v = d.alpha * s;
                if (d.beta != 0.f)
                    v += double(d.beta) * C[idx];
                if (d.epilogue != GemmEpilogue::none)
                    v += bias[n];
                if (d.epilogue == GemmEpilogue::bias_gelu) {
                    pre[idx] = v;
                    v = gelu(v);
                }
                C[idx] = v;
            }
    }
}

struct Outcome {
    std::vector<float> c, pre;
};

// Runs one GEMM on random data with guarded outputs and checks it against the reference.
Outcome check_gemm(const GemmDesc& d, bool with_pre, const GemmParams* params = nullptr,
                   std::uint32_t seed = 1) {
    Context& ctx = test::context();
    const Layout l = layout(d);
    const auto A = test::random_floats(l.a_elems, seed);
    const auto B = test::random_floats(l.b_elems, seed + 1);
    const auto C0 = test::random_floats(l.c_elems, seed + 2);
    const auto P0 = test::random_floats(l.c_elems, seed + 3);
    const auto bias = test::random_floats(d.N, seed + 4);
    const bool with_bias = d.epilogue != GemmEpilogue::none;

    Tensor ta = test::upload(ctx, A), tb = test::upload(ctx, B), tbias = test::upload(ctx, bias);
    test::Guarded tc = test::guarded(ctx, l.c_elems), tp = test::guarded(ctx, l.c_elems);
    test::upload_guarded(ctx, tc, C0);
    test::upload_guarded(ctx, tp, P0);
    const Tensor* bias_arg = with_bias ? &tbias : nullptr;
    const Tensor* pre_arg = with_pre ? &tp.view : nullptr;
    if (params)
        ops::gemm(ctx, d, tc.view, pre_arg, nullptr, ta, tb, bias_arg, params);
    else
        ops::gemm(ctx, d, tc.view, pre_arg, nullptr, ta, tb, bias_arg);

    std::vector<double> refc(C0.begin(), C0.end()), refp(P0.begin(), P0.end());
    reference(d, A, B, bias, refc, refp);
    Outcome out{test::download_guarded(ctx, tc), test::download_guarded(ctx, tp)};
    const double atol = 2e-6 * d.K + 1e-6, rtol = 1e-5;
    EXPECT_TRUE(test::all_close(out.c, refc, atol, rtol)) << "C";
    EXPECT_TRUE(test::all_close(out.pre, refp, atol, rtol)) << "pre_gelu";
    return out;
}

GemmDesc desc(int M, int N, int K, bool ta, bool tb) {
    GemmDesc d;
    d.M = M;
    d.N = N;
    d.K = K;
    d.trans_a = ta;
    d.trans_b = tb;
    return d;
}

// Small tiles for the GPU kernel so its edge handling is exercised at these sizes.
GemmParams tiled_params() {
    GemmParams p;
    p.tiled = 1;
    p.mwg = 32;
    p.nwg = 16;
    p.kwg = 8;
    p.mdimc = 8;
    p.ndimc = 4;
    return p;
}

} // namespace

// ---- the four transposes over odd shapes, default (device-tuned) parameters -------------------

using Shape3 = std::tuple<int, int, int>;
class GemmShapes : public ::testing::TestWithParam<std::tuple<bool, bool, Shape3>> {};

TEST_P(GemmShapes, MatchesHostReference) {
    const auto [ta, tb, s] = GetParam();
    const auto [M, N, K] = s;
    check_gemm(desc(M, N, K, ta, tb), false);
}

std::string shape_name(const ::testing::TestParamInfo<GemmShapes::ParamType>& info) {
    const Shape3 s = std::get<2>(info.param);
    return std::string(std::get<0>(info.param) ? "T" : "N") +
           (std::get<1>(info.param) ? "T" : "N") + "_" + std::to_string(std::get<0>(s)) + "x" +
           std::to_string(std::get<1>(s)) + "x" + std::to_string(std::get<2>(s));
}

INSTANTIATE_TEST_SUITE_P(
    Transposes, GemmShapes,
    ::testing::Combine(::testing::Bool(), ::testing::Bool(),
                       ::testing::Values(Shape3{1, 1, 1}, Shape3{7, 13, 5}, Shape3{33, 65, 17},
                                         Shape3{129, 31, 257}, Shape3{301, 333, 310})),
    shape_name);

// ---- leading dimensions, alpha/beta, epilogues, batches -------------------------------------

class GemmTransposes : public ::testing::TestWithParam<std::tuple<bool, bool>> {};

TEST_P(GemmTransposes, LooseLeadingDimensionsAlphaBeta) {
    const auto [ta, tb] = GetParam();
    GemmDesc d = desc(37, 45, 29, ta, tb);
    d.lda = (ta ? d.M : d.K) + 3;
    d.ldb = (tb ? d.K : d.N) + 5;
    d.ldc = d.N + 7;
    d.alpha = -0.75f;
    d.beta = 0.5f;
    check_gemm(d, false);
}

TEST_P(GemmTransposes, BiasGeluWithPreGelu) {
    const auto [ta, tb] = GetParam();
    GemmDesc d = desc(50, 70, 33, ta, tb);
    d.epilogue = GemmEpilogue::bias_gelu;
    d.alpha = 1.25f;
    d.beta = -0.5f;
    d.ldc = d.N + 2;
    check_gemm(d, true);
}

TEST_P(GemmTransposes, StridedBatch) {
    const auto [ta, tb] = GetParam();
    GemmDesc d = desc(19, 35, 23, ta, tb);
    d.batch = 3;
    d.stride_a = long(d.M) * d.K + 11;
    d.stride_b = long(d.K) * d.N + 4;
    d.stride_c = long(d.M) * d.N + 9;
    d.epilogue = GemmEpilogue::bias;
    check_gemm(d, false);
}

// Per-head products written straight into a token-major [T, H*D] output: batch = heads,
// stride_c = D, ldc = H*D. The items interleave within rows without overlapping.
TEST_P(GemmTransposes, InterleavedHeadOutputs) {
    const auto [ta, tb] = GetParam();
    GemmDesc d = desc(17, 8, 13, ta, tb);
    d.batch = 3;
    d.stride_a = long(d.M) * d.K;
    d.stride_b = long(d.K) * d.N;
    d.ldc = 3 * 8 + 5; // H*D plus padding, so the gaps are checked too
    d.stride_c = 8;
    check_gemm(d, false);
}

TEST_P(GemmTransposes, BatchBroadcastsA) {
    const auto [ta, tb] = GetParam();
    GemmDesc d = desc(21, 40, 18, ta, tb);
    d.batch = 4;
    d.stride_a = 0;
    d.stride_b = long(d.K) * d.N;
    d.stride_c = long(d.M) * d.N;
    check_gemm(d, false);
}

TEST_P(GemmTransposes, BatchBroadcastsB) {
    const auto [ta, tb] = GetParam();
    GemmDesc d = desc(26, 17, 31, ta, tb);
    d.batch = 3;
    d.stride_a = long(d.M) * d.K;
    d.stride_b = 0;
    d.stride_c = long(d.M) * d.N + 1;
    d.beta = 1.f;
    check_gemm(d, false);
}

// The GPU path (local-memory tiles, packed A) and the packed-A register kernel, at odd sizes
// with every feature on, so paths this machine does not pick by default are still checked.
TEST_P(GemmTransposes, TiledKernelAllFeatures) {
    const auto [ta, tb] = GetParam();
    GemmDesc d = desc(45, 37, 27, ta, tb);
    d.batch = 2;
    d.stride_a = long(d.M) * d.K;
    d.stride_b = long(d.K) * d.N;
    d.ldc = d.N + 3;
    d.stride_c = long(d.M) * d.ldc + 5;
    d.alpha = 0.5f;
    d.beta = 2.f;
    d.epilogue = GemmEpilogue::bias_gelu;
    const GemmParams p = tiled_params();
    check_gemm(d, true, &p);
}

TEST_P(GemmTransposes, PackedARegisterKernelAllFeatures) {
    const auto [ta, tb] = GetParam();
    GemmDesc d = desc(45, 37, 27, ta, tb);
    d.batch = 2;
    d.stride_a = 0;
    d.stride_b = long(d.K) * d.N;
    d.stride_c = long(d.M) * d.N;
    d.beta = -1.f;
    d.epilogue = GemmEpilogue::bias_gelu;
    GemmParams p = ops::gemm_default_params(test::context().device());
    p.tiled = 0;
    p.pack_a = 1;
    check_gemm(d, true, &p);
}

// Tile orders other than the default: row-tile groups with a partial last group, several tiles
// per work-group (the last group partly past the end), and element-copy packing.
TEST_P(GemmTransposes, RegisterKernelTileOrders) {
    const auto [ta, tb] = GetParam();
    GemmDesc d = desc(61, 99, 40, ta, tb); // 6 row tiles of 12, 4 column tiles of 32 (AVX-512)
    d.epilogue = GemmEpilogue::bias;
    GemmParams p = ops::gemm_default_params(test::context().device());
    p.tiled = 0;
    for (const int group_m : {1, 4}) {
        p.group_m = group_m;
        p.wg = group_m == 1 ? 1 : 5; // 24 tiles: the fifth work-group is partly empty
        p.pack_t16 = group_m == 1 ? 1 : 0;
        check_gemm(d, false, &p);
    }
}

// The register kernel on narrower vectors (AVX2 and SSE-class CPUs get these shapes).
TEST_P(GemmTransposes, RegisterKernelNarrowVectors) {
    const auto [ta, tb] = GetParam();
    GemmDesc d = desc(29, 43, 38, ta, tb);
    d.epilogue = GemmEpilogue::bias_gelu;
    d.beta = 0.25f;
    GemmParams p;
    p.mr = 6;
    p.vw = 8;
    p.nv = 2;
    check_gemm(d, true, &p);
    p.mr = 5;
    p.vw = 4;
    p.nv = 3;
    check_gemm(d, true, &p);
}

TEST_P(GemmTransposes, TiledKernelElementCopyPacking) {
    const auto [ta, tb] = GetParam();
    GemmDesc d = desc(70, 41, 35, ta, tb);
    GemmParams p = tiled_params();
    p.pack_t16 = 0;
    check_gemm(d, false, &p);
}

std::string transpose_name(const ::testing::TestParamInfo<GemmTransposes::ParamType>& info) {
    return std::string(std::get<0>(info.param) ? "T" : "N") + (std::get<1>(info.param) ? "T" : "N");
}

INSTANTIATE_TEST_SUITE_P(All, GemmTransposes,
                         ::testing::Combine(::testing::Bool(), ::testing::Bool()), transpose_name);

TEST(Gemm, BetaZeroIgnoresNaNInC) {
    // BLAS semantics: with beta == 0, C is output only.
    Context& ctx = test::context();
    GemmDesc d = desc(5, 6, 4, false, false);
    Tensor a = test::upload(ctx, std::vector<float>(20, 1.f));
    Tensor b = test::upload(ctx, std::vector<float>(24, 0.5f));
    Tensor c = test::upload(ctx, std::vector<float>(30, std::nanf("")));
    ops::gemm(ctx, d, c, a, b);
    EXPECT_EQ(test::download(ctx, c), std::vector<float>(30, 2.f));
}

TEST(Gemm, RepeatIsBitIdentical) {
    Context& ctx = test::context();
    GemmDesc d = desc(133, 97, 211, true, false);
    d.epilogue = GemmEpilogue::bias_gelu;
    const auto A = test::random_floats(long(d.M) * d.K, 5),
               B = test::random_floats(long(d.K) * d.N, 6);
    const auto bias = test::random_floats(d.N, 7);
    Tensor ta = test::upload(ctx, A), tb = test::upload(ctx, B), tbias = test::upload(ctx, bias);
    Tensor c1 = ctx.tensor({long(d.M) * d.N}), c2 = ctx.tensor({long(d.M) * d.N});
    Tensor p1 = ctx.tensor({long(d.M) * d.N}), p2 = ctx.tensor({long(d.M) * d.N});
    ops::gemm(ctx, d, c1, &p1, nullptr, ta, tb, &tbias);
    // Another shape in between reuses the packing buffers.
    Tensor other = ctx.tensor({long(d.M) * 50});
    ops::gemm(ctx, desc(d.M, 50, 3, false, true), other, ta, tb);
    ops::gemm(ctx, d, c2, &p2, nullptr, ta, tb, &tbias);
    EXPECT_TRUE(test::bit_identical(test::download(ctx, c1), test::download(ctx, c2)));
    EXPECT_TRUE(test::bit_identical(test::download(ctx, p1), test::download(ctx, p2)));
}

// ---- argument checks --------------------------------------------------------------------------

class GemmErrors : public ::testing::Test {
  protected:
    // A 4x5 times 5x6 problem with buffers exactly large enough.
    void SetUp() override {
        Context& ctx = test::context();
        a = ctx.tensor({20});
        b = ctx.tensor({30});
        c = ctx.tensor({24});
        bias = ctx.tensor({6});
        pre = ctx.tensor({24});
        d = desc(4, 6, 5, false, false);
    }
    // Expects InvalidArgument whose message contains `needle`.
    void expect_rejected(const GemmDesc& dd, const Tensor& ta, const Tensor& tb, const Tensor& tc,
                         const Tensor* tbias, const Tensor* tpre, const std::string& needle) {
        try {
            ops::gemm(test::context(), dd, tc, tpre, nullptr, ta, tb, tbias);
            ADD_FAILURE() << "expected InvalidArgument mentioning '" << needle << "'";
        } catch (const InvalidArgument& e) {
            EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
        }
    }
    Tensor a, b, c, bias, pre;
    GemmDesc d;
};

TEST_F(GemmErrors, ExactSizesAreAccepted) {
    GemmDesc g = d;
    g.epilogue = GemmEpilogue::bias_gelu;
    EXPECT_NO_THROW(ops::gemm(test::context(), g, c, &pre, nullptr, a, b, &bias));
}

TEST_F(GemmErrors, UndersizedBuffers) {
    Context& ctx = test::context();
    const Tensor small = ctx.tensor({19});
    expect_rejected(d, small, b, c, nullptr, nullptr, "'A'");
    expect_rejected(d, a, small, c, nullptr, nullptr, "'B'");
    const Tensor small_c = ctx.tensor({23});
    expect_rejected(d, a, b, small_c, nullptr, nullptr, "'C'");
    GemmDesc g = d;
    g.epilogue = GemmEpilogue::bias;
    const Tensor small_bias = ctx.tensor({5});
    expect_rejected(g, a, b, c, &small_bias, nullptr, "'bias'");
    g.epilogue = GemmEpilogue::bias_gelu;
    expect_rejected(g, a, b, c, &bias, &small_c, "'pre_gelu'");
    // Leading dimensions and batches grow what must be there.
    g = d;
    g.lda = 6;
    expect_rejected(g, a, b, c, nullptr, nullptr, "'A'");
    g = d;
    g.trans_b = true;
    g.ldb = 6;
    expect_rejected(g, a, b, c, nullptr, nullptr, "'B'");
    g = d;
    g.batch = 2;
    g.stride_c = 24;
    expect_rejected(g, a, b, ctx.tensor({47}), nullptr, nullptr, "'C'");
    g.stride_a = 20;
    expect_rejected(g, a, b, ctx.tensor({48}), nullptr, nullptr, "'A'");
}

TEST_F(GemmErrors, BadDimensions) {
    GemmDesc g = d;
    g.M = 0;
    expect_rejected(g, a, b, c, nullptr, nullptr, "positive");
    g = d;
    g.K = -3;
    expect_rejected(g, a, b, c, nullptr, nullptr, "positive");
    g = d;
    g.batch = 0;
    expect_rejected(g, a, b, c, nullptr, nullptr, "batch");
    g = d;
    g.lda = 4; // < K
    expect_rejected(g, a, b, c, nullptr, nullptr, "lda");
    g = d;
    g.trans_a = true;
    g.lda = 3; // < M
    expect_rejected(g, a, b, c, nullptr, nullptr, "lda");
    g = d;
    g.ldb = 5; // < N
    expect_rejected(g, a, b, c, nullptr, nullptr, "ldb");
    g = d;
    g.ldc = 5;
    expect_rejected(g, a, b, c, nullptr, nullptr, "ldc");
    g = d;
    g.batch = 2;
    g.stride_c = 0;
    expect_rejected(g, a, b, c, nullptr, nullptr, "stride_c");
    g.stride_c = 23; // items would overlap
    expect_rejected(g, a, b, test::context().tensor({100}), nullptr, nullptr, "stride_c");
    g.stride_c = 5; // interleaved but narrower than N = 6
    g.ldc = 12;
    expect_rejected(g, a, b, test::context().tensor({100}), nullptr, nullptr, "stride_c");
    g.stride_c = 6; // interleaved, but the second item runs past ldc = 11
    g.ldc = 11;
    expect_rejected(g, a, b, test::context().tensor({100}), nullptr, nullptr, "stride_c");
    g.ldc = 12; // exactly fits: accepted
    EXPECT_NO_THROW(ops::gemm(test::context(), g, test::context().tensor({100}), a, b));
    g = d;
    g.stride_a = -1;
    expect_rejected(g, a, b, c, nullptr, nullptr, "negative");
}

TEST_F(GemmErrors, EpilogueArguments) {
    GemmDesc g = d;
    g.epilogue = GemmEpilogue::bias;
    expect_rejected(g, a, b, c, nullptr, nullptr, "bias");
    expect_rejected(d, a, b, c, &bias, nullptr, "bias");
    g.epilogue = GemmEpilogue::bias;
    expect_rejected(g, a, b, c, &bias, &pre, "pre_gelu");
    g.epilogue = GemmEpilogue::bias_gelu;
    expect_rejected(g, a, b, c, &bias, &c, "pre_gelu");
    expect_rejected(d, a, b, b, nullptr, nullptr, "must not overlap");
    Tensor ints = test::context().tensor({24}, DType::i32);
    expect_rejected(d, a, b, ints, nullptr, nullptr, "'C'");
}

TEST_F(GemmErrors, InvalidParams) {
    GemmParams p;
    p.vw = 3;
    EXPECT_THROW(ops::gemm(test::context(), d, c, nullptr, nullptr, a, b, nullptr, &p),
                 InvalidArgument);
    p = GemmParams{};
    p.tiled = 1;
    p.mwg = 30;
    p.mdimc = 8;
    EXPECT_THROW(ops::gemm(test::context(), d, c, nullptr, nullptr, a, b, nullptr, &p),
                 InvalidArgument);
}
