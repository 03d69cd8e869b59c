// GELU (tanh approximation), SiLU and softplus: forward and backward against double-precision
// host references at sizes that are not multiples of the vector width or work-group, with
// guards; backward against central finite differences; extreme inputs stay finite; bit-identical
// repeats; aliasing; undersized-argument errors. Runs under the device defaults and scalar
// tunables.
#include "runtime/ops/activation.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

using namespace gcray;

namespace {

constexpr double kSqrt2OverPi = 0.79788456080286535588;

double f_ref(ops::Activation a, double x, double beta) {
    switch (a) {
    case ops::Activation::gelu:
        return 0.5 * x * (1 + std::tanh(kSqrt2OverPi * (x + 0.044715 * x * x * x)));
    case ops::Activation::silu:
        return x / (1 + std::exp(-x));
    case ops::Activation::softplus: {
        const double z = beta * x;
        return (std::max(z, 0.0) + std::log1p(std::exp(-std::fabs(z)))) / beta;
    }
    }
    return 0;
}

double df_ref(ops::Activation a, double x, double beta) {
    switch (a) {
    case ops::Activation::gelu: {
        const double t = std::tanh(kSqrt2OverPi * (x + 0.044715 * x * x * x));
        return 0.5 * (1 + t) + 0.5 * x * (1 - t * t) * kSqrt2OverPi * (1 + 3 * 0.044715 * x * x);
    }
    case ops::Activation::silu: {
        const double s = 1 / (1 + std::exp(-x));
        return s * (1 + x * (1 - s));
    }
    case ops::Activation::softplus:
        return 1 / (1 + std::exp(-beta * x));
    }
    return 0;
}

struct Case {
    ops::Activation kind;
    float beta;
};
const std::vector<Case> kCases = {{ops::Activation::gelu, 1.f},
                                  {ops::Activation::silu, 1.f},
                                  {ops::Activation::softplus, 1.f},
                                  {ops::Activation::softplus, 100.f}};

std::string case_name(const Case& c) {
    return std::string(ops::activation_name(c.kind)) + " beta " + std::to_string(c.beta);
}

ops::ActivationParams config_params(int which) {
    if (which == 0)
        return ops::activation_params(test::context().device());
    return {1, 32}; // scalar work-items, as on GPUs that prefer them
}

struct DeviceRun {
    std::vector<float> out, d_in;
};

DeviceRun run_device(const Case& c, const std::vector<float>& x, const std::vector<float>& dy,
                     const ops::ActivationParams& p) {
    Context& ctx = test::context();
    const std::size_t n = x.size();
    Tensor tx = test::upload(ctx, x), tdy = test::upload(ctx, dy);
    test::Guarded out = test::guarded(ctx, n), d_in = test::guarded(ctx, n);
    test::upload_guarded(ctx, out, {});
    test::upload_guarded(ctx, d_in, {});
    ops::activation_forward(ctx, c.kind, out.view, tx, -1, c.beta, p);
    ops::activation_backward(ctx, c.kind, d_in.view, tdy, tx, -1, c.beta, p);
    return {test::download_guarded(ctx, out), test::download_guarded(ctx, d_in)};
}

class Activations : public ::testing::TestWithParam<int> {};

} // namespace

TEST_P(Activations, ForwardAndBackwardMatchHostReference) {
    const ops::ActivationParams p = config_params(GetParam());
    for (const Case& c : kCases) {
        for (const std::size_t n : {1, 7, 17, 255, 1000, 4099}) {
            SCOPED_TRACE(case_name(c) + ", n " + std::to_string(n));
            const auto x = test::random_floats(n, 1, -6.f, 6.f);
            const auto dy = test::random_floats(n, 2);
            const DeviceRun d = run_device(c, x, dy, p);
            std::vector<double> fr(n), br(n);
            for (std::size_t i = 0; i < n; ++i) {
                fr[i] = f_ref(c.kind, x[i], c.beta);
                br[i] = dy[i] * df_ref(c.kind, x[i], c.beta);
            }
            EXPECT_TRUE(test::all_close(d.out, fr, 2e-6, 2e-6)) << "forward";
            EXPECT_TRUE(test::all_close(d.d_in, br, 2e-6, 2e-6)) << "backward";
        }
    }
}

