// AdamW against a double-precision host step over several steps (bias corrections from the step
// number), with and without weight decay and the device grad-scale path, including the full
// clipped step (sum of squares -> clip factor -> AdamW) with no host round trip; guards after
// every arena; bit-identical repeats; argument errors.
#include "runtime/ops/adamw.hpp"
#include "runtime/ops/reduce.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

using namespace gcray;

namespace {

struct State {
    std::vector<float> param, m, v;
};

// One AdamW step in double from the float state, as PyTorch's AdamW (decoupled decay).
void host_step(const State& s, const std::vector<float>& grad, double gscale,
               const ops::AdamWConfig& c, std::vector<double>& p, std::vector<double>& m,
               std::vector<double>& v) {
    const std::size_t n = grad.size();
    p.resize(n);
    m.resize(n);
    v.resize(n);
    const double bc1 = 1 - std::pow(double(c.beta1), c.step);
    const double bc2 = 1 - std::pow(double(c.beta2), c.step);
    for (std::size_t i = 0; i < n; ++i) {
        const double g = grad[i] * gscale;
        m[i] = c.beta1 * double(s.m[i]) + (1 - double(c.beta1)) * g;
        v[i] = c.beta2 * double(s.v[i]) + (1 - double(c.beta2)) * g * g;
        const double mhat = m[i] / bc1, vhat = v[i] / bc2;
        p[i] = s.param[i] - c.lr * (mhat / (std::sqrt(vhat) + c.eps) + c.weight_decay * s.param[i]);
    }
}

struct Arena {
    test::Guarded param, grad, m, v;
};

Arena make_arena(Context& ctx, const State& s) {
    const std::size_t n = s.param.size();
    Arena a{test::guarded(ctx, n), test::guarded(ctx, n), test::guarded(ctx, n),
            test::guarded(ctx, n)};
    test::upload_guarded(ctx, a.param, s.param);
    test::upload_guarded(ctx, a.m, s.m);
    test::upload_guarded(ctx, a.v, s.v);
    return a;
}

State download_state(Context& ctx, const Arena& a) {
    return {test::download_guarded(ctx, a.param), test::download_guarded(ctx, a.m),
            test::download_guarded(ctx, a.v)};
}

ops::AdamWParams config_params(int which) {
    if (which == 0)
        return ops::adamw_params(test::context().device());
    return {1, 32}; // scalar work-items
}

class AdamW : public ::testing::TestWithParam<int> {};

} // namespace

// Five steps; each device step is checked against a double step taken from the device's state
// before it, so float rounding does not compound into the comparison.
TEST_P(AdamW, StepsMatchDoubleHostStep) {
    const ops::AdamWParams p = config_params(GetParam());
    Context& ctx = test::context();
    for (const std::size_t n : {1, 7, 1000, 4099}) {
        for (const float wd : {0.f, 0.1f}) {
            for (const bool scaled : {false, true}) {
                SCOPED_TRACE("n " + std::to_string(n) + ", weight_decay " + std::to_string(wd) +
                             (scaled ? ", grad scale 0.37" : ""));
                State s{test::random_floats(n, 1), std::vector<float>(n, 0.f),
                        std::vector<float>(n, 0.f)};
                Arena a = make_arena(ctx, s);
                Tensor scale = ctx.tensor({1});
                ctx.write(scale, std::vector<float>{0.37f});
                ops::AdamWConfig c;
                c.lr = 1e-2f;
                c.beta1 = 0.9f;
                c.beta2 = 0.95f;
                c.eps = 1e-8f;
                c.weight_decay = wd;
                if (scaled)
                    c.grad_scale = scale;
                for (int step = 1; step <= 5; ++step) {
                    c.step = step;
                    const auto grad = test::random_floats(n, 100 + static_cast<unsigned>(step));
                    test::upload_guarded(ctx, a.grad, grad);
                    ops::adamw_step(ctx, a.param.view, a.grad.view, a.m.view, a.v.view, c, -1, p);
                    std::vector<double> rp, rm, rv;
                    host_step(s, grad, scaled ? 0.37f : 1.0, c, rp, rm, rv);
                    s = download_state(ctx, a);
                    EXPECT_TRUE(test::all_close(s.param, rp, 1e-6, 1e-6)) << "param, step " << step;
                    EXPECT_TRUE(test::all_close(s.m, rm, 1e-7, 1e-6)) << "m, step " << step;
                    EXPECT_TRUE(test::all_close(s.v, rv, 1e-8, 1e-6)) << "v, step " << step;
                    EXPECT_TRUE(test::bit_identical(test::download_guarded(ctx, a.grad), grad));
                }
            }
        }
    }
}

