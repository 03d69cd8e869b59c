// L1 loss pieces against double-precision host references: |x| and its sign backward (sign(0) =
// 0), the weighted mean |x| (no weights, a {0, 1} mask, positive weights, an all-zero mask, alpha
// and accumulate) into a device scalar under the device, tree and tiny-chunk tunables, its
// backward against the analytic gradient and central finite differences, views at odd offsets,
// sentinels and bit-identical repeats.
#include "runtime/ops/loss.hpp"
#include "tests/support/slice_pool.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

using namespace gcray;

namespace {

using Floats = std::vector<float>;

ops::LossParams config_params(int which) {
    if (which == 0)
        return ops::loss_params(test::context().device());
    if (which == 1)
        return {64, 16, 256}; // GPU style: trees over 64 work-items
    return {2, 5, 3};         // tiny chunks, a two-item tree
}

// The weight kinds of the mean: none (L_sdf), a {0, 1} mask (L_surf), positive weights, all zero.
enum Weights { kNone, kMask, kPositive, kZero };

Floats make_weights(Weights kind, std::size_t n, unsigned seed) {
    Floats w = test::random_floats(n, seed, 0.f, 1.f);
    for (float& v : w)
        v = kind == kMask ? (v < 0.4f ? 0.f : 1.f) : kind == kZero ? 0.f : v;
    return w;
}

// Values in [-1, -0.05] U [0.05, 1]: far enough from 0 for central differences of |x|.
Floats away_from_zero(std::size_t n, unsigned seed) {
    Floats x = test::random_floats(n, seed, -1.f, 1.f);
    for (float& v : x)
        v = v < 0 ? std::fmin(v, -0.05f) : std::fmax(v, 0.05f);
    return x;
}

struct MeanRef {
    double mean = 0, wsum = 0, abs_sum = 0;
};
MeanRef mean_ref(const Floats& x, const Floats* w) {
    MeanRef r;
    double num = 0;
    for (std::size_t i = 0; i < x.size(); ++i) {
        const double wi = w ? (*w)[i] : 1.0;
        num += std::fabs(x[i]) * wi;
        r.wsum += wi;
        r.abs_sum += std::fabs(x[i]) * wi;
    }
    r.mean = r.wsum > 0 ? num / r.wsum : 0;
    return r;
}

} // namespace

class AbsOps : public ::testing::TestWithParam<std::size_t> {};

TEST_P(AbsOps, ForwardAndSignBackwardMatchHost) {
    Context& ctx = test::context();
    const std::size_t n = GetParam();
    Floats x = test::random_floats(n, 1);
    for (std::size_t i = 0; i < n; i += 5)
        x[i] = i % 10 ? 0.f : -0.f; // sign(+-0) = 0
    const Floats g = test::random_floats(n, 2);
    Tensor tx = test::upload(ctx, x), tg = test::upload(ctx, g);
    test::Guarded out = test::guarded(ctx, n), dx = test::guarded(ctx, n);
    test::upload_guarded(ctx, out, {});
    test::upload_guarded(ctx, dx, {});
    ops::abs_forward(ctx, out.view, tx);
    ops::abs_backward(ctx, dx.view, tg, tx);
    std::vector<double> ref(n), ref_d(n);
    for (std::size_t i = 0; i < n; ++i) {
        ref[i] = std::fabs(x[i]);
        ref_d[i] = x[i] > 0 ? g[i] : x[i] < 0 ? -static_cast<double>(g[i]) : 0.0;
    }
    EXPECT_TRUE(test::close_logged("abs", test::download_guarded(ctx, out), ref, 0, 0));
    EXPECT_TRUE(test::close_logged("abs backward", test::download_guarded(ctx, dx), ref_d, 0, 0));
}

INSTANTIATE_TEST_SUITE_P(Sizes, AbsOps, ::testing::Values(1, 7, 257, 4099));

