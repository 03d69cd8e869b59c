// Deterministic reductions against double-precision host sums: column sums accumulated into a
// vector, flat sums and sums of squares into a device scalar (with alpha and accumulate), the
// clipping factor, bit-identical repeats, and undersized-argument errors. Runs under the device
// defaults and under forced GPU-style and scalar tunables.
#include "runtime/ops/reduce.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

using namespace gcray;

namespace {

ops::ReduceParams config_params(int which) {
    if (which == 0)
        return ops::reduce_params(test::context().device());
    if (which == 1)
        return {4, 64, 16, 256, 16, 8, 1}; // GPU style: tree over 64 items, 8 row slices
    return {1, 2, 5, 3, 3, 2, 3};          // scalar loads, tiny chunks, odd column blocks
}

class Reduce : public ::testing::TestWithParam<int> {};

std::vector<float> column_sum_device(const std::vector<float>& in, const std::vector<float>& out0,
                                     int rows, int cols, const ops::ReduceParams& p) {
    Context& ctx = test::context();
    Tensor tin = test::upload(ctx, in);
    test::Guarded out = test::guarded(ctx, static_cast<std::size_t>(cols));
    test::upload_guarded(ctx, out, out0);
    ops::column_sum(ctx, out.view, tin, rows, cols, p);
    return test::download_guarded(ctx, out);
}

// One flat reduction into a guarded scalar that starts at `start`.
float flat_device(bool squares, const std::vector<float>& in, float alpha, bool accumulate,
                  float start, const ops::ReduceParams& p) {
    Context& ctx = test::context();
    Tensor tin = ctx.tensor({static_cast<std::int64_t>(std::max<std::size_t>(in.size(), 1))});
    if (!in.empty())
        ctx.write(tin, in);
    test::Guarded out = test::guarded(ctx, 1);
    test::Guarded ws = test::guarded(ctx, ops::reduce_workspace(p));
    test::upload_guarded(ctx, out, {start});
    test::upload_guarded(ctx, ws, {});
    const long n = static_cast<long>(in.size());
    if (squares)
        ops::sum_squares(ctx, out.view, ws.view, tin, n, alpha, accumulate, p);
    else
        ops::sum(ctx, out.view, ws.view, tin, n, alpha, accumulate, p);
    test::download_guarded(ctx, ws);
    return test::download_guarded(ctx, out)[0];
}

} // namespace

TEST_P(Reduce, ColumnSumAccumulatesHostSums) {
    const ops::ReduceParams p = config_params(GetParam());
    for (const int rows : {1, 3, 37, 257, 1000}) {
        for (const int cols : {1, 5, 64, 129, 768}) {
            SCOPED_TRACE("rows " + std::to_string(rows) + ", cols " + std::to_string(cols));
            const auto n = static_cast<std::size_t>(rows) * static_cast<std::size_t>(cols);
            const auto in = test::random_floats(n, 1);
            const auto out0 = test::random_floats(static_cast<std::size_t>(cols), 2);
            const auto got = column_sum_device(in, out0, rows, cols, p);
            std::vector<double> ref(out0.begin(), out0.end());
            for (int r = 0; r < rows; ++r)
                for (int c = 0; c < cols; ++c)
                    ref[c] += in[static_cast<std::size_t>(r) * cols + c];
            // Float sums of `rows` terms in [-1, 1]: a bound of rows * 2e-7 covers the rounding.
            EXPECT_TRUE(test::all_close(got, ref, 2e-7 * rows, 1e-6));
        }
    }
}

TEST_P(Reduce, FlatSumAndSumOfSquaresMatchHost) {
    const ops::ReduceParams p = config_params(GetParam());
    for (const std::size_t n : {0, 1, 7, 4097, 100003, (1 << 20) + 3}) {
        SCOPED_TRACE("n " + std::to_string(n));
        const auto in = test::random_floats(n, 11, -1.f, 1.f);
        double s = 0, ss = 0, abs_sum = 0;
        for (const float v : in) {
            s += v;
            ss += static_cast<double>(v) * v;
            abs_sum += std::fabs(v);
        }
        // Error bound of the float tree/chunked sums: well under 1e-6 * sum |x| for these sizes
        // (the observed error is about 1e-8 of it).
        const double atol = 1e-6 * abs_sum + 1e-7;
        EXPECT_TRUE(test::all_close({flat_device(false, in, 1.f, false, 5.f, p)}, {s}, atol, 0));
        EXPECT_TRUE(test::all_close({flat_device(true, in, 1.f, false, 5.f, p)}, {ss}, 0, 1e-6));
        // alpha scales, accumulate adds to what is there (loss = mean + previous terms)
        const float alpha = n ? 1.f / static_cast<float>(n) : 1.f;
        EXPECT_TRUE(test::all_close({flat_device(true, in, alpha, true, 5.f, p)},
                                    {5.0 + ss * alpha}, 1e-6, 1e-6));
        EXPECT_TRUE(test::all_close({flat_device(false, in, -2.f, true, 0.25f, p)}, {0.25 - 2 * s},
                                    2 * atol, 0));
    }
}

