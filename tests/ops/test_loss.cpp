// L1 loss pieces against double-precision host references: |x| and its sign backward (sign(0) =
// 0), the weighted mean |x| (no weights, a {0, 1} mask, positive weights, an all-zero mask, alpha
// and accumulate) into a device scalar under the device, tree and tiny-chunk tunables, its
// backward against the analytic gradient and central finite differences, views at odd offsets,
// sentinels and bit-identical repeats. The same for the eikonal loss by central differences: its
// sample points, the loss of sample values (points with |g| = 0 included) and of analytic fields
// sampled at those points, and its backward.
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

std::string tunables_name(const ::testing::TestParamInfo<int>& i) {
    return i.param == 0 ? "DeviceDefaults" : i.param == 1 ? "WorkGroupTrees" : "Tiny";
}

INSTANTIATE_TEST_SUITE_P(Tunables, MaskedMean, ::testing::Values(0, 1, 2), tunables_name);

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

namespace {

// Six samples per point as F at x +- h e_k would give them: a base value b_i and a gradient g_i
// with |g_i| in about [0, 2.2], sdf6[i, 2k] = b + h g_k, sdf6[i, 2k + 1] = b - h g_k. Every 11th
// point has six equal samples (|g| = 0: the subgradient case).
Floats eikonal_samples(std::size_t n, float h, unsigned seed) {
    const Floats b = test::random_floats(n, seed, -1.f, 1.f);
    const Floats g = test::random_floats(3 * n, seed + 1, -1.3f, 1.3f);
    Floats s(6 * n);
    for (std::size_t i = 0; i < n; ++i)
        for (std::size_t k = 0; k < 3; ++k) {
            const float d = i % 11 == 3 ? 0.f : h * g[3 * i + k];
            s[6 * i + 2 * k] = b[i] + d;
            s[6 * i + 2 * k + 1] = b[i] - d;
        }
    return s;
}

// The eikonal loss alpha mean (|g| - 1)^2 of float samples in double, and its gradient for the
// upstream gradient d_loss (0 at |g| = 0).
struct EikonalRef {
    double loss = 0;
    std::vector<double> grad;
};
EikonalRef eikonal_ref(const std::vector<double>& s, double h, double alpha, double d_loss) {
    const std::size_t n = s.size() / 6;
    EikonalRef r;
    r.grad.assign(s.size(), 0.0);
    for (std::size_t i = 0; i < n; ++i) {
        double g[3], len2 = 0;
        for (std::size_t k = 0; k < 3; ++k) {
            g[k] = (s[6 * i + 2 * k] - s[6 * i + 2 * k + 1]) / (2 * h);
            len2 += g[k] * g[k];
        }
        const double len = std::sqrt(len2);
        r.loss += (len - 1) * (len - 1);
        for (std::size_t k = 0; k < 3 && len > 0; ++k) {
            const double d =
                alpha * d_loss / static_cast<double>(n) * 2 * (len - 1) * g[k] / len / (2 * h);
            r.grad[6 * i + 2 * k] = d;
            r.grad[6 * i + 2 * k + 1] = -d;
        }
    }
    r.loss = n > 0 ? alpha * r.loss / static_cast<double>(n) : 0.0;
    return r;
}
EikonalRef eikonal_ref(const Floats& s, double h, double alpha, double d_loss) {
    return eikonal_ref(std::vector<double>(s.begin(), s.end()), h, alpha, d_loss);
}

Tensor eikonal_workspace(Context& ctx, const ops::LossParams& p) {
    return ctx.tensor({static_cast<std::int64_t>(ops::eikonal_loss_workspace_elements(p))});
}

} // namespace

class EikonalPoints : public ::testing::TestWithParam<std::size_t> {};

TEST_P(EikonalPoints, MatchHost) {
    Context& ctx = test::context();
    const std::size_t n = GetParam();
    const float h = 0.0125f;
    const Floats x = test::random_floats(3 * n, 51, -1.f, 1.f);
    Tensor tx = test::upload(ctx, x);
    test::Guarded out = test::guarded(ctx, 18 * n);
    test::upload_guarded(ctx, out, {});
    ops::eikonal_points(ctx, out.view, tx, h);
    std::vector<double> ref(18 * n);
    Floats ref_f(18 * n);
    for (std::size_t i = 0; i < n; ++i)
        for (std::size_t s = 0; s < 6; ++s)
            for (std::size_t j = 0; j < 3; ++j) {
                const double step = j == s / 2 ? (s % 2 ? -1.0 : 1.0) * h : 0.0;
                ref[(6 * i + s) * 3 + j] = x[3 * i + j] + step;
                ref_f[(6 * i + s) * 3 + j] = x[3 * i + j] + static_cast<float>(step);
            }
    const Floats got = test::download_guarded(ctx, out);
    // A float sum rounds once: within half an ulp of the exact x +- h, and equal to the host's.
    EXPECT_TRUE(test::close_logged("eikonal points n " + std::to_string(n), got, ref, 0, 6e-8));
    EXPECT_TRUE(test::bit_identical(got, ref_f));
}

