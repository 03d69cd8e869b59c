// Ray ops against double-precision host references: endpoints forward, their backward against
// the analytic gradient and central finite differences, the reverse-step fix-up (including zero,
// tiny and NaN directions, in place), views at odd offsets, sentinels and bit-identical repeats.
#include "runtime/ops/rays.hpp"
#include "tests/support/slice_pool.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <vector>

using namespace gcray;

namespace {

using Floats = std::vector<float>;

// all_close, with the max error printed so test logs record it.
::testing::AssertionResult close(const char* what, const Floats& got,
                                 const std::vector<double>& ref, double atol, double rtol) {
    ::testing::AssertionResult r = test::all_close(got, ref, atol, rtol);
    std::printf("  %s: %s\n", what, r.message());
    return r;
}

std::int64_t i64(std::size_t n) {
    return static_cast<std::int64_t>(n);
}

// n random rays: directions not normalised (the fix-up's input), moments and depths in [-1, 1].
Floats random_rays(int n, unsigned seed) {
    return test::random_floats(static_cast<std::size_t>(n) * 7, seed, -1.f, 1.f);
}

void endpoint_ref(const double* r, double* e) {
    const double v[3] = {r[0], r[1], r[2]}, m[3] = {r[3], r[4], r[5]};
    e[0] = v[1] * m[2] - v[2] * m[1] + r[6] * v[0];
    e[1] = v[2] * m[0] - v[0] * m[2] + r[6] * v[1];
    e[2] = v[0] * m[1] - v[1] * m[0] + r[6] * v[2];
}

std::vector<double> endpoints_ref(const Floats& rays) {
    const std::size_t n = rays.size() / 7;
    std::vector<double> e(n * 3);
    for (std::size_t i = 0; i < n; ++i) {
        double r[7];
        for (int k = 0; k < 7; ++k)
            r[k] = rays[i * 7 + k];
        endpoint_ref(r, &e[i * 3]);
    }
    return e;
}

std::vector<double> fixup_ref(const Floats& rays) {
    std::vector<double> out(rays.begin(), rays.end());
    for (std::size_t i = 0; i < rays.size() / 7; ++i) {
        double* r = &out[i * 7];
        const double len = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
        if (len == 0) {
            r[0] = 0, r[1] = 0, r[2] = 1;
        } else {
            for (int k = 0; k < 3; ++k)
                r[k] /= len;
        }
        const double md = r[0] * r[3] + r[1] * r[4] + r[2] * r[5];
        for (int k = 0; k < 3; ++k)
            r[3 + k] -= md * r[k];
    }
    return out;
}

} // namespace

class Rays : public ::testing::TestWithParam<int> {};

TEST_P(Rays, EndpointsAndFixupMatchHost) {
    Context& ctx = test::context();
    const int n = GetParam();
    const Floats rays = random_rays(n, 1), g = test::random_floats(i64(n) * 3, 2);
    Tensor tr = test::upload(ctx, rays), tg = test::upload(ctx, g);
    test::Guarded e = test::guarded(ctx, static_cast<std::size_t>(n) * 3);
    test::Guarded dr = test::guarded(ctx, static_cast<std::size_t>(n) * 7);
    test::Guarded fx = test::guarded(ctx, static_cast<std::size_t>(n) * 7);
    test::upload_guarded(ctx, e, {});
    test::upload_guarded(ctx, dr, {});
    test::upload_guarded(ctx, fx, {});
    ops::ray_endpoints(ctx, e.view, tr, n);
    ops::ray_endpoints_backward(ctx, dr.view, tg, tr, n);
    ops::ray_fixup(ctx, fx.view, tr, n);

    std::vector<double> ref_d(static_cast<std::size_t>(n) * 7);
    for (int i = 0; i < n; ++i) {
        const float* r = &rays[static_cast<std::size_t>(i) * 7];
        const float* gi = &g[static_cast<std::size_t>(i) * 3];
        double* o = &ref_d[static_cast<std::size_t>(i) * 7];
        const double v[3] = {r[0], r[1], r[2]}, m[3] = {r[3], r[4], r[5]};
        const double gg[3] = {gi[0], gi[1], gi[2]};
        o[0] = m[1] * gg[2] - m[2] * gg[1] + r[6] * gg[0]; // m x g + d g
        o[1] = m[2] * gg[0] - m[0] * gg[2] + r[6] * gg[1];
        o[2] = m[0] * gg[1] - m[1] * gg[0] + r[6] * gg[2];
        o[3] = gg[1] * v[2] - gg[2] * v[1]; // g x v
        o[4] = gg[2] * v[0] - gg[0] * v[2];
        o[5] = gg[0] * v[1] - gg[1] * v[0];
        o[6] = gg[0] * v[0] + gg[1] * v[1] + gg[2] * v[2];
    }
    EXPECT_TRUE(
        close("endpoints", test::download_guarded(ctx, e), endpoints_ref(rays), 1e-6, 1e-6));
    EXPECT_TRUE(close("endpoints backward", test::download_guarded(ctx, dr), ref_d, 1e-6, 1e-6));
    EXPECT_TRUE(close("fixup", test::download_guarded(ctx, fx), fixup_ref(rays), 2e-6, 1e-6));
}

