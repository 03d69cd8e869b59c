// The GEMM's fused bias+GELU epilogue and the standalone GELU op must agree: the model may use
// either for the same layer (fused forward, standalone backward on the saved pre-activation).
#include "runtime/ops/activation.hpp"
#include "runtime/ops/gemm.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <cmath>

using namespace gcray;

TEST(GeluConsistency, FusedEpilogueMatchesStandaloneOp) {
    Context& ctx = test::context();
    // C = I * B + bias with A = identity puts chosen pre-activations through the epilogue.
    const int M = 37, N = 29;
    std::vector<float> a(static_cast<std::size_t>(M) * M, 0.f), b(static_cast<std::size_t>(M) * N);
    for (int i = 0; i < M; ++i)
        a[static_cast<std::size_t>(i) * M + i] = 1.f;
    for (std::size_t i = 0; i < b.size(); ++i) // [-12, 12] plus a few extreme values
        b[i] = -12.f + 24.f * static_cast<float>(i) / static_cast<float>(b.size() - 1);
    b[0] = -1e4f;
    b[1] = -1e30f;
    b[2] = 1e4f;
    const std::vector<float> bias(N, 0.f);
    Tensor ta = test::upload(ctx, a), tb = test::upload(ctx, b), tbias = test::upload(ctx, bias);
    Tensor fused = ctx.tensor({M, N}), pre = ctx.tensor({M, N}), alone = ctx.tensor({M, N});
    ops::GemmDesc d;
    d.M = M;
    d.N = N;
    d.K = M;
    d.epilogue = ops::GemmEpilogue::bias_gelu;
    ops::gemm(ctx, d, fused, &pre, nullptr, ta, tb, &tbias);
    ops::gelu_forward(ctx, alone, pre);
    const std::vector<float> f = test::download(ctx, fused), s = test::download(ctx, alone);
    EXPECT_TRUE(test::bit_identical(test::download(ctx, pre), b)) << "pre-activation changed";
    std::vector<double> ref(s.begin(), s.end());
    EXPECT_TRUE(test::all_close(f, ref, 1e-7, 2e-6));
    // Large negative inputs go to (minus) zero, not to a tanh-saturation artefact.
    EXPECT_LE(std::fabs(f[0]), 1e-30f);
    EXPECT_LE(std::fabs(f[1]), 1e-30f);
    EXPECT_EQ(f[2], 1e4f);
}