// L = sum(f(x) * W): the device backward with d_out = W against central differences (step 1e-5,
// in double) of the double forward. Tolerance 1e-5 absolute + 1e-4 relative.
TEST_P(Activations, BackwardMatchesFiniteDifferences) {
    const ops::ActivationParams p = config_params(GetParam());
    const double h = 1e-5;
    for (const Case& c : kCases) {
        SCOPED_TRACE(case_name(c));
        const std::size_t n = 37;
        auto x = test::random_floats(n, 11, -4.f, 4.f);
        x[0] = 0.f; // the kink region of softplus with a large beta, GELU's and SiLU's origin
        const auto w = test::random_floats(n, 12);
        const DeviceRun d = run_device(c, x, w, p);
        std::vector<double> fd(n);
        for (std::size_t i = 0; i < n; ++i)
            fd[i] = w[i] * (f_ref(c.kind, x[i] + h, c.beta) - f_ref(c.kind, x[i] - h, c.beta)) /
                    (2 * h);
        EXPECT_TRUE(test::all_close(d.d_in, fd, 1e-5, 1e-4));
    }
}

// Inputs far outside the usual range: no NaN or inf, and the asymptotes (GELU/SiLU -> x or 0,
// softplus -> x or 0, their derivatives -> 1 or 0).
TEST_P(Activations, ExtremeInputsStayFinite) {
    const ops::ActivationParams p = config_params(GetParam());
    const std::vector<float> x = {-1e30f, -1e4f, -100.f, -30.f, 30.f, 100.f, 1e4f, 1e30f, -0.f};
    const std::vector<float> dy(x.size(), 1.f);
    for (const Case& c : kCases) {
        SCOPED_TRACE(case_name(c));
        const DeviceRun d = run_device(c, x, dy, p);
        std::vector<double> fr(x.size()), br(x.size());
        for (std::size_t i = 0; i < x.size(); ++i) {
            fr[i] = f_ref(c.kind, x[i], c.beta);
            br[i] = df_ref(c.kind, x[i], c.beta);
        }
        EXPECT_TRUE(test::all_close(d.out, fr, 1e-6, 1e-6)) << "forward";
        EXPECT_TRUE(test::all_close(d.d_in, br, 1e-6, 1e-6)) << "backward";
    }
}

TEST_P(Activations, RepeatedRunsAreBitIdentical) {
    const ops::ActivationParams p = config_params(GetParam());
    const auto x = test::random_floats(5001, 21, -5.f, 5.f), dy = test::random_floats(5001, 22);
    for (const Case& c : kCases) {
        const DeviceRun a = run_device(c, x, dy, p), b = run_device(c, x, dy, p);
        EXPECT_TRUE(test::bit_identical(a.out, b.out)) << case_name(c);
        EXPECT_TRUE(test::bit_identical(a.d_in, b.d_in)) << case_name(c);
    }
}

INSTANTIATE_TEST_SUITE_P(Tunables, Activations, ::testing::Values(0, 1),
                         [](const ::testing::TestParamInfo<int>& i) {
                             return std::string(i.param == 0 ? "DeviceDefaults" : "Scalar");
                         });

TEST(ActivationAliasing, OutputsMayAliasInputs) {
    Context& ctx = test::context();
    const auto x = test::random_floats(1001, 31, -3.f, 3.f), dy = test::random_floats(1001, 32);
    const Case c{ops::Activation::gelu, 1.f};
    const DeviceRun ref = run_device(c, x, dy, ops::activation_params(ctx.device()));
    Tensor t = test::upload(ctx, x), g = test::upload(ctx, dy), tx = test::upload(ctx, x);
    ops::gelu_forward(ctx, t, t);
    EXPECT_TRUE(test::bit_identical(test::download(ctx, t), ref.out));
    ops::gelu_backward(ctx, g, g, tx);
    EXPECT_TRUE(test::bit_identical(test::download(ctx, g), ref.d_in));
}

TEST(ActivationErrors, UndersizedArgumentsAndBadBetaAreRejected) {
    Context& ctx = test::context();
    Tensor big = ctx.tensor({100}), small = ctx.tensor({99});
    try {
        ops::silu_forward(ctx, big, small);
        FAIL() << "expected InvalidArgument";
    } catch (const InvalidArgument& e) {
        EXPECT_NE(std::string(e.what()).find("silu_forward"), std::string::npos) << e.what();
        EXPECT_NE(std::string(e.what()).find("'in'"), std::string::npos) << e.what();
    }
    EXPECT_THROW(ops::gelu_backward(ctx, big, small, big), InvalidArgument);
    EXPECT_THROW(ops::gelu_backward(ctx, big, big, small), InvalidArgument);
    EXPECT_THROW(ops::gelu_forward(ctx, small, big, 100), InvalidArgument);
    EXPECT_THROW(ops::softplus_forward(ctx, big, big, 0.f), InvalidArgument);
    EXPECT_THROW(ops::softplus_backward(ctx, big, big, big, -1.f), InvalidArgument);
}
