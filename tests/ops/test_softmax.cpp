// Softmax forward and backward against a double-precision host reference over odd shapes, the
// backward against central finite differences, stability under large-magnitude inputs and fully
// masked rows, bit-identical repeats, aliasing, and undersized-argument errors. Each test runs
// under the device defaults and under forced GPU-style and scalar tunables.
#include "runtime/ops/softmax.hpp"
#include "tests/support/row_shapes.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

using namespace gcray;

namespace {

using Shape2 = test::RowShape;
const std::vector<Shape2> kShapes = test::row_shapes({{16, 2049}, {5, 1031}});

std::vector<double> host_forward(const std::vector<float>& in, int rows, int cols, double scale) {
    std::vector<double> out(in.size());
    for (int r = 0; r < rows; ++r) {
        const std::size_t o = static_cast<std::size_t>(r) * cols;
        double m = -std::numeric_limits<double>::infinity();
        for (int c = 0; c < cols; ++c)
            m = std::max(m, scale * in[o + c]);
        if (m == -std::numeric_limits<double>::infinity())
            m = 0;
        double s = 0;
        for (int c = 0; c < cols; ++c)
            s += out[o + c] = std::exp(scale * in[o + c] - m);
        for (int c = 0; c < cols; ++c)
            out[o + c] = s > 0 ? out[o + c] / s : 0.0;
    }
    return out;
}

std::vector<double> host_backward(const std::vector<float>& d_out, const std::vector<double>& y,
                                  int rows, int cols, double scale) {
    std::vector<double> d_in(y.size());
    for (int r = 0; r < rows; ++r) {
        const std::size_t o = static_cast<std::size_t>(r) * cols;
        double dot = 0;
        for (int c = 0; c < cols; ++c)
            dot += d_out[o + c] * y[o + c];
        for (int c = 0; c < cols; ++c)
            d_in[o + c] = scale * y[o + c] * (d_out[o + c] - dot);
    }
    return d_in;
}

std::string shape_name(const Shape2& s) {
    return "rows " + std::to_string(s.rows) + ", cols " + std::to_string(s.cols);
}

ops::SoftmaxParams config_params(int which) {
    if (which == 0)
        return ops::softmax_params(test::context().device());
    if (which == 1)
        return {64, 4, 1}; // GPU style: a work-group per row, local-memory tree reduction
    return {2, 1, 1};      // scalar loads, the smallest tree
}

struct DeviceRun {
    std::vector<float> out, d_in;
};

// Forward, then backward with the device's own forward output, into guarded outputs.
DeviceRun run_device(const std::vector<float>& in, const std::vector<float>& d_out, int rows,
                     int cols, float scale, const ops::SoftmaxParams& p) {
    Context& ctx = test::context();
    const auto n = static_cast<std::size_t>(rows) * static_cast<std::size_t>(cols);
    Tensor tin = test::upload(ctx, in), tdo = test::upload(ctx, d_out);
    test::Guarded out = test::guarded(ctx, n), d_in = test::guarded(ctx, n);
    test::upload_guarded(ctx, out, {});
    test::upload_guarded(ctx, d_in, {});
    ops::softmax_forward(ctx, out.view, tin, rows, cols, scale, p);
    ops::softmax_backward(ctx, d_in.view, tdo, out.view, rows, cols, scale, p);
    return {test::download_guarded(ctx, out), test::download_guarded(ctx, d_in)};
}

class Softmax : public ::testing::TestWithParam<int> {};

} // namespace

