// Layernorm forward and backward against a double-precision host reference over odd shapes, the
// backward against central finite differences of the host forward, bit-identical repeats,
// aliasing, and undersized-argument errors. Each test runs under the device defaults and under
// forced GPU-style (work-group per row, local-memory tree) and scalar tunables, so every kernel
// path is exercised on whatever device runs the tests.
#include "runtime/ops/layernorm.hpp"
#include "tests/support/row_shapes.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

using namespace gcray;

namespace {

using Shape2 = test::RowShape;
const std::vector<Shape2> kShapes = test::row_shapes({{64, 100}, {5, 1031}});

struct Reference {
    std::vector<double> out, mean, rstd;
};

Reference host_forward(const std::vector<double>& x, const std::vector<double>& gamma,
                       const std::vector<double>& beta, int rows, int cols, double eps) {
    Reference r;
    r.out.resize(x.size());
    r.mean.resize(rows);
    r.rstd.resize(rows);
    for (int i = 0; i < rows; ++i) {
        const double* xr = &x[static_cast<std::size_t>(i) * cols];
        double mu = 0, var = 0;
        for (int c = 0; c < cols; ++c)
            mu += xr[c];
        mu /= cols;
        for (int c = 0; c < cols; ++c)
            var += (xr[c] - mu) * (xr[c] - mu);
        const double rs = 1.0 / std::sqrt(var / cols + eps);
        r.mean[i] = mu;
        r.rstd[i] = rs;
        for (int c = 0; c < cols; ++c)
            r.out[static_cast<std::size_t>(i) * cols + c] = (xr[c] - mu) * rs * gamma[c] + beta[c];
    }
    return r;
}

// Analytic backward in double: dx, and dgamma, dbeta (not accumulated).
void host_backward(const std::vector<double>& dy, const std::vector<double>& x,
                   const std::vector<double>& gamma, int rows, int cols, double eps,
                   std::vector<double>& dx, std::vector<double>& dgamma,
                   std::vector<double>& dbeta) {
    const Reference f = host_forward(x, gamma, std::vector<double>(cols, 0.0), rows, cols, eps);
    dx.assign(x.size(), 0);
    dgamma.assign(cols, 0);
    dbeta.assign(cols, 0);
    for (int i = 0; i < rows; ++i) {
        const std::size_t o = static_cast<std::size_t>(i) * cols;
        double mg = 0, mgx = 0;
        for (int c = 0; c < cols; ++c) {
            const double xhat = (x[o + c] - f.mean[i]) * f.rstd[i];
            mg += dy[o + c] * gamma[c];
            mgx += dy[o + c] * gamma[c] * xhat;
            dgamma[c] += dy[o + c] * xhat;
            dbeta[c] += dy[o + c];
        }
        mg /= cols;
        mgx /= cols;
        for (int c = 0; c < cols; ++c) {
            const double xhat = (x[o + c] - f.mean[i]) * f.rstd[i];
            dx[o + c] = f.rstd[i] * (dy[o + c] * gamma[c] - mg - xhat * mgx);
        }
    }
}

std::vector<double> to_double(const std::vector<float>& v) {
    return {v.begin(), v.end()};
}

std::string shape_name(const Shape2& s) {
    return "rows " + std::to_string(s.rows) + ", cols " + std::to_string(s.cols);
}

// Device forward and backward for one shape, into guarded outputs.
struct DeviceRun {
    std::vector<float> out, mean, rstd, dx, dgamma, dbeta;
};

DeviceRun run_device(const std::vector<float>& x, const std::vector<float>& gamma,
                     const std::vector<float>& beta, const std::vector<float>& dy,
                     const std::vector<float>& dgamma0, const std::vector<float>& dbeta0, int rows,
                     int cols, float eps, const ops::LayerNormParams& p) {
    Context& ctx = test::context();
    const auto n = static_cast<std::size_t>(rows) * static_cast<std::size_t>(cols);
    const auto r = static_cast<std::size_t>(rows), c = static_cast<std::size_t>(cols);
    Tensor tx = test::upload(ctx, x), tg = test::upload(ctx, gamma), tb = test::upload(ctx, beta);
    Tensor tdy = test::upload(ctx, dy);
    test::Guarded out = test::guarded(ctx, n), mean = test::guarded(ctx, r),
                  rstd = test::guarded(ctx, r), dx = test::guarded(ctx, n),
                  dg = test::guarded(ctx, c), db = test::guarded(ctx, c);
    test::Guarded ws = test::guarded(ctx, ops::layernorm_backward_workspace(p, rows, cols));
    test::upload_guarded(ctx, out, {});
    test::upload_guarded(ctx, mean, {});
    test::upload_guarded(ctx, rstd, {});
    test::upload_guarded(ctx, dx, {});
    test::upload_guarded(ctx, dg, dgamma0);
    test::upload_guarded(ctx, db, dbeta0);
    test::upload_guarded(ctx, ws, {});
    ops::layernorm_forward(ctx, out.view, mean.view, rstd.view, tx, tg, tb, rows, cols, eps, p);
    ops::layernorm_backward(ctx, dx.view, dg.view, db.view, ws.view, tdy, tx, mean.view, rstd.view,
                            tg, rows, cols, p);
    DeviceRun d;
    d.out = test::download_guarded(ctx, out);
    d.mean = test::download_guarded(ctx, mean);
    d.rstd = test::download_guarded(ctx, rstd);
    d.dx = test::download_guarded(ctx, dx);
    d.dgamma = test::download_guarded(ctx, dg);
    d.dbeta = test::download_guarded(ctx, db);
    test::download_guarded(ctx, ws); // the workspace must stay within its announced size too
    return d;
}

ops::LayerNormParams config_params(int which) {
    if (which == 0)
        return ops::layernorm_params(test::context().device());
    if (which == 1)
        return {64, 4, 1, 8, 4}; // GPU style: a work-group per row (32 or 64 work-items by
                                 // row length), local-memory trees, sliced dgamma/dbeta sums
    return {4, 1, 1, 5, 2};      // scalar loads, a small tree, few backward blocks
}

class LayerNorm : public ::testing::TestWithParam<int> {};

} // namespace