INSTANTIATE_TEST_SUITE_P(Sizes, Rays, ::testing::Values(1, 7, 257, 1031));

// L = sum_i w_i . e_i: the device backward against central differences of the double forward.
TEST(RaysBackward, MatchesFiniteDifferences) {
    Context& ctx = test::context();
    const int n = 13;
    const Floats rays = random_rays(n, 3), w = test::random_floats(i64(n) * 3, 4);
    Tensor tr = test::upload(ctx, rays), tw = test::upload(ctx, w), dr = ctx.tensor({n, 7});
    ops::ray_endpoints_backward(ctx, dr, tw, tr, n);
    std::vector<double> rd(rays.begin(), rays.end()), fd(rd.size());
    auto loss = [&](std::size_t ray) {
        double e[3];
        endpoint_ref(&rd[ray * 7], e);
        return e[0] * w[ray * 3] + e[1] * w[ray * 3 + 1] + e[2] * w[ray * 3 + 2];
    };
    const double h = 1e-5;
    for (std::size_t j = 0; j < rd.size(); ++j) {
        const double keep = rd[j];
        rd[j] = keep + h;
        const double lp = loss(j / 7);
        rd[j] = keep - h;
        const double lm = loss(j / 7);
        rd[j] = keep;
        fd[j] = (lp - lm) / (2 * h);
    }
    EXPECT_TRUE(close("backward vs finite differences", test::download(ctx, dr), fd, 1e-6, 1e-5));
}

TEST(RayFixup, EdgeCasesAndInPlace) {
    Context& ctx = test::context();
    const float nan = std::numeric_limits<float>::quiet_NaN();
    const Floats rays = {
        0.f,    0.f,    0.f,    0.3f, -0.2f, 0.5f, 0.7f,  // zero direction -> (0, 0, 1)
        1e-30f, 0.f,    0.f,    0.3f, -0.2f, 0.5f, -0.1f, // tiny: must still normalise to (1, 0, 0)
        0.f,    3e-25f, 4e-25f, 1.f,  2.f,   3.f,  0.f,   // |v|^2 underflows float to 0
        nan,    1.f,    0.f,    0.f,  0.f,   0.f,  0.2f,  // NaN stays visible
        3.f,    4.f,    0.f,    -4.f, 3.f,   2.f,  1.5f,  // already orthogonal moment
    };
    const int n = 5;
    Tensor t = test::upload(ctx, rays);
    ops::ray_fixup(ctx, t, t, n); // in place
    const Floats got = test::download(ctx, t);
    // The double reference normalises the tiny directions exactly; the device must match it
    // although |v|^2 underflows in float.
    const std::vector<double> ref = fixup_ref(rays);
    for (int k : {0, 1, 2, 3, 4, 5})
        EXPECT_TRUE(std::isnan(got[21 + k])) << k;
    EXPECT_EQ(got[27], 0.2f); // depth untouched even then
    std::vector<float> g_ok;
    std::vector<double> r_ok;
    for (std::size_t i = 0; i < got.size(); ++i)
        if (i < 21 || i >= 28) {
            g_ok.push_back(got[i]);
            r_ok.push_back(ref[i]);
        }
    EXPECT_TRUE(close("fixup edge cases", g_ok, r_ok, 1e-6, 1e-6));
    EXPECT_EQ(got[0], 0.f);
    EXPECT_EQ(got[2], 1.f);
    EXPECT_EQ(got[6], 0.7f);
    EXPECT_EQ(got[13], -0.1f);
}