INSTANTIATE_TEST_SUITE_P(Sizes, EikonalPoints, ::testing::Values(1, 7, 4099));

class EikonalLoss : public ::testing::TestWithParam<int> {};

TEST_P(EikonalLoss, ForwardAndBackwardMatchHost) {
    Context& ctx = test::context();
    const ops::LossParams p = config_params(GetParam());
    const float h = 0.01f, alpha = 0.75f, start = 0.5f, d_loss = -1.25f;
    for (const std::size_t n : {1, 7, 4097, 100003}) {
        SCOPED_TRACE("n " + std::to_string(n));
        const Floats s = eikonal_samples(n, h, 61);
        Tensor ts = test::upload(ctx, s), td = test::upload(ctx, {d_loss});
        test::Guarded out = test::guarded(ctx, 1), ds = test::guarded(ctx, 6 * n);
        test::Guarded ws = test::guarded(ctx, ops::eikonal_loss_workspace_elements(p));
        test::upload_guarded(ctx, out, {start});
        test::upload_guarded(ctx, ws, {});
        test::upload_guarded(ctx, ds, {});
        ops::eikonal_loss(ctx, out.view, ws.view, ts, h, -1, alpha, true, p);
        ops::eikonal_loss_backward(ctx, ds.view, td, ts, h, static_cast<long>(n), alpha);
        const EikonalRef r = eikonal_ref(s, h, alpha, d_loss);
        EXPECT_TRUE(test::close_logged("eikonal loss n " + std::to_string(n),
                                       test::download_guarded(ctx, out), {start + r.loss}, 1e-7,
                                       2e-6));
        // Gradients are of size alpha |d_loss| / (n h): the absolute tolerance scales with it.
        const double unit = alpha * std::fabs(d_loss) / (static_cast<double>(n) * h);
        EXPECT_TRUE(test::close_logged("eikonal backward n " + std::to_string(n),
                                       test::download_guarded(ctx, ds), r.grad, 2e-6 * unit, 1e-5));
        test::download_guarded(ctx, ws); // sentinels after the workspace
        ops::eikonal_loss(ctx, out.view, ws.view, ts, h, static_cast<long>(n), 1.f, false, p);
        EXPECT_TRUE(test::close_logged("eikonal loss, alpha 1", test::download_guarded(ctx, out),
                                       {r.loss / alpha}, 1e-7, 2e-6));
    }
}

TEST_P(EikonalLoss, RepeatedRunsAreBitIdentical) {
    Context& ctx = test::context();
    const ops::LossParams p = config_params(GetParam());
    const std::size_t n = 65537; // 393222 samples: many chunks under every tunable set
    const float h = 0.005f;
    const Floats s = eikonal_samples(n, h, 71);
    Tensor ts = test::upload(ctx, s), ws = eikonal_workspace(ctx, p), d = test::upload(ctx, {0.5f});
    Floats first;
    for (int run = 0; run < 3; ++run) {
        Tensor out = ctx.tensor({1}), ds = ctx.tensor({static_cast<std::int64_t>(6 * n)});
        ops::eikonal_loss(ctx, out, ws, ts, h, -1, 1.f, false, p);
        ops::eikonal_loss_backward(ctx, ds, d, ts, h);
        Floats all = test::download(ctx, ds);
        all.push_back(test::download(ctx, out)[0]);
        if (run == 0)
            first = all;
        else
            EXPECT_TRUE(test::bit_identical(first, all));
    }
}

INSTANTIATE_TEST_SUITE_P(Tunables, EikonalLoss, ::testing::Values(0, 1, 2), tunables_name);