TEST_P(LayerNorm, ForwardAndBackwardMatchHostReference) {
    const ops::LayerNormParams p = config_params(GetParam());
    const float eps = 1e-5f;
    for (const Shape2& s : kShapes) {
        SCOPED_TRACE(shape_name(s));
        const auto n = static_cast<std::size_t>(s.rows) * static_cast<std::size_t>(s.cols);
        const auto c = static_cast<std::size_t>(s.cols);
        const auto x = test::random_floats(n, 1, -2.f, 3.f);
        const auto gamma = test::random_floats(c, 2, 0.5f, 1.5f);
        const auto beta = test::random_floats(c, 3);
        const auto dy = test::random_floats(n, 4);
        const auto dg0 = test::random_floats(c, 5), db0 = test::random_floats(c, 6);
        const DeviceRun d = run_device(x, gamma, beta, dy, dg0, db0, s.rows, s.cols, eps, p);

        const Reference ref =
            host_forward(to_double(x), to_double(gamma), to_double(beta), s.rows, s.cols, eps);
        EXPECT_TRUE(test::all_close(d.out, ref.out, 2e-5, 2e-5)) << "out";
        EXPECT_TRUE(test::all_close(d.mean, ref.mean, 1e-6, 1e-5)) << "mean";
        EXPECT_TRUE(test::all_close(d.rstd, ref.rstd, 1e-6, 1e-5)) << "rstd";

        std::vector<double> dx, dgamma, dbeta;
        host_backward(to_double(dy), to_double(x), to_double(gamma), s.rows, s.cols, eps, dx,
                      dgamma, dbeta);
        for (std::size_t i = 0; i < c; ++i) {
            dgamma[i] += dg0[i]; // parameter gradients accumulate
            dbeta[i] += db0[i];
        }
        // cols == 1 makes dx exactly 0 up to rounding of x - mean; the atol covers it.
        EXPECT_TRUE(test::all_close(d.dx, dx, 5e-5, 1e-4)) << "dx";
        EXPECT_TRUE(test::all_close(d.dgamma, dgamma, 5e-5 * s.rows, 1e-5)) << "dgamma";
        EXPECT_TRUE(test::all_close(d.dbeta, dbeta, 5e-6 * s.rows, 1e-5)) << "dbeta";
    }
}