TEST(AbsOps, InPlaceAndNaN) {
    Context& ctx = test::context();
    const float nan = std::numeric_limits<float>::quiet_NaN();
    Tensor t = test::upload(ctx, {-2.f, 0.f, 3.f, nan});
    Tensor g = test::upload(ctx, {1.f, 1.f, 1.f, 1.f}), d = ctx.tensor({4});
    ops::abs_backward(ctx, d, g, t);
    ops::abs_forward(ctx, t, t);
    const Floats a = test::download(ctx, t), b = test::download(ctx, d);
    EXPECT_EQ(a[0], 2.f);
    EXPECT_EQ(a[2], 3.f);
    EXPECT_TRUE(std::isnan(a[3]));
    EXPECT_EQ(b[0], -1.f);
    EXPECT_EQ(b[1], 0.f);
    EXPECT_EQ(b[2], 1.f);
    EXPECT_TRUE(std::isnan(b[3])); // a NaN residual stays visible in the gradient
}

class MaskedMean : public ::testing::TestWithParam<int> {};

TEST_P(MaskedMean, ForwardAndBackwardMatchHost) {
    Context& ctx = test::context();
    const ops::LossParams p = config_params(GetParam());
    for (const std::size_t n : {1, 7, 4097, 100003}) {
        for (const Weights kind : {kNone, kMask, kPositive, kZero}) {
            const std::string label =
                "n " + std::to_string(n) + ", weights " + std::to_string(static_cast<int>(kind));
            SCOPED_TRACE(label);
            const Floats x = test::random_floats(n, 11), w = make_weights(kind, n, 12);
            const Floats* wp = kind == kNone ? nullptr : &w;
            Tensor tx = test::upload(ctx, x), tw = wp ? test::upload(ctx, w) : Tensor();
            test::Guarded out = test::guarded(ctx, 1), wsum = test::guarded(ctx, 1);
            test::Guarded ws = test::guarded(ctx, ops::masked_abs_mean_workspace_elements(p));
            test::Guarded dx = test::guarded(ctx, n);
            const float alpha = 0.75f, start = 0.5f, d_loss = -1.25f;
            test::upload_guarded(ctx, out, {start});
            test::upload_guarded(ctx, wsum, {});
            test::upload_guarded(ctx, ws, {});
            test::upload_guarded(ctx, dx, {});
            ops::masked_abs_mean(ctx, out.view, wsum.view, ws.view, tx, tw, -1, alpha, true, p);
            Tensor td = test::upload(ctx, {d_loss});
            ops::masked_abs_mean_backward(ctx, dx.view, td, tx, tw, wsum.view, -1, alpha);
            const MeanRef r = mean_ref(x, wp);
            // Float sums of n terms: relative error well under 1e-6 for these sizes.
            EXPECT_TRUE(test::close_logged("mean (" + label + ")", test::download_guarded(ctx, out),
                                           {start + alpha * r.mean}, 1e-7, 2e-6));
            EXPECT_TRUE(test::close_logged("weight sum", test::download_guarded(ctx, wsum),
                                           {r.wsum}, 0, 1e-6));
            std::vector<double> ref_d(n, 0.0);
            for (std::size_t i = 0; i < n; ++i)
                if (r.wsum > 0)
                    ref_d[i] = alpha * d_loss * (wp ? w[i] : 1.0) *
                               (x[i] > 0   ? 1.0
                                : x[i] < 0 ? -1.0
                                           : 0.0) /
                               r.wsum;
            EXPECT_TRUE(test::close_logged("mean backward", test::download_guarded(ctx, dx), ref_d,
                                           1e-12, 2e-6));
            test::download_guarded(ctx, ws); // sentinels after the workspace
            // Without accumulate the previous value is replaced.
            ops::masked_abs_mean(ctx, out.view, wsum.view, ws.view, tx, tw, -1, 1.f, false, p);
            EXPECT_TRUE(
                test::close_logged("mean", test::download_guarded(ctx, out), {r.mean}, 1e-7, 2e-6));
        }
    }
}