// L = alpha * mean (|g| - 1)^2 as a function of the samples: the device backward against central
// differences of the double loss (points with |g| = 0 excluded: the loss is not differentiable
// there).
TEST(EikonalLossBackward, MatchesFiniteDifferences) {
    Context& ctx = test::context();
    const std::size_t n = 23;
    const float h = 0.02f, alpha = 1.5f, d_loss = 0.8f;
    Floats s = eikonal_samples(n, h, 81);
    for (std::size_t i = 3; i < n; i += 11) // give the |g| = 0 points a gradient of 0.7 along y
        for (std::size_t k = 2; k < 4; ++k)
            s[6 * i + k] += k == 2 ? 0.7f * h : -0.7f * h;
    Tensor ts = test::upload(ctx, s), td = test::upload(ctx, {d_loss});
    Tensor ds = ctx.tensor({static_cast<std::int64_t>(6 * n)});
    ops::eikonal_loss_backward(ctx, ds, td, ts, h, -1, alpha);
    std::vector<double> sd(s.begin(), s.end()), fd(s.size());
    const double eps = 1e-5;
    for (std::size_t i = 0; i < sd.size(); ++i) {
        const double keep = sd[i];
        sd[i] = keep + eps;
        const double lp = eikonal_ref(sd, h, alpha, d_loss).loss;
        sd[i] = keep - eps;
        const double lm = eikonal_ref(sd, h, alpha, d_loss).loss;
        sd[i] = keep;
        fd[i] = d_loss * (lp - lm) / (2 * eps);
    }
    EXPECT_TRUE(test::close_logged("eikonal backward vs finite differences",
                                   test::download(ctx, ds), fd, 1e-5, 1e-5));
}

// The whole path: sample points of eikonal_points(), an analytic field F = c (|x| - r) evaluated
// at them on the host, and the loss: against the double loss of those samples, and against the
// field's true (c - 1)^2 (|grad F| = c; the central differences of |x| err by O(h^2 / |x|^2)).
TEST(EikonalLoss, OfAnalyticFieldsThroughSamplePoints) {
    Context& ctx = test::context();
    const std::size_t n = 2001;
    const float h = 1e-3f;
    auto norm = [](const float* v) {
        return std::sqrt(static_cast<double>(v[0]) * v[0] + static_cast<double>(v[1]) * v[1] +
                         static_cast<double>(v[2]) * v[2]);
    };
    Floats x = test::random_floats(3 * n, 91, -1.f, 1.f);
    for (std::size_t i = 0; i < n; ++i) { // |x| >= 0.3: away from the kink of |x| at 0
        const double len = norm(&x[3 * i]);
        if (len < 0.3)
            for (std::size_t j = 0; j < 3; ++j)
                x[3 * i + j] = static_cast<float>(x[3 * i + j] * (0.3 + len) / len);
    }
    Tensor tx = test::upload(ctx, x), ws = eikonal_workspace(ctx, ops::loss_params(ctx.device()));
    Tensor p6 = ctx.tensor({static_cast<std::int64_t>(n), 6, 3}), out = ctx.tensor({1});
    ops::eikonal_points(ctx, p6, tx, h);
    const Floats pts = test::download(ctx, p6);
    for (const double c : {1.0, 2.0, 0.5}) {
        Floats s(6 * n);
        for (std::size_t e = 0; e < 6 * n; ++e)
            s[e] = static_cast<float>(c * (norm(&pts[3 * e]) - 0.5));
        ops::eikonal_loss(ctx, out, ws, test::upload(ctx, s), h);
        const Floats got = test::download(ctx, out);
        // The float rounding of the samples and points (about 5e-5 c in g per point, at random)
        // dominates the central differences' O(h^2 / |x|^2).
        EXPECT_TRUE(test::close_logged("eikonal loss of " + std::to_string(c) + " (|x| - 0.5)", got,
                                       {eikonal_ref(s, h, 1.0, 1.0).loss}, 1e-7, 2e-6));
        EXPECT_TRUE(test::close_logged("  vs (c - 1)^2", got, {(c - 1) * (c - 1)}, 2e-4, 0));
    }
}