TEST_P(Softmax, ForwardAndBackwardMatchHostReference) {
    const ops::SoftmaxParams p = config_params(GetParam());
    for (const Shape2& s : kShapes) {
        for (const float scale : {1.f, 0.17677669f}) { // 1 and 1/sqrt(32), as in attention
            SCOPED_TRACE(shape_name(s) + ", scale " + std::to_string(scale));
            const auto n = static_cast<std::size_t>(s.rows) * static_cast<std::size_t>(s.cols);
            const auto in = test::random_floats(n, 1, -4.f, 4.f);
            const auto d_out = test::random_floats(n, 2);
            const DeviceRun d = run_device(in, d_out, s.rows, s.cols, scale, p);
            const std::vector<double> y = host_forward(in, s.rows, s.cols, scale);
            EXPECT_TRUE(test::all_close(d.out, y, 1e-7, 2e-6)) << "out";
            // d_out - dot cancels: the error scales with out * (|d_out| + |dot|), not with d_in.
            EXPECT_TRUE(
                test::all_close(d.d_in, host_backward(d_out, y, s.rows, s.cols, scale), 1e-6, 1e-5))
                << "d_in";
        }
    }
}

// L = sum(softmax(scale * x) * W): the device backward with d_out = W against central
// differences (step 1e-6, in double) of the double forward. Tolerance 1e-6 absolute + 1e-4
// relative, well above the O(h^2) error and float rounding of the gradients (|d_in| < 1).
TEST_P(Softmax, BackwardMatchesFiniteDifferences) {
    const ops::SoftmaxParams p = config_params(GetParam());
    const double h = 1e-6;
    for (const Shape2& s : std::vector<Shape2>{{3, 37}, {2, 1}, {4, 9}}) {
        SCOPED_TRACE(shape_name(s));
        const float scale = 0.7f;
        const auto n = static_cast<std::size_t>(s.rows) * static_cast<std::size_t>(s.cols);
        const auto in = test::random_floats(n, 11, -3.f, 3.f);
        const auto w = test::random_floats(n, 12);
        const DeviceRun d = run_device(in, w, s.rows, s.cols, scale, p);
        std::vector<double> xd(in.begin(), in.end()), fd(n);
        auto loss = [&]() {
            double l = 0;
            for (int r = 0; r < s.rows; ++r) {
                const std::size_t o = static_cast<std::size_t>(r) * s.cols;
                double m = -1e300, z = 0;
                for (int c = 0; c < s.cols; ++c)
                    m = std::max(m, scale * xd[o + c]);
                for (int c = 0; c < s.cols; ++c)
                    z += std::exp(scale * xd[o + c] - m);
                for (int c = 0; c < s.cols; ++c)
                    l += std::exp(scale * xd[o + c] - m) / z * w[o + c];
            }
            return l;
        };
        for (std::size_t i = 0; i < n; ++i) {
            const double keep = xd[i];
            xd[i] = keep + h;
            const double lp = loss();
            xd[i] = keep - h;
            const double lm = loss();
            xd[i] = keep;
            fd[i] = (lp - lm) / (2 * h);
        }
        EXPECT_TRUE(test::all_close(d.d_in, fd, 1e-6, 1e-4));
    }
}

// Inputs of magnitude 1e4 (and a scale that makes them 8e4) would overflow exp without the max
// subtraction; -inf entries (masks) give exactly 0, and a fully masked row gives zeros, not NaN.
TEST_P(Softmax, LargeMagnitudesAndMasksStayFinite) {
    const ops::SoftmaxParams p = config_params(GetParam());
    const int rows = 5, cols = 77;
    const auto n = static_cast<std::size_t>(rows * cols);
    auto in = test::random_floats(n, 21, -1e4f, 1e4f);
    for (int c = 0; c < cols; c += 3)
        in[static_cast<std::size_t>(cols) + c] = -std::numeric_limits<float>::infinity();
    for (int c = 0; c < cols; ++c)
        in[static_cast<std::size_t>(2 * cols) + c] = -std::numeric_limits<float>::infinity();
    for (int c = 0; c < cols; ++c) // nearly equal large values: the sum spans many terms
        in[static_cast<std::size_t>(3 * cols) + c] = 3e4f + 0.01f * static_cast<float>(c % 7);
    const auto d_out = test::random_floats(n, 22);
    for (const float scale : {1.f, 8.f}) { // exact products: no rounding before exp
        SCOPED_TRACE("scale " + std::to_string(scale));
        const DeviceRun d = run_device(in, d_out, rows, cols, scale, p);
        const std::vector<double> y = host_forward(in, rows, cols, scale);
        EXPECT_TRUE(test::all_close(d.out, y, 1e-7, 1e-4)) << "out";
        EXPECT_TRUE(test::all_close(d.d_in, host_backward(d_out, y, rows, cols, scale), 1e-6, 1e-4))
            << "d_in";
        for (int c = 0; c < cols; ++c) {
            EXPECT_EQ(d.out[static_cast<std::size_t>(2 * cols) + c], 0.f); // fully masked
            if (c % 3 == 0) {
                EXPECT_EQ(d.out[static_cast<std::size_t>(cols) + c], 0.f); // masked entry
            }
        }
    }
}