TEST_P(MaskedMean, RepeatedRunsAreBitIdentical) {
    Context& ctx = test::context();
    const ops::LossParams p = config_params(GetParam());
    const std::size_t n = 300007;
    const Floats x = test::random_floats(n, 21, -3.f, 3.f), w = make_weights(kPositive, n, 22);
    Tensor tx = test::upload(ctx, x), tw = test::upload(ctx, w);
    Tensor ws = ctx.tensor({static_cast<std::int64_t>(ops::masked_abs_mean_workspace_elements(p))});
    Tensor d = test::upload(ctx, {0.5f});
    Floats first;
    for (int run = 0; run < 3; ++run) {
        Tensor out = ctx.tensor({1}), wsum = ctx.tensor({1});
        Tensor dx = ctx.tensor({static_cast<std::int64_t>(n)});
        ops::masked_abs_mean(ctx, out, wsum, ws, tx, tw, -1, 1.f, false, p);
        ops::masked_abs_mean_backward(ctx, dx, d, tx, tw, wsum);
        Floats all = test::download(ctx, dx);
        all.push_back(test::download(ctx, out)[0]);
        all.push_back(test::download(ctx, wsum)[0]);
        if (run == 0)
            first = all;
        else
            EXPECT_TRUE(test::bit_identical(first, all));
    }
}

INSTANTIATE_TEST_SUITE_P(Tunables, MaskedMean, ::testing::Values(0, 1, 2),
                         [](const ::testing::TestParamInfo<int>& i) {
                             return std::string(i.param == 0   ? "DeviceDefaults"
                                                : i.param == 1 ? "WorkGroupTrees"
                                                               : "Tiny");
                         });

// L = alpha * mean_w |x|: the device backward against central differences of the double forward.
TEST(MaskedMeanBackward, MatchesFiniteDifferences) {
    Context& ctx = test::context();
    const std::size_t n = 23;
    const Floats x = away_from_zero(n, 31), w = make_weights(kMask, n, 32);
    const float alpha = 2.5f;
    Tensor tx = test::upload(ctx, x), tw = test::upload(ctx, w), d = test::upload(ctx, {1.f});
    Tensor out = ctx.tensor({1}), wsum = ctx.tensor({1}), dx = ctx.tensor({23});
    Tensor ws = ctx.tensor(
        {static_cast<std::int64_t>(ops::masked_abs_mean_workspace_elements(ctx.device()))});
    ops::masked_abs_mean(ctx, out, wsum, ws, tx, tw, -1, alpha);
    ops::masked_abs_mean_backward(ctx, dx, d, tx, tw, wsum, -1, alpha);
    std::vector<double> xd(x.begin(), x.end()), fd(n);
    auto loss = [&] {
        double num = 0, den = 0;
        for (std::size_t i = 0; i < n; ++i) {
            num += std::fabs(xd[i]) * w[i];
            den += w[i];
        }
        return alpha * num / den;
    };
    const double h = 1e-4;
    for (std::size_t i = 0; i < n; ++i) {
        const double keep = xd[i];
        xd[i] = keep + h;
        const double lp = loss();
        xd[i] = keep - h;
        const double lm = loss();
        xd[i] = keep;
        fd[i] = (lp - lm) / (2 * h);
    }
    EXPECT_TRUE(test::close_logged("mean backward vs finite differences", test::download(ctx, dx),
                                   fd, 1e-7, 1e-5));
    // The same for |x| alone: L = sum g_i |x_i|.
    const Floats g = test::random_floats(n, 33);
    Tensor tg = test::upload(ctx, g), da = ctx.tensor({23});
    ops::abs_backward(ctx, da, tg, tx);
    for (std::size_t i = 0; i < n; ++i)
        fd[i] = g[i] * (std::fabs(xd[i] + h) - std::fabs(xd[i] - h)) / (2 * h);
    EXPECT_TRUE(test::close_logged("abs backward vs finite differences", test::download(ctx, da),
                                   fd, 1e-7, 1e-5));
}

