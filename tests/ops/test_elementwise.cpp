// Elementwise ops against a double-precision host reference, at sizes that are not multiples of
// the work-group size, with guards against writes past the end.
#include "runtime/ops/elementwise.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

using namespace gcray;

class Elementwise : public ::testing::TestWithParam<std::size_t> {};

TEST_P(Elementwise, MatchesHostReference) {
    Context& ctx = test::context();
    const std::size_t n = GetParam();
    const auto a = test::random_floats(n, 11);
    const auto b = test::random_floats(n, 12);
    Tensor ta = test::upload(ctx, a), tb = test::upload(ctx, b);
    test::Guarded out = test::guarded(ctx, n);
    std::vector<double> ref(n);

    test::upload_guarded(ctx, out, {});
    ops::axpby(ctx, out.view, 0.75f, ta, -1.5f, tb);
    for (std::size_t i = 0; i < n; ++i)
        ref[i] = 0.75 * a[i] - 1.5 * b[i];
    EXPECT_TRUE(test::all_close(test::download_guarded(ctx, out), ref, 1e-6, 1e-6));

    ops::mul(ctx, out.view, ta, tb);
    for (std::size_t i = 0; i < n; ++i)
        ref[i] = static_cast<double>(a[i]) * b[i];
    EXPECT_TRUE(test::all_close(test::download_guarded(ctx, out), ref, 1e-7, 1e-6));

    ops::scale(ctx, out.view, ta, -3.f);
    for (std::size_t i = 0; i < n; ++i)
        ref[i] = -3.0 * a[i];
    EXPECT_TRUE(test::all_close(test::download_guarded(ctx, out), ref, 0, 1e-7));

    ops::copy(ctx, out.view, tb);
    EXPECT_TRUE(test::bit_identical(test::download_guarded(ctx, out), b));

    ops::fill(ctx, out.view, 0.125f);
    EXPECT_EQ(test::download_guarded(ctx, out), std::vector<float>(n, 0.125f));
}

INSTANTIATE_TEST_SUITE_P(Sizes, Elementwise, ::testing::Values(1, 7, 255, 257, 4099));

TEST(ElementwiseAliasing, OutputMayAliasInput) {
    Context& ctx = test::context();
    Tensor t = test::upload(ctx, {1.f, 2.f, 3.f});
    ops::axpby(ctx, t, 2.f, t, 1.f, t);
    EXPECT_EQ(test::download(ctx, t), (std::vector<float>{3.f, 6.f, 9.f}));
}