// Every op on views at odd offsets of one shared buffer (inputs beside outputs), bit for bit
// against the same op on tensors of their own, sentinels untouched; repeats are bit-identical.
TEST(RaysViews, OddOffsetsMatchOwnTensorsAndRepeat) {
    Context& ctx = test::context();
    const int n = 37;
    const Floats rays = random_rays(n, 5), g = test::random_floats(i64(n) * 3, 6);
    test::SlicePool pool(ctx, 2048);
    Tensor pr = pool.place({n, 7}, rays, "rays"), pg = pool.place({n, 3}, g, "d_e");
    Tensor pe = pool.place({n, 3}, {}, "e"), pd = pool.place({n, 7}, {}, "d_rays");
    Tensor pf = pool.place({n, 7}, {}, "fixup"), pin = pool.place({n, 7}, rays, "in_place");
    pool.upload();
    Tensor tr = test::upload(ctx, rays), tg = test::upload(ctx, g);
    Tensor te = ctx.tensor({n, 3}), td = ctx.tensor({n, 7}), tf = ctx.tensor({n, 7});
    for (int run = 0; run < 2; ++run) {
        ops::ray_endpoints(ctx, pe, pr, n);
        ops::ray_endpoints_backward(ctx, pd, pg, pr, n);
        ops::ray_fixup(ctx, pf, pr, n);
        ops::ray_endpoints(ctx, te, tr, n);
        ops::ray_endpoints_backward(ctx, td, tg, tr, n);
        ops::ray_fixup(ctx, tf, tr, n);
        EXPECT_TRUE(test::bit_identical(test::download(ctx, pe), test::download(ctx, te)));
        EXPECT_TRUE(test::bit_identical(test::download(ctx, pd), test::download(ctx, td)));
        EXPECT_TRUE(test::bit_identical(test::download(ctx, pf), test::download(ctx, tf)));
    }
    ops::ray_fixup(ctx, pin, pin, n);
    EXPECT_TRUE(test::bit_identical(test::download(ctx, pin), test::download(ctx, tf)));
    // A second fix-up changes (almost) nothing: it is a projection.
    ops::ray_fixup(ctx, pin, pin, n);
    EXPECT_TRUE(
        test::all_close(test::download(ctx, pin), fixup_ref(test::download(ctx, tf)), 1e-6, 1e-6));
    EXPECT_TRUE(pool.guards_intact());
}

TEST(RaysErrors, BadArgumentsAreRejected) {
    Context& ctx = test::context();
    Tensor r = ctx.tensor({10, 7}), e = ctx.tensor({10, 3}), small = ctx.tensor({29});
    EXPECT_THROW(ops::ray_endpoints(ctx, small, r, 10), InvalidArgument);
    EXPECT_THROW(ops::ray_endpoints(ctx, e, small, 10), InvalidArgument);
    EXPECT_THROW(ops::ray_endpoints(ctx, r.slice(0, {30}), r, 10), InvalidArgument); // overlap
    EXPECT_THROW(ops::ray_endpoints_backward(ctx, r, e, r, 10), InvalidArgument);
    EXPECT_THROW(ops::ray_fixup(ctx, r.slice(7, {63}), r.slice(0, {63}), 9), InvalidArgument);
    EXPECT_THROW(ops::ray_fixup(ctx, r, r, -1), InvalidArgument);
    EXPECT_NO_THROW(ops::ray_fixup(ctx, r, r, 0));
}