// L = sum(out * W): dL/dx, dL/dgamma, dL/dbeta from the device backward with dy = W, against
// central differences (step 1e-5, in double) of the double-precision forward. Tolerance: 1e-4
// absolute + 1e-3 relative, far above the O(h^2) difference error and float rounding.
TEST_P(LayerNorm, BackwardMatchesFiniteDifferences) {
    const ops::LayerNormParams p = config_params(GetParam());
    const double eps = 1e-5, h = 1e-5;
    for (const Shape2& s : std::vector<Shape2>{{3, 37}, {5, 8}, {2, 1}}) {
        SCOPED_TRACE(shape_name(s));
        const auto n = static_cast<std::size_t>(s.rows) * static_cast<std::size_t>(s.cols);
        const auto c = static_cast<std::size_t>(s.cols);
        const auto x = test::random_floats(n, 21, -2.f, 2.f);
        const auto gamma = test::random_floats(c, 22, 0.5f, 1.5f);
        const auto beta = test::random_floats(c, 23);
        const auto w = test::random_floats(n, 24);
        const std::vector<float> zeros(c, 0.f);
        const DeviceRun d =
            run_device(x, gamma, beta, w, zeros, zeros, s.rows, s.cols, static_cast<float>(eps), p);

        std::vector<double> xd = to_double(x), gd = to_double(gamma), bd = to_double(beta);
        auto loss = [&]() {
            const Reference f = host_forward(xd, gd, bd, s.rows, s.cols, eps);
            double l = 0;
            for (std::size_t i = 0; i < n; ++i)
                l += f.out[i] * w[i];
            return l;
        };
        auto central = [&](std::vector<double>& v, std::size_t i) {
            const double keep = v[i];
            v[i] = keep + h;
            const double lp = loss();
            v[i] = keep - h;
            const double lm = loss();
            v[i] = keep;
            return (lp - lm) / (2 * h);
        };
        std::vector<double> fd_x(n), fd_g(c), fd_b(c);
        for (std::size_t i = 0; i < n; ++i)
            fd_x[i] = central(xd, i);
        for (std::size_t i = 0; i < c; ++i) {
            fd_g[i] = central(gd, i);
            fd_b[i] = central(bd, i);
        }
        EXPECT_TRUE(test::all_close(d.dx, fd_x, 1e-4, 1e-3)) << "dx";
        EXPECT_TRUE(test::all_close(d.dgamma, fd_g, 1e-4, 1e-3)) << "dgamma";
        EXPECT_TRUE(test::all_close(d.dbeta, fd_b, 1e-4, 1e-3)) << "dbeta";
    }
}

TEST_P(LayerNorm, RepeatedRunsAreBitIdentical) {
    const ops::LayerNormParams p = config_params(GetParam());
    const int rows = 257, cols = 129;
    const auto n = static_cast<std::size_t>(rows * cols);
    const auto x = test::random_floats(n, 31, -3.f, 3.f);
    const auto gamma = test::random_floats(cols, 32), beta = test::random_floats(cols, 33);
    const auto dy = test::random_floats(n, 34);
    const std::vector<float> zeros(cols, 0.f);
    const DeviceRun a = run_device(x, gamma, beta, dy, zeros, zeros, rows, cols, 1e-5f, p);
    const DeviceRun b = run_device(x, gamma, beta, dy, zeros, zeros, rows, cols, 1e-5f, p);
    EXPECT_TRUE(test::bit_identical(a.out, b.out));
    EXPECT_TRUE(test::bit_identical(a.mean, b.mean));
    EXPECT_TRUE(test::bit_identical(a.rstd, b.rstd));
    EXPECT_TRUE(test::bit_identical(a.dx, b.dx));
    EXPECT_TRUE(test::bit_identical(a.dgamma, b.dgamma));
    EXPECT_TRUE(test::bit_identical(a.dbeta, b.dbeta));
}

// Rows with a large common offset: the two-pass variance keeps full precision where
// E[x^2] - E[x]^2 in float would lose most of it.
TEST_P(LayerNorm, LargeOffsetKeepsVariancePrecision) {
    const ops::LayerNormParams p = config_params(GetParam());
    const int rows = 37, cols = 768;
    auto x = test::random_floats(static_cast<std::size_t>(rows * cols), 41, -1.f, 1.f);
    for (float& v : x)
        v += 1000.f;
    const std::vector<float> gamma(cols, 1.f), beta(cols, 0.f), zeros(cols, 0.f);
    const DeviceRun d = run_device(x, gamma, beta, x, zeros, zeros, rows, cols, 1e-5f, p);
    const Reference ref =
        host_forward(to_double(x), to_double(gamma), to_double(beta), rows, cols, 1e-5);
    EXPECT_TRUE(test::all_close(d.out, ref.out, 2e-3, 1e-3));
    EXPECT_TRUE(test::all_close(d.rstd, ref.rstd, 0, 1e-3));
}

INSTANTIATE_TEST_SUITE_P(Tunables, LayerNorm, ::testing::Values(0, 1, 2),
                         [](const ::testing::TestParamInfo<int>& i) {
                             return std::string(i.param == 0   ? "DeviceDefaults"
                                                : i.param == 1 ? "WorkGroupPerRow"
                                                               : "ScalarSmallTree");
                         });