// Views at odd offsets of one shared buffer, bit for bit against tensors of their own.
TEST(LossViews, OddOffsetsMatchOwnTensors) {
    Context& ctx = test::context();
    const std::size_t n = 5001;
    const auto nn = static_cast<std::int64_t>(n);
    const Floats x = test::random_floats(n, 41), w = make_weights(kMask, n, 42);
    const auto wsn =
        static_cast<std::int64_t>(ops::masked_abs_mean_workspace_elements(ctx.device()));
    test::SlicePool pool(ctx, 5 * n + 200);
    Tensor px = pool.place({nn}, x, "x"), pw = pool.place({nn}, w, "w");
    Tensor pd = pool.place({1}, {0.5f}, "d_loss"), pws = pool.place({wsn}, {}, "workspace");
    Tensor pout = pool.place({1}, {}, "loss"), psum = pool.place({1}, {}, "wsum");
    Tensor pdx = pool.place({nn}, {}, "d_x"), pabs = pool.place({nn}, {}, "abs");
    pool.upload();
    Tensor tx = test::upload(ctx, x), tw = test::upload(ctx, w), td = test::upload(ctx, {0.5f});
    Tensor tws = ctx.tensor({wsn}), tout = ctx.tensor({1}), tsum = ctx.tensor({1});
    Tensor tdx = ctx.tensor({nn}), tabs = ctx.tensor({nn});
    ops::masked_abs_mean(ctx, pout, psum, pws, px, pw);
    ops::masked_abs_mean_backward(ctx, pdx, pd, px, pw, psum);
    ops::abs_forward(ctx, pabs, px);
    ops::masked_abs_mean(ctx, tout, tsum, tws, tx, tw);
    ops::masked_abs_mean_backward(ctx, tdx, td, tx, tw, tsum);
    ops::abs_forward(ctx, tabs, tx);
    EXPECT_TRUE(test::bit_identical(test::download(ctx, pout), test::download(ctx, tout)));
    EXPECT_TRUE(test::bit_identical(test::download(ctx, psum), test::download(ctx, tsum)));
    EXPECT_TRUE(test::bit_identical(test::download(ctx, pdx), test::download(ctx, tdx)));
    EXPECT_TRUE(test::bit_identical(test::download(ctx, pabs), test::download(ctx, tabs)));
    EXPECT_TRUE(pool.guards_intact());
}

TEST(LossErrors, BadArgumentsAreRejected) {
    Context& ctx = test::context();
    Tensor x = ctx.tensor({100}), small = ctx.tensor({99}), one = ctx.tensor({1});
    Tensor one2 = ctx.tensor({1});
    const auto wsn =
        static_cast<std::int64_t>(ops::masked_abs_mean_workspace_elements(ctx.device()));
    Tensor ws = ctx.tensor({wsn});
    EXPECT_THROW(ops::abs_forward(ctx, small, x), InvalidArgument);
    EXPECT_THROW(ops::abs_forward(ctx, x.slice(1, {99}), x.slice(0, {99})), InvalidArgument);
    EXPECT_THROW(ops::masked_abs_mean(ctx, one, one2, ws, x, small), InvalidArgument);
    EXPECT_THROW(ops::masked_abs_mean(ctx, one, one2, ws.prefix({wsn - 1}), x, Tensor()),
                 InvalidArgument);
    EXPECT_THROW(ops::masked_abs_mean(ctx, one, one, ws, x, Tensor()), InvalidArgument);
    EXPECT_THROW(ops::masked_abs_mean(ctx, ws.slice(0, {1}), one2, ws, x, Tensor()),
                 InvalidArgument);
    EXPECT_THROW(ops::masked_abs_mean_backward(ctx, x, x.slice(3, {1}), x, Tensor(), one),
                 InvalidArgument);
    EXPECT_THROW(ops::masked_abs_mean(ctx, one, one2, ws, x, Tensor(), -1, 1.f, false,
                                      ops::LossParams{3, 4, 4}),
                 InvalidArgument);
    EXPECT_NO_THROW(ops::masked_abs_mean(ctx, one, one2, ws, x, Tensor(), 0)); // n = 0 gives 0
    EXPECT_EQ(test::download(ctx, one)[0], 0.f);
}