TEST_P(Softmax, RepeatedRunsAreBitIdentical) {
    const ops::SoftmaxParams p = config_params(GetParam());
    const int rows = 257, cols = 129;
    const auto n = static_cast<std::size_t>(rows * cols);
    const auto in = test::random_floats(n, 31, -5.f, 5.f), d_out = test::random_floats(n, 32);
    const DeviceRun a = run_device(in, d_out, rows, cols, 0.5f, p);
    const DeviceRun b = run_device(in, d_out, rows, cols, 0.5f, p);
    EXPECT_TRUE(test::bit_identical(a.out, b.out));
    EXPECT_TRUE(test::bit_identical(a.d_in, b.d_in));
}

INSTANTIATE_TEST_SUITE_P(Tunables, Softmax, ::testing::Values(0, 1, 2),
                         [](const ::testing::TestParamInfo<int>& i) {
                             return std::string(i.param == 0   ? "DeviceDefaults"
                                                : i.param == 1 ? "WorkGroupPerRow"
                                                               : "ScalarSmallTree");
                         });

TEST(SoftmaxAliasing, OutputMayAliasInputAndDInMayAliasDOut) {
    Context& ctx = test::context();
    const int rows = 9, cols = 131;
    const auto n = static_cast<std::size_t>(rows * cols);
    const auto in = test::random_floats(n, 41, -3.f, 3.f), d_out = test::random_floats(n, 42);
    const DeviceRun ref = run_device(in, d_out, rows, cols, 1.f, ops::softmax_params(ctx.device()));
    Tensor t = test::upload(ctx, in), g = test::upload(ctx, d_out);
    ops::softmax_forward(ctx, t, t, rows, cols);
    EXPECT_TRUE(test::bit_identical(test::download(ctx, t), ref.out));
    ops::softmax_backward(ctx, g, g, t, rows, cols);
    EXPECT_TRUE(test::bit_identical(test::download(ctx, g), ref.d_in));
}

TEST(SoftmaxErrors, UndersizedArgumentsAreRejected) {
    Context& ctx = test::context();
    const int rows = 3, cols = 10;
    Tensor big = ctx.tensor({rows * cols}), small = ctx.tensor({rows * cols - 1});
    try {
        ops::softmax_forward(ctx, big, small, rows, cols);
        FAIL() << "expected InvalidArgument";
    } catch (const InvalidArgument& e) {
        EXPECT_NE(std::string(e.what()).find("softmax_forward"), std::string::npos) << e.what();
        EXPECT_NE(std::string(e.what()).find("'in'"), std::string::npos) << e.what();
    }
    EXPECT_THROW(ops::softmax_forward(ctx, small, big, rows, cols), InvalidArgument);
    EXPECT_THROW(ops::softmax_backward(ctx, big, big, small, rows, cols), InvalidArgument);
    EXPECT_THROW(ops::softmax_backward(ctx, small, big, big, rows, cols), InvalidArgument);
    EXPECT_THROW(ops::softmax_forward(ctx, big, big, -1, cols), InvalidArgument);
    EXPECT_THROW(ops::softmax_forward(ctx, big, big, rows, cols, INFINITY), InvalidArgument);
    ops::SoftmaxParams bad = ops::softmax_params(ctx.device());
    bad.row_local = 6;
    EXPECT_THROW(ops::softmax_forward(ctx, big, big, rows, cols, 1.f, bad), InvalidArgument);
}