// Views at odd offsets of one shared buffer, bit for bit against tensors of their own, with the
// backward also in place (d_sdf6 = sdf6).
TEST(EikonalViews, OddOffsetsMatchOwnTensors) {
    Context& ctx = test::context();
    const std::size_t n = 1003;
    const auto nn = static_cast<std::int64_t>(n);
    const float h = 0.01f;
    const Floats x = test::random_floats(3 * n, 101), s = eikonal_samples(n, h, 102);
    const auto wsn = static_cast<std::int64_t>(ops::eikonal_loss_workspace_elements(ctx.device()));
    test::SlicePool pool(ctx, 40 * n + 1000);
    Tensor px = pool.place({nn, 3}, x, "points"), pp6 = pool.place({nn, 6, 3}, {}, "points6");
    Tensor ps = pool.place({nn, 6}, s, "sdf6"), pin = pool.place({nn, 6}, s, "sdf6 in place");
    Tensor pd = pool.place({1}, {0.5f}, "d_loss"), pws = pool.place({wsn}, {}, "workspace");
    Tensor pout = pool.place({1}, {0.25f}, "loss"), pds = pool.place({nn, 6}, {}, "d_sdf6");
    pool.upload();
    Tensor tx = test::upload(ctx, x), ts = test::upload(ctx, s), td = test::upload(ctx, {0.5f});
    Tensor tp6 = ctx.tensor({nn, 6, 3}), tws = ctx.tensor({wsn}), tout = test::upload(ctx, {0.25f});
    Tensor tds = ctx.tensor({nn, 6});
    ops::eikonal_points(ctx, pp6, px, h);
    ops::eikonal_loss(ctx, pout, pws, ps, h, -1, 2.f, true);
    ops::eikonal_loss_backward(ctx, pds, pd, ps, h, -1, 2.f);
    ops::eikonal_loss_backward(ctx, pin, pd, pin, h, -1, 2.f);
    ops::eikonal_points(ctx, tp6, tx, h);
    ops::eikonal_loss(ctx, tout, tws, ts, h, -1, 2.f, true);
    ops::eikonal_loss_backward(ctx, tds, td, ts, h, -1, 2.f);
    EXPECT_TRUE(test::bit_identical(test::download(ctx, pp6), test::download(ctx, tp6)));
    EXPECT_TRUE(test::bit_identical(test::download(ctx, pout), test::download(ctx, tout)));
    EXPECT_TRUE(test::bit_identical(test::download(ctx, pds), test::download(ctx, tds)));
    EXPECT_TRUE(test::bit_identical(test::download(ctx, pin), test::download(ctx, tds)));
    EXPECT_TRUE(pool.guards_intact());
}

TEST(EikonalErrors, BadArgumentsAreRejected) {
    Context& ctx = test::context();
    Tensor x = ctx.tensor({10, 3}), p6 = ctx.tensor({10, 6, 3}), s = ctx.tensor({10, 6});
    Tensor ds = ctx.tensor({10, 6}), one = ctx.tensor({1}), d = test::upload(ctx, {1.f});
    Tensor ws = eikonal_workspace(ctx, ops::loss_params(ctx.device()));
    const float nan = std::numeric_limits<float>::quiet_NaN(),
                inf = std::numeric_limits<float>::infinity();
    EXPECT_THROW(ops::eikonal_points(ctx, p6, x, 0.f), InvalidArgument);
    EXPECT_THROW(ops::eikonal_points(ctx, p6, x, nan), InvalidArgument);
    EXPECT_THROW(ops::eikonal_points(ctx, p6.slice(0, {170}), x, 0.1f), InvalidArgument);
    EXPECT_THROW(ops::eikonal_points(ctx, p6, p6.slice(5, {30}), 0.1f), InvalidArgument); // overlap
    EXPECT_THROW(ops::eikonal_loss(ctx, one, ws, s, -0.1f), InvalidArgument);
    EXPECT_THROW(ops::eikonal_loss(ctx, one, ws, s, 0.1f, 11), InvalidArgument); // sdf6 too small
    EXPECT_THROW(ops::eikonal_loss(ctx, one, ws, s, 0.1f, -1, inf), InvalidArgument);
    EXPECT_THROW(ops::eikonal_loss(ctx, ws.slice(0, {1}), ws, s, 0.1f), InvalidArgument);
    EXPECT_THROW(ops::eikonal_loss(ctx, s.slice(7, {1}), ws, s, 0.1f), InvalidArgument);
    const auto wsn = static_cast<std::int64_t>(ws.numel());
    if (wsn > 1) {
        EXPECT_THROW(ops::eikonal_loss(ctx, one, ws.prefix({wsn - 1}), s, 0.1f), InvalidArgument);
    }
    EXPECT_THROW(ops::eikonal_loss_backward(ctx, ds, ds.slice(3, {1}), s, 0.1f), InvalidArgument);
    EXPECT_THROW(ops::eikonal_loss_backward(ctx, s.slice(1, {54}), d, s.slice(0, {54}), 0.1f, 9),
                 InvalidArgument); // a shifted view of sdf6
    EXPECT_THROW(ops::eikonal_loss_backward(ctx, ds, d, s, 0.f), InvalidArgument);
    // n = 0: a loss of 0 (plus the old value with accumulate), no gradient to write.
    Tensor acc = test::upload(ctx, {3.f});
    EXPECT_NO_THROW(ops::eikonal_loss(ctx, one, ws, s, 0.1f, 0));
    EXPECT_NO_THROW(ops::eikonal_loss(ctx, acc, ws, s, 0.1f, 0, 1.f, true));
    EXPECT_NO_THROW(ops::eikonal_loss_backward(ctx, ds, d, s, 0.1f, 0));
    EXPECT_NO_THROW(ops::eikonal_points(ctx, p6, x, 0.1f, 0));
    EXPECT_EQ(test::download(ctx, one)[0], 0.f);
    EXPECT_EQ(test::download(ctx, acc)[0], 3.f);
}
