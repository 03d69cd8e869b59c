// Triplane lookup against a double-precision host reference: forward (sum and concat) over odd
// shapes and points inside, on and outside the cube; the plane adjoint of both backward schemes
// against the host adjoint and central finite differences; d_points against finite differences;
// bit-identical repeats; += semantics; sentinel guards; argument errors. Batches of B scenes in
// one call: per scene against the host reference and against B unbatched calls, gradients
// against finite differences, repeats bit for bit, all on odd offsets of one sentinel pool.
#include "runtime/ops/triplane.hpp"
#include "tests/support/slice_pool.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

using namespace gcray;
using ops::TriplaneDesc;
using ops::TriplaneReduce;
using ops::TriplaneScheme;

namespace {

// ---- Host reference (double) ----

struct Axis {
    int i0;
    double f, du;
};

Axis axis(double a, const TriplaneDesc& d) {
    const double hi = d.resolution - 1;
    const double u_raw = (a / d.bound + 1.0) / 2.0 * hi;
    const double u = std::isnan(u_raw) ? 0.0 : std::clamp(u_raw, 0.0, hi);
    const int i0 = std::min(static_cast<int>(std::floor(u)), d.resolution - 2);
    const bool inside = u_raw >= 0.0 && u_raw <= hi;
    return {i0, u - i0, inside ? hi / (2.0 * d.bound) : 0.0};
}

constexpr int kPlaneAxes[3][2] = {{0, 1}, {0, 2}, {1, 2}}; // (a, b) of xy, xz, yz

// The 12 (element offset of the texel row, weight) pairs of a point, plane-major.
struct Corner {
    std::size_t offset;
    double w;
};

void corners(const TriplaneDesc& d, const double* pt, Corner* out) {
    const std::size_t R = d.resolution, C = d.channels;
    for (int k = 0; k < 3; ++k) {
        const Axis a = axis(pt[kPlaneAxes[k][0]], d), b = axis(pt[kPlaneAxes[k][1]], d);
        const std::size_t base = ((k * R + b.i0) * R + a.i0) * C;
        out[4 * k + 0] = {base, (1 - a.f) * (1 - b.f)};
        out[4 * k + 1] = {base + C, a.f * (1 - b.f)};
        out[4 * k + 2] = {base + R * C, (1 - a.f) * b.f};
        out[4 * k + 3] = {base + R * C + C, a.f * b.f};
    }
}

int width(const TriplaneDesc& d) {
    return ops::triplane_feature_width(d);
}
bool concat(const TriplaneDesc& d) {
    return d.reduce == TriplaneReduce::concat;
}
std::size_t plane_size(const TriplaneDesc& d) {
    return 3 * static_cast<std::size_t>(d.resolution) * d.resolution * d.channels;
}

std::vector<double> to_double(const std::vector<float>& v) {
    return {v.begin(), v.end()};
}

std::vector<double> forward_ref(const TriplaneDesc& d, const std::vector<double>& planes,
                                const std::vector<double>& points, int P) {
    const int C = d.channels, W = width(d);
    std::vector<double> out(static_cast<std::size_t>(P) * W, 0.0);
    Corner cs[12];
    for (int p = 0; p < P; ++p) {
        corners(d, &points[3 * p], cs);
        for (int j = 0; j < 12; ++j)
            for (int c = 0; c < C; ++c)
                out[static_cast<std::size_t>(p) * W + (concat(d) ? (j / 4) * C : 0) + c] +=
                    cs[j].w * planes[cs[j].offset + c];
    }
    return out;
}

// The plane adjoint, and per element the sum of |terms| (for a rounding tolerance).
void planes_adjoint_ref(const TriplaneDesc& d, const std::vector<double>& points, int P,
                        const std::vector<double>& df, std::vector<double>& grad,
                        std::vector<double>& abs_sum) {
    const int C = d.channels, W = width(d);
    grad.assign(plane_size(d), 0.0);
    abs_sum.assign(plane_size(d), 0.0);
    Corner cs[12];
    for (int p = 0; p < P; ++p) {
        corners(d, &points[3 * p], cs);
        for (int j = 0; j < 12; ++j)
            for (int c = 0; c < C; ++c) {
                const double t =
                    cs[j].w *
                    df[static_cast<std::size_t>(p) * W + (concat(d) ? (j / 4) * C : 0) + c];
                grad[cs[j].offset + c] += t;
                abs_sum[cs[j].offset + c] += std::fabs(t);
            }
    }
}

// L = sum(features * df) on the host, in double.
double loss_ref(const TriplaneDesc& d, const std::vector<double>& planes,
                const std::vector<double>& points, int P, const std::vector<double>& df) {
    const std::vector<double> f = forward_ref(d, planes, points, P);
    double s = 0;
    for (std::size_t i = 0; i < f.size(); ++i)
        s += f[i] * df[i];
    return s;
}

// ---- Inputs ----

// Points: a mix of inside the cube, exactly on its faces and at texel centres, and outside it.
std::vector<float> mixed_points(int P, const TriplaneDesc& d, std::uint32_t seed) {
    std::mt19937 rng(seed);
    const float B = d.bound;
    std::uniform_real_distribution<float> inside(-B, B), outside(-1.6f * B, 1.6f * B);
    std::uniform_int_distribution<int> texel(0, d.resolution - 1), sign(0, 1);
    std::vector<float> pts(3 * static_cast<std::size_t>(P));
    for (int p = 0; p < P; ++p)
        for (int a = 0; a < 3; ++a) {
            float& x = pts[3 * p + a];
            switch ((p + a) % 5) {
            case 3:
                x = sign(rng) ? B : -B;
                break;
            case 4:
                x = B *
                    (2.f * static_cast<float>(texel(rng)) / static_cast<float>(d.resolution - 1) -
                     1.f);
                break;
            default:
                x = (p % 7 == 6) ? outside(rng) : inside(rng);
            }
        }
    return pts;
}

// Points whose texel fractions are in [0.2, 0.8] on every axis (bilinear is smooth there), inside
// the cube, except every fifth point, which is outside on one axis (clamped: zero derivative).
std::vector<float> smooth_points(int P, const TriplaneDesc& d, std::uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_int_distribution<int> cell(0, d.resolution - 2);
    std::uniform_real_distribution<double> frac(0.2, 0.8), far(1.2, 1.5);
    std::vector<float> pts(3 * static_cast<std::size_t>(P));
    for (int p = 0; p < P; ++p)
        for (int a = 0; a < 3; ++a) {
            const double u = cell(rng) + frac(rng);
            double x = (2.0 * u / (d.resolution - 1) - 1.0) * d.bound;
            if (p % 5 == 4 && a == p % 3)
                x = (p % 2 ? -1.0 : 1.0) * far(rng) * d.bound;
            pts[3 * p + a] = static_cast<float>(x);
        }
    return pts;
}

struct Case {
    int C, R, P;
    TriplaneReduce reduce;
};

TriplaneDesc desc(const Case& c) {
    TriplaneDesc d;
    d.channels = c.C;
    d.resolution = c.R;
    d.bound = 1.25f;
    d.reduce = c.reduce;
    return d;
}

std::string case_name(const ::testing::TestParamInfo<Case>& info) {
    const Case& c = info.param;
    return "C" + std::to_string(c.C) + "_R" + std::to_string(c.R) + "_P" + std::to_string(c.P) +
           (c.reduce == TriplaneReduce::sum ? "_sum" : "_concat");
}

// Forward tolerance: float coordinates put u off by ~R ulps, weights by as much.
double forward_atol(const TriplaneDesc& d) {
    return 2e-6 * d.resolution + 2e-6;
}

// Runs the backward into a guarded d_planes that starts at `init`; returns the new d_planes.
std::vector<float> run_backward(Context& ctx, const TriplaneDesc& d, const Tensor& planes,
                                const Tensor& points, int P, const Tensor& df,
                                const std::vector<float>& init, const test::Guarded* d_points,
                                TriplaneScheme scheme) {
    test::Guarded dp = test::guarded(ctx, plane_size(d) * static_cast<std::size_t>(d.batch));
    test::upload_guarded(ctx, dp, init);
    // The workspace sits between sentinels too: the op must stay inside the size it asked for.
    test::Guarded ws =
        test::guarded(ctx, ops::triplane_backward_workspace_elements(ctx.device(), d, P, scheme));
    test::upload_guarded(ctx, ws, {});
    ops::triplane_backward(ctx, d, d_points ? &d_points->view : nullptr, dp.view, ws.view, df,
                           points, planes, P, scheme);
    test::download_guarded(ctx, ws);
    return test::download_guarded(ctx, dp);
}

class TriplaneCase : public ::testing::TestWithParam<Case> {};

TEST_P(TriplaneCase, ForwardMatchesHost) {
    Context& ctx = test::context();
    const TriplaneDesc d = desc(GetParam());
    const int P = GetParam().P;
    const auto planes = test::random_floats(plane_size(d), 1);
    const auto pts = mixed_points(P, d, 2);
    Tensor tp = test::upload(ctx, planes), tx = test::upload(ctx, pts);
    test::Guarded out = test::guarded(ctx, static_cast<std::size_t>(P) * width(d));
    test::upload_guarded(ctx, out, {});
    ops::triplane_forward(ctx, d, out.view, tx, tp, P);
    const auto ref = forward_ref(d, to_double(planes), to_double(pts), P);
    EXPECT_TRUE(test::all_close(test::download_guarded(ctx, out), ref, forward_atol(d), 1e-5));
}

TEST_P(TriplaneCase, BackwardPlanesMatchHostAdjointBothSchemes) {
    Context& ctx = test::context();
    const TriplaneDesc d = desc(GetParam());
    const int P = GetParam().P;
    const auto planes = test::random_floats(plane_size(d), 3);
    const auto pts = mixed_points(P, d, 4);
    const auto df = test::random_floats(static_cast<std::size_t>(P) * width(d), 5);
    const auto init = test::random_floats(plane_size(d), 6); // d_planes accumulates onto this
    Tensor tp = test::upload(ctx, planes), tx = test::upload(ctx, pts), tdf = test::upload(ctx, df);
    std::vector<double> grad, abs_sum;
    planes_adjoint_ref(d, to_double(pts), P, to_double(df), grad, abs_sum);
    std::vector<double> ref(grad.size());
    for (std::size_t i = 0; i < ref.size(); ++i)
        ref[i] = init[i] + grad[i];
    // Summation order and coordinate rounding: relative to the sum of |terms| of an element.
    const double scale = 1.0 + *std::max_element(abs_sum.begin(), abs_sum.end());
    const double atol = (2e-7 * d.resolution + 1e-6) * scale;
    for (TriplaneScheme s : {TriplaneScheme::stream, TriplaneScheme::sort}) {
        SCOPED_TRACE(s == TriplaneScheme::stream ? "stream" : "sort");
        EXPECT_TRUE(test::all_close(run_backward(ctx, d, tp, tx, P, tdf, init, nullptr, s), ref,
                                    atol, 1e-6));
    }
}

INSTANTIATE_TEST_SUITE_P(Shapes, TriplaneCase,
                         ::testing::Values(Case{1, 2, 1, TriplaneReduce::sum},
                                           Case{3, 7, 17, TriplaneReduce::concat},
                                           Case{16, 32, 1000, TriplaneReduce::sum},
                                           Case{32, 64, 4099, TriplaneReduce::concat},
                                           Case{3, 64, 4099, TriplaneReduce::sum},
                                           Case{1, 32, 1000, TriplaneReduce::concat},
                                           Case{16, 7, 17, TriplaneReduce::concat},
                                           Case{32, 2, 4099, TriplaneReduce::sum},
                                           Case{16, 64, 1000, TriplaneReduce::concat},
                                           Case{32, 7, 1, TriplaneReduce::sum}),
                         case_name);

// The forward launched the way GPUs run it (several work-items per point, each a slice of the
// channel vectors, the last slice short), straight through the kernel, on whatever device this is.
TEST(Triplane, ForwardChannelSlicedLaunchMatchesHost) {
    Context& ctx = test::context();
    for (const Case& c :
         {Case{32, 7, 1001, TriplaneReduce::concat}, Case{3, 9, 333, TriplaneReduce::sum}}) {
        const TriplaneDesc d = desc(c);
        const int P = c.P, vec = d.channels % 4 == 0 ? 4 : 1, nv = d.channels / vec;
        const auto planes = test::random_floats(plane_size(d), 23);
        const auto pts = mixed_points(P, d, 24);
        Tensor tp = test::upload(ctx, planes), tx = test::upload(ctx, pts);
        const auto ref = forward_ref(d, to_double(planes), to_double(pts), P);
        const Kernel& k =
            ctx.kernel("triplane", "triplane_forward", {"-DTRI_VEC=" + std::to_string(vec)});
        for (int vpi : {1, 3}) {
            const int groups = (nv + vpi - 1) / vpi;
            test::Guarded out = test::guarded(ctx, static_cast<std::size_t>(P) * width(d));
            test::upload_guarded(ctx, out, {});
            const float scale = static_cast<float>(d.resolution - 1) / (2.f * d.bound);
            const float offset = static_cast<float>(d.resolution - 1) / 2.f;
            ctx.launch(k, Range(static_cast<std::size_t>(P * groups), 1), Range(64, 1), out.view,
                       tx, tp, P, d.resolution, d.channels, scale, offset, concat(d) ? 1 : 0, vpi,
                       groups);
            EXPECT_TRUE(
                test::all_close(test::download_guarded(ctx, out), ref, forward_atol(d), 1e-5))
                << "vectors per item " << vpi;
        }
    }
}

// d L / d planes for L = sum(features * df) by central differences of the host forward (L is
// linear in the planes, so the differences are exact up to rounding: tolerance 1e-9 relative to
// the step's scale) and of the device forward (h = 0.05; only the features touching the entry
// change between the two runs, so rounding stays ~1e-6 / h).
TEST(Triplane, PlaneGradientMatchesFiniteDifferences) {
    Context& ctx = test::context();
    for (const Case& c :
         {Case{3, 7, 300, TriplaneReduce::sum}, Case{16, 32, 1000, TriplaneReduce::concat}}) {
        const TriplaneDesc d = desc(c);
        const int P = c.P;
        const auto planes = test::random_floats(plane_size(d), 7);
        const auto pts = mixed_points(P, d, 8);
        const auto df = test::random_floats(static_cast<std::size_t>(P) * width(d), 9);
        Tensor tp = test::upload(ctx, planes), tx = test::upload(ctx, pts),
               tdf = test::upload(ctx, df);
        const std::vector<float> zeros(plane_size(d), 0.f);
        const auto got =
            run_backward(ctx, d, tp, tx, P, tdf, zeros, nullptr, TriplaneScheme::device_default);

        // Entries to probe: the largest gradients (touched texels) and random ones (often zero).
        std::vector<std::size_t> idx(got.size());
        for (std::size_t i = 0; i < idx.size(); ++i)
            idx[i] = i;
        std::partial_sort(
            idx.begin(), idx.begin() + 24, idx.end(),
            [&](std::size_t a, std::size_t b) { return std::fabs(got[a]) > std::fabs(got[b]); });
        idx.resize(24);
        std::mt19937 rng(10);
        for (int i = 0; i < 16; ++i)
            idx.push_back(std::uniform_int_distribution<std::size_t>(0, got.size() - 1)(rng));

        std::vector<double> pd = to_double(planes);
        const std::vector<double> xd = to_double(pts), dfd = to_double(df);
        std::vector<float> fd_host, fd_dev;
        std::vector<double> want_host, want_dev;
        Tensor feats = ctx.tensor({static_cast<std::int64_t>(P) * width(d)});
        auto device_loss = [&](const std::vector<float>& pl) {
            Tensor t = test::upload(ctx, pl);
            ops::triplane_forward(ctx, d, feats, tx, t, P);
            const auto f = test::download(ctx, feats);
            double s = 0;
            for (std::size_t i = 0; i < f.size(); ++i)
                s += static_cast<double>(f[i]) * df[i];
            return s;
        };
        for (std::size_t n = 0; n < idx.size(); ++n) {
            const std::size_t i = idx[n];
            const double h = 1e-3, x0 = pd[i];
            pd[i] = x0 + h;
            const double lp = loss_ref(d, pd, xd, P, dfd);
            pd[i] = x0 - h;
            const double lm = loss_ref(d, pd, xd, P, dfd);
            pd[i] = x0;
            fd_host.push_back(got[i]);
            want_host.push_back((lp - lm) / (2 * h));
            if (n % 5 == 0) { // the device forward: fewer probes, two launches each
                const float hf = 0.05f;
                std::vector<float> pl = planes;
                const float up = planes[i] + hf, down = planes[i] - hf;
                pl[i] = up;
                const double dp = device_loss(pl);
                pl[i] = down;
                const double dm = device_loss(pl);
                fd_dev.push_back(got[i]);
                want_dev.push_back((dp - dm) / (static_cast<double>(up) - down));
            }
        }
        EXPECT_TRUE(test::all_close(fd_host, want_host, 2e-5, 1e-5)) << "host central differences";
        EXPECT_TRUE(test::all_close(fd_dev, want_dev, 2e-4, 1e-3)) << "device central differences";
    }
}

// d_points against central differences (h = 1e-4 B) of the host forward at points away from texel
// edges, and 0 where a coordinate is outside the cube. Tolerance: 1e-5 of the derivative's scale
// (R-1)/(2B) * sum |df| per point, plus 1e-4 relative.
TEST(Triplane, PointGradientMatchesFiniteDifferences) {
    Context& ctx = test::context();
    for (const Case& c :
         {Case{3, 7, 200, TriplaneReduce::concat}, Case{16, 32, 300, TriplaneReduce::sum},
          Case{32, 64, 257, TriplaneReduce::concat}}) {
        const TriplaneDesc d = desc(c);
        const int P = c.P, W = width(d);
        const auto planes = test::random_floats(plane_size(d), 11);
        const auto pts = smooth_points(P, d, 12);
        const auto df = test::random_floats(static_cast<std::size_t>(P) * W, 13);
        Tensor tp = test::upload(ctx, planes), tx = test::upload(ctx, pts),
               tdf = test::upload(ctx, df);

        const std::vector<double> pd = to_double(planes), dfd = to_double(df);
        std::vector<double> want(3 * static_cast<std::size_t>(P));
        const double h = 1e-4 * d.bound;
        for (int p = 0; p < P; ++p) {
            std::vector<double> one(pts.begin() + 3 * p, pts.begin() + 3 * p + 3);
            const std::vector<double> dfp(dfd.begin() + static_cast<std::ptrdiff_t>(p) * W,
                                          dfd.begin() + static_cast<std::ptrdiff_t>(p + 1) * W);
            for (int a = 0; a < 3; ++a) {
                const double x0 = one[a];
                one[a] = x0 + h;
                const double lp = loss_ref(d, pd, one, 1, dfp);
                one[a] = x0 - h;
                const double lm = loss_ref(d, pd, one, 1, dfp);
                one[a] = x0;
                want[3 * p + a] = (lp - lm) / (2 * h);
            }
        }
        const double atol = 1e-5 * (d.resolution - 1) / (2.0 * d.bound) * W;
        // stream computes d_points fused with the plane scatter, sort in a kernel of its own
        for (TriplaneScheme s : {TriplaneScheme::stream, TriplaneScheme::sort}) {
            SCOPED_TRACE(s == TriplaneScheme::stream ? "stream" : "sort");
            test::Guarded dpts = test::guarded(ctx, 3 * static_cast<std::size_t>(P));
            test::upload_guarded(ctx, dpts, {});
            run_backward(ctx, d, tp, tx, P, tdf, std::vector<float>(plane_size(d), 0.f), &dpts, s);
            const auto got = test::download_guarded(ctx, dpts);
            EXPECT_TRUE(test::all_close(got, want, atol, 1e-4));
            for (int p = 4; p < P; p += 5) // outside the cube along axis p % 3: exactly zero
                EXPECT_EQ(got[3 * p + p % 3], 0.f) << "point " << p;
        }
    }
}

// Many points in one texel (long buckets, one texel row written by every point) and a scattered
// rest: forward, both backward schemes and d_points repeat bit for bit.
TEST(Triplane, RepeatsAreBitIdentical) {
    Context& ctx = test::context();
    TriplaneDesc d;
    d.channels = 16;
    d.resolution = 32;
    d.bound = 1.f;
    const int P = 5003;
    auto pts = mixed_points(P, d, 14);
    std::mt19937 rng(15);
    std::uniform_real_distribution<float> jitter(0.30f, 0.31f);
    for (int p = 0; p < 3500; ++p)
        for (int a = 0; a < 3; ++a)
            pts[3 * p + a] = jitter(rng);
    for (TriplaneReduce mode : {TriplaneReduce::sum, TriplaneReduce::concat}) {
        d.reduce = mode;
        const auto planes = test::random_floats(plane_size(d), 16);
        const auto df = test::random_floats(static_cast<std::size_t>(P) * width(d), 17);
        Tensor tp = test::upload(ctx, planes), tx = test::upload(ctx, pts),
               tdf = test::upload(ctx, df);
        Tensor f = ctx.tensor({static_cast<std::int64_t>(P) * width(d)});
        ops::triplane_forward(ctx, d, f, tx, tp, P);
        const auto f1 = test::download(ctx, f);
        ops::triplane_forward(ctx, d, f, tx, tp, P);
        EXPECT_TRUE(test::bit_identical(f1, test::download(ctx, f)));

        const std::vector<float> zeros(plane_size(d), 0.f);
        std::vector<double> grad, abs_sum;
        planes_adjoint_ref(d, to_double(pts), P, to_double(df), grad, abs_sum);
        for (TriplaneScheme s : {TriplaneScheme::stream, TriplaneScheme::sort}) {
            SCOPED_TRACE(s == TriplaneScheme::stream ? "stream" : "sort");
            test::Guarded dp1 = test::guarded(ctx, 3 * P), dp2 = test::guarded(ctx, 3 * P);
            test::upload_guarded(ctx, dp1, {});
            test::upload_guarded(ctx, dp2, {});
            Tensor ws = ctx.tensor( // reused across the two calls, as a caller would
                {static_cast<std::int64_t>(
                    ops::triplane_backward_workspace_elements(ctx.device(), d, P, s))});
            Tensor g1 = ctx.tensor({static_cast<std::int64_t>(plane_size(d))});
            Tensor g2 = ctx.tensor({static_cast<std::int64_t>(plane_size(d))});
            ctx.write(g1, zeros);
            ctx.write(g2, zeros);
            ops::triplane_backward(ctx, d, &dp1.view, g1, ws, tdf, tx, tp, P, s);
            ops::triplane_backward(ctx, d, &dp2.view, g2, ws, tdf, tx, tp, P, s);
            const auto a = test::download(ctx, g1), b = test::download(ctx, g2);
            EXPECT_TRUE(test::bit_identical(a, b));
            EXPECT_TRUE(test::bit_identical(test::download_guarded(ctx, dp1),
                                            test::download_guarded(ctx, dp2)));
            // and still right: the crowded texel sums ~3500 terms
            const double scale = 1.0 + *std::max_element(abs_sum.begin(), abs_sum.end());
            EXPECT_TRUE(test::all_close(a, grad, 1e-6 * scale, 1e-6));
        }
    }
}

// d_planes accumulates: a second call adds the same gradient again; d_points is assigned.
TEST(Triplane, BackwardAccumulatesPlanesAndAssignsPoints) {
    Context& ctx = test::context();
    TriplaneDesc d;
    d.channels = 8;
    d.resolution = 9;
    const int P = 333;
    const auto planes = test::random_floats(plane_size(d), 18);
    const auto pts = mixed_points(P, d, 19);
    const auto df = test::random_floats(static_cast<std::size_t>(P) * width(d), 20);
    const auto init = test::random_floats(plane_size(d), 21, 5.f, 6.f);
    Tensor tp = test::upload(ctx, planes), tx = test::upload(ctx, pts), tdf = test::upload(ctx, df);
    std::vector<double> grad, abs_sum;
    planes_adjoint_ref(d, to_double(pts), P, to_double(df), grad, abs_sum);
    for (TriplaneScheme s : {TriplaneScheme::stream, TriplaneScheme::sort}) {
        Tensor g = test::upload(ctx, init);
        Tensor dpts = test::upload(ctx, std::vector<float>(3 * P, 123.f));
        // No workspace: the Context's scratch serves (it grows at most once per size).
        ops::triplane_backward(ctx, d, &dpts, g, tdf, tx, tp, P, s);
        const auto once = test::download(ctx, dpts);
        const RuntimeCounters before = ctx.counters();
        ops::triplane_backward(ctx, d, &dpts, g, tdf, tx, tp, P, s);
        EXPECT_EQ(ctx.counters().allocations, before.allocations) << "scratch reused";
        std::vector<double> ref(grad.size());
        for (std::size_t i = 0; i < ref.size(); ++i)
            ref[i] = init[i] + 2 * grad[i];
        EXPECT_TRUE(test::all_close(test::download(ctx, g), ref, 1e-5, 1e-6));
        EXPECT_TRUE(test::bit_identical(once, test::download(ctx, dpts))) << "assigned, not added";
        EXPECT_EQ(std::count(once.begin(), once.end(), 123.f), 0);
    }
}

// P = 0 touches nothing; NaN coordinates read the cube's lower face and stay in bounds.
TEST(Triplane, EmptyBatchAndNaNPoints) {
    Context& ctx = test::context();
    TriplaneDesc d;
    d.channels = 4;
    d.resolution = 5;
    const auto planes = test::random_floats(plane_size(d), 22);
    Tensor tp = test::upload(ctx, planes);
    Tensor none = ctx.tensor({1});
    test::Guarded g = test::guarded(ctx, plane_size(d));
    test::upload_guarded(ctx, g, planes);
    ops::triplane_forward(ctx, d, none, none, tp, 0);
    ops::triplane_backward(ctx, d, nullptr, g.view, none, none, tp, 0);
    EXPECT_TRUE(test::bit_identical(test::download_guarded(ctx, g), planes));

    const float nan = std::numeric_limits<float>::quiet_NaN();
    const std::vector<float> pts = {nan, 0.5f, -0.25f, 0.1f, nan, nan};
    Tensor tx = test::upload(ctx, pts);
    test::Guarded out = test::guarded(ctx, 2 * 4);
    test::upload_guarded(ctx, out, {});
    ops::triplane_forward(ctx, d, out.view, tx, tp, 2);
    std::vector<double> as_face = {-1.0, 0.5, -0.25, 0.1, -1.0, -1.0};
    EXPECT_TRUE(test::all_close(test::download_guarded(ctx, out),
                                forward_ref(d, to_double(planes), as_face, 2), 1e-5, 1e-5));
}

TEST(Triplane, RejectsBadArguments) {
    Context& ctx = test::context();
    TriplaneDesc d;
    d.channels = 4;
    d.resolution = 8;
    const int P = 10;
    Tensor planes = ctx.tensor({3, 8, 8, 4}), pts = ctx.tensor({P, 3}), feats = ctx.tensor({P, 4});
    Tensor dpl = ctx.tensor({3, 8, 8, 4}), dpts = ctx.tensor({P, 3});
    Tensor small = ctx.tensor({5}), ints = ctx.tensor({3 * 8 * 8 * 4}, DType::i32);
    Tensor ws = ctx.tensor({1 << 16});
    auto fwd = [&](const TriplaneDesc& dd, const Tensor& pl, const Tensor& x, int n,
                   const Tensor& f) { ops::triplane_forward(ctx, dd, f, x, pl, n); };
    auto bwd = [&](const TriplaneDesc& dd, const Tensor& x, const Tensor& df, const Tensor& g,
                   const Tensor* gp) {
        ops::triplane_backward(ctx, dd, gp, g, ws, df, x, planes, P);
    };
    EXPECT_NO_THROW(fwd(d, planes, pts, P, feats));
    EXPECT_NO_THROW(bwd(d, pts, feats, dpl, &dpts));
    TriplaneDesc bad = d;
    bad.channels = 0;
    EXPECT_THROW(fwd(bad, planes, pts, P, feats), InvalidArgument);
    bad = d;
    bad.resolution = 1;
    EXPECT_THROW(fwd(bad, planes, pts, P, feats), InvalidArgument);
    EXPECT_THROW(bwd(bad, pts, feats, dpl, &dpts), InvalidArgument);
    bad.resolution = 0;
    EXPECT_THROW(fwd(bad, planes, pts, P, feats), InvalidArgument);
    bad = d;
    bad.bound = 0.f;
    EXPECT_THROW(fwd(bad, planes, pts, P, feats), InvalidArgument);
    bad.bound = std::numeric_limits<float>::infinity();
    EXPECT_THROW(fwd(bad, planes, pts, P, feats), InvalidArgument);
    EXPECT_THROW(fwd(d, planes, pts, -1, feats), InvalidArgument);
    EXPECT_THROW(fwd(d, small, pts, P, feats), InvalidArgument);
    EXPECT_THROW(fwd(d, ints, pts, P, feats), InvalidArgument);
    EXPECT_THROW(fwd(d, planes, small, P, feats), InvalidArgument);
    EXPECT_THROW(fwd(d, planes, pts, P, small), InvalidArgument);
    bad = d;
    bad.reduce = TriplaneReduce::concat; // needs [P, 12]
    EXPECT_THROW(fwd(bad, planes, pts, P, feats), InvalidArgument);
    EXPECT_THROW(bwd(bad, pts, feats, dpl, &dpts), InvalidArgument);
    EXPECT_THROW(bwd(d, small, feats, dpl, &dpts), InvalidArgument);
    EXPECT_THROW(bwd(d, pts, small, dpl, &dpts), InvalidArgument);
    EXPECT_THROW(bwd(d, pts, feats, small, &dpts), InvalidArgument);
    EXPECT_THROW(bwd(d, pts, feats, dpl, &small), InvalidArgument);
    EXPECT_THROW(bwd(d, pts, feats, planes, &dpts), InvalidArgument) << "d_planes aliases planes";
    EXPECT_THROW(bwd(d, pts, feats, dpl, &pts), InvalidArgument) << "d_points aliases points";
    try {
        fwd(d, planes, pts, P, small);
        ADD_FAILURE() << "no throw";
    } catch (const InvalidArgument& e) {
        EXPECT_NE(std::string(e.what()).find("triplane_forward"), std::string::npos) << e.what();
        EXPECT_NE(std::string(e.what()).find("features"), std::string::npos) << e.what();
    }
}

// ---- Batches of scenes in one call ----

struct BatchCase {
    int C, R, P;
    TriplaneReduce reduce;
};

std::string batch_name(const ::testing::TestParamInfo<BatchCase>& info) {
    const BatchCase& c = info.param;
    return "B3_C" + std::to_string(c.C) + "_R" + std::to_string(c.R) + "_P" + std::to_string(c.P) +
           (c.reduce == TriplaneReduce::sum ? "_sum" : "_concat");
}

class TriplaneBatch : public ::testing::TestWithParam<BatchCase> {};

std::int64_t i64(std::size_t n) {
    return static_cast<std::int64_t>(n);
}

// B = 3 scenes in one call, every tensor (workspace included) at an odd offset of one sentinel
// pool: the forward and both backward schemes per scene against the host reference, and against
// three unbatched calls on copies of each scene. The forward, d_points and the sort scheme's
// d_planes do not depend on the batching (bit-identical); the stream scheme's d_planes is too
// while a scene's points fit one block (P < 2048 here), otherwise it is cut differently and agrees
// to rounding.
TEST_P(TriplaneBatch, MatchesHostPerSceneAndSeparateCalls) {
    Context& ctx = test::context();
    const BatchCase c = GetParam();
    const int B = 3, P = c.P;
    TriplaneDesc d = desc({c.C, c.R, c.P, c.reduce});
    d.batch = B;
    TriplaneDesc one = d;
    one.batch = 1;
    const std::size_t n = plane_size(d), W = width(d), nP = static_cast<std::size_t>(P);
    const auto planes = test::random_floats(B * n, 31);
    std::vector<float> pts;
    for (int b = 0; b < B; ++b) {
        const auto s = mixed_points(P, d, 32 + b);
        pts.insert(pts.end(), s.begin(), s.end());
    }
    const auto df = test::random_floats(B * nP * W, 35);
    const auto init = test::random_floats(B * n, 36);
    for (TriplaneScheme scheme : {TriplaneScheme::stream, TriplaneScheme::sort}) {
        SCOPED_TRACE(scheme == TriplaneScheme::stream ? "stream" : "sort");
        const std::size_t ws_n =
            ops::triplane_backward_workspace_elements(ctx.device(), d, P, scheme);
        test::SlicePool pool(ctx, 4 * B * n + B * nP * (3 * W + 6) + ws_n + 4096);
        Tensor tplanes = pool.place({B, 3, c.R, c.R, c.C}, planes, "planes");
        Tensor tpts = pool.place({B, P, 3}, pts, "points");
        Tensor tfeat = pool.place({B, P, i64(W)}, {}, "features");
        Tensor tdf = pool.place({B, P, i64(W)}, df, "d_features");
        Tensor tdpl = pool.place({B, 3, c.R, c.R, c.C}, init, "d_planes");
        Tensor tdpts = pool.place({B, P, 3}, {}, "d_points");
        Tensor tws = pool.place({i64(ws_n)}, {}, "workspace");
        pool.upload();
        ops::triplane_forward(ctx, d, tfeat, tpts, tplanes, P);
        ops::triplane_backward(ctx, d, &tdpts, tdpl, tws, tdf, tpts, tplanes, P, scheme);
        const auto feat = test::download(ctx, tfeat), dpl = test::download(ctx, tdpl);
        const auto dpts = test::download(ctx, tdpts);
        EXPECT_TRUE(pool.guards_intact());

        for (int b = 0; b < B; ++b) {
            SCOPED_TRACE("scene " + std::to_string(b));
            const std::vector<float> pl(planes.begin() + b * n, planes.begin() + (b + 1) * n);
            const std::vector<float> x(pts.begin() + b * 3 * nP, pts.begin() + (b + 1) * 3 * nP);
            const std::vector<float> g(df.begin() + b * nP * W, df.begin() + (b + 1) * nP * W);
            const std::vector<float> got_f(feat.begin() + b * nP * W,
                                           feat.begin() + (b + 1) * nP * W);
            const std::vector<float> got_pl(dpl.begin() + b * n, dpl.begin() + (b + 1) * n);
            const std::vector<float> got_x(dpts.begin() + b * 3 * nP,
                                           dpts.begin() + (b + 1) * 3 * nP);
            EXPECT_TRUE(test::all_close(got_f, forward_ref(d, to_double(pl), to_double(x), P),
                                        forward_atol(d), 1e-5));
            std::vector<double> grad, abs_sum;
            planes_adjoint_ref(d, to_double(x), P, to_double(g), grad, abs_sum);
            for (std::size_t i = 0; i < n; ++i)
                grad[i] += init[b * n + i];
            const double scale = 1.0 + *std::max_element(abs_sum.begin(), abs_sum.end());
            EXPECT_TRUE(test::all_close(got_pl, grad, (2e-7 * d.resolution + 1e-6) * scale, 1e-6));

            // The same scene alone.
            Tensor sp = test::upload(ctx, pl), sx = test::upload(ctx, x), sg = test::upload(ctx, g);
            Tensor sf = ctx.tensor({P, i64(W)}), sdx = ctx.tensor({P, 3});
            Tensor sdp = test::upload(
                ctx, std::vector<float>(init.begin() + b * n, init.begin() + (b + 1) * n));
            ops::triplane_forward(ctx, one, sf, sx, sp, P);
            ops::triplane_backward(ctx, one, &sdx, sdp, sg, sx, sp, P, scheme);
            EXPECT_TRUE(test::bit_identical(got_f, test::download(ctx, sf))) << "features";
            EXPECT_TRUE(test::bit_identical(got_x, test::download(ctx, sdx))) << "d_points";
            const auto alone = test::download(ctx, sdp);
            if (scheme == TriplaneScheme::sort || P < 2048)
                EXPECT_TRUE(test::bit_identical(got_pl, alone)) << "d_planes";
            else
                EXPECT_TRUE(test::all_close(got_pl, to_double(alone), 1e-6 * scale, 1e-6))
                    << "d_planes";
        }
    }
}

INSTANTIATE_TEST_SUITE_P(Shapes, TriplaneBatch,
                         ::testing::Values(BatchCase{3, 7, 301, TriplaneReduce::concat},
                                           BatchCase{16, 33, 301, TriplaneReduce::sum},
                                           BatchCase{5, 9, 5003, TriplaneReduce::sum},
                                           BatchCase{32, 17, 4099, TriplaneReduce::concat}),
                         batch_name);

// The batched backward against central differences of the host forward: d_planes of every scene
// (exact up to rounding: L is linear in the planes) and d_points at smooth points.
TEST(TriplaneBatch, GradientsMatchFiniteDifferences) {
    Context& ctx = test::context();
    const int B = 3, P = 301;
    TriplaneDesc d = desc({5, 7, P, TriplaneReduce::concat});
    d.batch = B;
    const std::size_t n = plane_size(d), W = width(d), nP = P;
    const auto planes = test::random_floats(B * n, 41);
    std::vector<float> pts;
    for (int b = 0; b < B; ++b) {
        const auto s = smooth_points(P, d, 42 + b);
        pts.insert(pts.end(), s.begin(), s.end());
    }
    const auto df = test::random_floats(B * nP * W, 45);
    Tensor tp = test::upload(ctx, planes), tx = test::upload(ctx, pts), tdf = test::upload(ctx, df);
    for (TriplaneScheme scheme : {TriplaneScheme::stream, TriplaneScheme::sort}) {
        SCOPED_TRACE(scheme == TriplaneScheme::stream ? "stream" : "sort");
        test::Guarded dpts = test::guarded(ctx, B * nP * 3);
        test::upload_guarded(ctx, dpts, {});
        const auto got =
            run_backward(ctx, d, tp, tx, P, tdf, std::vector<float>(B * n, 0.f), &dpts, scheme);
        const auto got_x = test::download_guarded(ctx, dpts);
        const std::vector<double> xd = to_double(pts), dfd = to_double(df);
        std::vector<double> pd = to_double(planes);
        // L = sum over scenes of each scene's loss; entry i of the batch's planes is in scene i /
        // n.
        auto scene_loss = [&](int b, const std::vector<double>& pl, const std::vector<double>& x) {
            const std::vector<double> pls(pl.begin() + b * n, pl.begin() + (b + 1) * n);
            const std::vector<double> g(dfd.begin() + b * nP * W, dfd.begin() + (b + 1) * nP * W);
            return loss_ref(d, pls, x, P, g);
        };
        std::vector<float> probe;
        std::vector<double> want;
        std::mt19937 rng(46);
        for (int k = 0; k < 60; ++k) {
            const std::size_t i = std::uniform_int_distribution<std::size_t>(0, B * n - 1)(rng);
            const int b = static_cast<int>(i / n);
            const std::vector<double> x(xd.begin() + b * 3 * nP, xd.begin() + (b + 1) * 3 * nP);
            const double h = 1e-3, x0 = pd[i];
            pd[i] = x0 + h;
            const double lp = scene_loss(b, pd, x);
            pd[i] = x0 - h;
            const double lm = scene_loss(b, pd, x);
            pd[i] = x0;
            probe.push_back(got[i]);
            want.push_back((lp - lm) / (2 * h));
        }
        EXPECT_TRUE(test::all_close(probe, want, 2e-5, 1e-5)) << "d_planes";

        std::vector<double> want_x(B * nP * 3);
        const double h = 1e-4 * d.bound;
        for (int b = 0; b < B; ++b)
            for (int p = 0; p < P; ++p) {
                const std::size_t q = b * nP + p;
                std::vector<double> x1(xd.begin() + 3 * q, xd.begin() + 3 * q + 3);
                for (int a = 0; a < 3; ++a) {
                    const double x0 = x1[a];
                    const std::vector<double> pls(pd.begin() + b * n, pd.begin() + (b + 1) * n);
                    const std::vector<double> g(dfd.begin() + q * W, dfd.begin() + (q + 1) * W);
                    x1[a] = x0 + h;
                    const double lp = loss_ref(d, pls, x1, 1, g);
                    x1[a] = x0 - h;
                    const double lm = loss_ref(d, pls, x1, 1, g);
                    x1[a] = x0;
                    want_x[3 * q + a] = (lp - lm) / (2 * h);
                }
            }
        EXPECT_TRUE(test::all_close(
            got_x, want_x, 1e-5 * (d.resolution - 1) / (2.0 * d.bound) * static_cast<double>(W),
            1e-4))
            << "d_points";
    }
}

// A crowded batch (most points of every scene in one texel, scene 1 empty-handed elsewhere)
// repeats bit for bit in both schemes, with the workspace reused.
TEST(TriplaneBatch, RepeatsAreBitIdentical) {
    Context& ctx = test::context();
    const int B = 3, P = 4099;
    TriplaneDesc d = desc({16, 32, P, TriplaneReduce::sum});
    d.batch = B;
    auto pts = mixed_points(B * P, d, 51);
    std::mt19937 rng(52);
    std::uniform_real_distribution<float> jitter(0.30f, 0.31f);
    for (int q = 0; q < B * P; ++q)
        if (q % P < 3000)
            for (int a = 0; a < 3; ++a)
                pts[3 * q + a] = jitter(rng);
    const std::size_t n = plane_size(d);
    const auto planes = test::random_floats(B * n, 53);
    const auto df = test::random_floats(static_cast<std::size_t>(B) * P * width(d), 54);
    Tensor tp = test::upload(ctx, planes), tx = test::upload(ctx, pts), tdf = test::upload(ctx, df);
    for (TriplaneScheme s : {TriplaneScheme::stream, TriplaneScheme::sort}) {
        SCOPED_TRACE(s == TriplaneScheme::stream ? "stream" : "sort");
        Tensor ws =
            ctx.tensor({i64(ops::triplane_backward_workspace_elements(ctx.device(), d, P, s))});
        std::vector<float> first_pl, first_x;
        for (int rep = 0; rep < 2; ++rep) {
            Tensor g = test::upload(ctx, std::vector<float>(B * n, 0.f));
            Tensor gx = ctx.tensor({B * P, 3});
            ops::triplane_backward(ctx, d, &gx, g, ws, tdf, tx, tp, P, s);
            const auto a = test::download(ctx, g), x = test::download(ctx, gx);
            if (rep == 0) {
                first_pl = a;
                first_x = x;
            } else {
                EXPECT_TRUE(test::bit_identical(first_pl, a));
                EXPECT_TRUE(test::bit_identical(first_x, x));
            }
        }
    }
}

TEST(TriplaneBatch, RejectsBadBatches) {
    Context& ctx = test::context();
    TriplaneDesc d;
    d.channels = 4;
    d.resolution = 8;
    d.batch = 2;
    const int P = 10;
    Tensor planes = ctx.tensor({2, 3, 8, 8, 4}), pts = ctx.tensor({2, P, 3});
    Tensor feats = ctx.tensor({2, P, 4}), ws = ctx.tensor({1 << 16});
    Tensor one_scene = ctx.tensor({3, 8, 8, 4}), few_points = ctx.tensor({P, 3});
    EXPECT_NO_THROW(ops::triplane_forward(ctx, d, feats, pts, planes, P));
    EXPECT_THROW(ops::triplane_forward(ctx, d, feats, pts, one_scene, P), InvalidArgument);
    EXPECT_THROW(ops::triplane_forward(ctx, d, feats, few_points, planes, P), InvalidArgument);
    Tensor dpl = ctx.tensor({2, 3, 8, 8, 4});
    EXPECT_THROW(ops::triplane_backward(ctx, d, nullptr, one_scene, ws, feats, pts, planes, P),
                 InvalidArgument);
    EXPECT_THROW(ops::triplane_backward(ctx, d, nullptr, dpl, ctx.tensor({1}), feats, pts, planes,
                                        P, TriplaneScheme::sort),
                 InvalidArgument)
        << "workspace too small";
    EXPECT_THROW(ops::triplane_backward(ctx, d, nullptr, dpl, planes, feats, pts, planes, P),
                 InvalidArgument)
        << "workspace aliases planes";
    d.batch = 0;
    EXPECT_THROW(ops::triplane_forward(ctx, d, feats, pts, planes, P), InvalidArgument);
}

} // namespace