TEST_P(Reduce, RepeatedRunsAreBitIdentical) {
    const ops::ReduceParams p = config_params(GetParam());
    const auto in = test::random_floats(300007, 21, -3.f, 3.f);
    EXPECT_EQ(flat_device(false, in, 1.f, false, 0.f, p),
              flat_device(false, in, 1.f, false, 0.f, p));
    EXPECT_EQ(flat_device(true, in, 1.f, false, 0.f, p), flat_device(true, in, 1.f, false, 0.f, p));
    const std::vector<float> zeros(129, 0.f);
    EXPECT_TRUE(test::bit_identical(column_sum_device(in, zeros, 2325, 129, p),
                                    column_sum_device(in, zeros, 2325, 129, p)));
}

INSTANTIATE_TEST_SUITE_P(Tunables, Reduce, ::testing::Values(0, 1, 2),
                         [](const ::testing::TestParamInfo<int>& i) {
                             return std::string(i.param == 0   ? "DeviceDefaults"
                                                : i.param == 1 ? "WorkGroupTrees"
                                                               : "ScalarTiny");
                         });

TEST(ClipFactor, MatchesHostFormulaAndPropagatesNaN) {
    Context& ctx = test::context();
    Tensor sumsq = ctx.tensor({1});
    test::Guarded factor = test::guarded(ctx, 1);
    for (const float max_norm : {1.f, 10.f}) {
        for (const float ss : {0.f, 0.25f, 1.f, 99.f, 100.f, 1e6f}) {
            SCOPED_TRACE("sumsq " + std::to_string(ss) + ", max_norm " + std::to_string(max_norm));
            ctx.write(sumsq, std::vector<float>{ss});
            test::upload_guarded(ctx, factor, {});
            ops::clip_factor(ctx, factor.view, sumsq, max_norm);
            const double ref = std::min(1.0, max_norm / (std::sqrt(double(ss)) + 1e-6));
            EXPECT_TRUE(test::all_close(test::download_guarded(ctx, factor), {ref}, 0, 1e-6));
        }
    }
    ctx.write(sumsq, std::vector<float>{std::numeric_limits<float>::quiet_NaN()});
    ops::clip_factor(ctx, factor.view, sumsq, 1.f);
    EXPECT_TRUE(std::isnan(test::download_guarded(ctx, factor)[0]));
}

TEST(ReduceErrors, UndersizedArgumentsAreRejected) {
    Context& ctx = test::context();
    Tensor in = ctx.tensor({100}), one = ctx.tensor({1});
    Tensor ws = ctx.tensor({static_cast<std::int64_t>(ops::reduce_workspace(ctx.device()))});
    Tensor ws_small = ws.prefix({ws.dim(0) - 1});
    try {
        ops::sum(ctx, one, ws, in, 101);
        FAIL() << "expected InvalidArgument";
    } catch (const InvalidArgument& e) {
        EXPECT_NE(std::string(e.what()).find("sum"), std::string::npos) << e.what();
        EXPECT_NE(std::string(e.what()).find("'in'"), std::string::npos) << e.what();
    }
    EXPECT_THROW(ops::sum_squares(ctx, one, ws_small, in), InvalidArgument);
    EXPECT_THROW(ops::sum(ctx, in.prefix({0}), ws, in), InvalidArgument);
    EXPECT_THROW(ops::column_sum(ctx, one, in, 10, 10), InvalidArgument);
    EXPECT_THROW(ops::column_sum(ctx, in, in, 11, 10), InvalidArgument);
    EXPECT_THROW(ops::column_sum(ctx, in, in, -1, 10), InvalidArgument);
    EXPECT_THROW(ops::clip_factor(ctx, one, in.prefix({0}), 1.f), InvalidArgument);
    EXPECT_THROW(ops::clip_factor(ctx, one, one, 0.f), InvalidArgument);
    ops::ReduceParams bad = ops::reduce_params(ctx.device());
    bad.local = 3;
    EXPECT_THROW(ops::sum(ctx, one, ws, in, -1, 1.f, false, bad), InvalidArgument);
}