TEST(LayerNormAliasing, OutputMayAliasInputAndDxMayAliasDy) {
    Context& ctx = test::context();
    const int rows = 7, cols = 33;
    const auto n = static_cast<std::size_t>(rows * cols);
    const auto x = test::random_floats(n, 51), dy = test::random_floats(n, 52);
    const auto gamma = test::random_floats(cols, 53), beta = test::random_floats(cols, 54);
    const std::vector<float> zeros(cols, 0.f);
    const DeviceRun ref = run_device(x, gamma, beta, dy, zeros, zeros, rows, cols, 1e-5f,
                                     ops::layernorm_params(ctx.device()));

    Tensor t = test::upload(ctx, x), tg = test::upload(ctx, gamma), tb = test::upload(ctx, beta);
    Tensor mean = ctx.tensor({rows}), rstd = ctx.tensor({rows});
    ops::layernorm_forward(ctx, t, mean, rstd, t, tg, tb, rows, cols);
    EXPECT_TRUE(test::bit_identical(test::download(ctx, t), ref.out));

    Tensor tx = test::upload(ctx, x), g = test::upload(ctx, dy);
    Tensor dg = test::upload(ctx, zeros), db = test::upload(ctx, zeros);
    Tensor ws = ctx.tensor(
        {static_cast<std::int64_t>(ops::layernorm_backward_workspace(ctx.device(), rows, cols))});
    ops::layernorm_forward(ctx, t, mean, rstd, tx, tg, tb, rows, cols);
    ops::layernorm_backward(ctx, g, dg, db, ws, g, tx, mean, rstd, tg, rows, cols);
    EXPECT_TRUE(test::bit_identical(test::download(ctx, g), ref.dx));
    EXPECT_TRUE(test::bit_identical(test::download(ctx, dg), ref.dgamma));
}

TEST(LayerNormErrors, UndersizedArgumentsAreRejected) {
    Context& ctx = test::context();
    const int rows = 4, cols = 10;
    Tensor big = ctx.tensor({rows * cols}), small = ctx.tensor({rows * cols - 1});
    Tensor vr = ctx.tensor({rows}), vc = ctx.tensor({cols}), short_c = ctx.tensor({cols - 1});
    Tensor ws = ctx.tensor(
        {static_cast<std::int64_t>(ops::layernorm_backward_workspace(ctx.device(), rows, cols))});
    Tensor ws_small = ws.prefix({ws.dim(0) - 1});
    try {
        ops::layernorm_forward(ctx, big, vr, vr, small, vc, vc, rows, cols);
        FAIL() << "expected InvalidArgument";
    } catch (const InvalidArgument& e) {
        EXPECT_NE(std::string(e.what()).find("layernorm_forward"), std::string::npos) << e.what();
        EXPECT_NE(std::string(e.what()).find("'x'"), std::string::npos) << e.what();
    }
    EXPECT_THROW(ops::layernorm_forward(ctx, small, vr, vr, big, vc, vc, rows, cols),
                 InvalidArgument);
    EXPECT_THROW(ops::layernorm_forward(ctx, big, vr, vr, big, short_c, vc, rows, cols),
                 InvalidArgument);
    EXPECT_THROW(
        ops::layernorm_forward(ctx, big, vr.prefix({rows - 1}), vr, big, vc, vc, rows, cols),
        InvalidArgument);
    EXPECT_THROW(ops::layernorm_forward(ctx, big, vr, vr, big, vc, vc, rows, 0), InvalidArgument);
    EXPECT_THROW(ops::layernorm_forward(ctx, big, vr, vr, big, vc, vc, rows, cols, -1.f),
                 InvalidArgument);
    EXPECT_THROW(
        ops::layernorm_backward(ctx, big, vc, vc, ws_small, big, big, vr, vr, vc, rows, cols),
        InvalidArgument);
    EXPECT_THROW(
        ops::layernorm_backward(ctx, big, short_c, vc, ws, big, big, vr, vr, vc, rows, cols),
        InvalidArgument);
    EXPECT_THROW(ops::layernorm_backward(ctx, big, vc, vc, ws, small, big, vr, vr, vc, rows, cols),
                 InvalidArgument);
    ops::LayerNormParams bad = ops::layernorm_params(ctx.device());
    bad.row_local = 3;
    EXPECT_THROW(ops::layernorm_forward(ctx, big, vr, vr, big, vc, vc, rows, cols, 1e-5f, bad),
                 InvalidArgument);
    bad = ops::layernorm_params(ctx.device());
    bad.vec = 3;
    EXPECT_THROW(ops::layernorm_forward(ctx, big, vr, vr, big, vc, vc, rows, cols, 1e-5f, bad),
                 InvalidArgument);
}