TEST_P(AdamW, RepeatedRunsAreBitIdentical) {
    const ops::AdamWParams p = config_params(GetParam());
    Context& ctx = test::context();
    const std::size_t n = 5001;
    const State s0{test::random_floats(n, 11), test::random_floats(n, 12, -0.1f, 0.1f),
                   test::random_floats(n, 13, 0.f, 0.01f)};
    const auto grad = test::random_floats(n, 14);
    ops::AdamWConfig c;
    c.weight_decay = 0.05f;
    c.step = 7;
    State out[2];
    for (State& o : out) {
        Arena a = make_arena(ctx, s0);
        test::upload_guarded(ctx, a.grad, grad);
        ops::adamw_step(ctx, a.param.view, a.grad.view, a.m.view, a.v.view, c, -1, p);
        o = download_state(ctx, a);
    }
    EXPECT_TRUE(test::bit_identical(out[0].param, out[1].param));
    EXPECT_TRUE(test::bit_identical(out[0].m, out[1].m));
    EXPECT_TRUE(test::bit_identical(out[0].v, out[1].v));
}

INSTANTIATE_TEST_SUITE_P(Tunables, AdamW, ::testing::Values(0, 1),
                         [](const ::testing::TestParamInfo<int>& i) {
                             return std::string(i.param == 0 ? "DeviceDefaults" : "Scalar");
                         });

// The clipped step as a trainer runs it, with nothing read back in between: the gradient norm
// (sqrt of 2.3e3 here) is above max_norm, so the factor clips.
TEST(AdamWClipped, GlobalNormClipOnDeviceMatchesHost) {
    Context& ctx = test::context();
    const std::size_t n = 7001;
    State s{test::random_floats(n, 21), std::vector<float>(n, 0.f), std::vector<float>(n, 0.f)};
    Arena a = make_arena(ctx, s);
    Tensor sumsq = ctx.tensor({1}), factor = ctx.tensor({1});
    Tensor ws = ctx.tensor({static_cast<std::int64_t>(ops::reduce_workspace(ctx.device()))});
    const float max_norm = 1.f;
    ops::AdamWConfig c;
    c.lr = 3e-3f;
    c.weight_decay = 0.01f;
    c.grad_scale = factor;
    for (int step = 1; step <= 3; ++step) {
        c.step = step;
        const auto grad = test::random_floats(n, 200 + static_cast<unsigned>(step), -1.f, 1.f);
        test::upload_guarded(ctx, a.grad, grad);
        ops::sum_squares(ctx, sumsq, ws, a.grad.view);
        ops::clip_factor(ctx, factor, sumsq, max_norm);
        ops::adamw_step(ctx, a.param.view, a.grad.view, a.m.view, a.v.view, c);

        double ss = 0;
        for (const float g : grad)
            ss += static_cast<double>(g) * g;
        const double f = std::min(1.0, max_norm / (std::sqrt(ss) + 1e-6));
        ASSERT_LT(f, 0.1) << "the test means to exercise clipping";
        std::vector<double> rp, rm, rv;
        host_step(s, grad, f, c, rp, rm, rv);
        s = download_state(ctx, a);
        EXPECT_TRUE(test::all_close(test::download(ctx, factor), {f}, 0, 1e-5)) << step;
        EXPECT_TRUE(test::all_close(s.param, rp, 1e-6, 1e-5)) << "param, step " << step;
        EXPECT_TRUE(test::all_close(s.m, rm, 1e-8, 1e-5)) << "m, step " << step;
        EXPECT_TRUE(test::all_close(s.v, rv, 1e-10, 1e-5)) << "v, step " << step;
    }
}

TEST(AdamWErrors, BadArgumentsAreRejected) {
    Context& ctx = test::context();
    Tensor big = ctx.tensor({100}), small = ctx.tensor({99});
    ops::AdamWConfig c;
    try {
        ops::adamw_step(ctx, big, big, small, big, c);
        FAIL() << "expected InvalidArgument";
    } catch (const InvalidArgument& e) {
        EXPECT_NE(std::string(e.what()).find("adamw_step"), std::string::npos) << e.what();
        EXPECT_NE(std::string(e.what()).find("'m'"), std::string::npos) << e.what();
    }
    EXPECT_THROW(ops::adamw_step(ctx, big, small, big, big, c), InvalidArgument);
    EXPECT_THROW(ops::adamw_step(ctx, big, big, big, small, c), InvalidArgument);
    EXPECT_THROW(ops::adamw_step(ctx, big, big, big, big, c, 101), InvalidArgument);
    ops::AdamWConfig bad = c;
    bad.step = 0;
    EXPECT_THROW(ops::adamw_step(ctx, big, big, big, big, bad), InvalidArgument);
    bad = c;
    bad.beta2 = 1.f;
    EXPECT_THROW(ops::adamw_step(ctx, big, big, big, big, bad), InvalidArgument);
    bad = c;
    bad.eps = 0.f;
    EXPECT_THROW(ops::adamw_step(ctx, big, big, big, big, bad), InvalidArgument);
    bad = c;
    bad.grad_scale = ctx.tensor({1}, DType::i32);
    EXPECT_THROW(ops::adamw_step(ctx, big, big, big, big, bad), InvalidArgument);
}
