// The fused triplane-lookup + MLP SDF decoder against a double-precision host reference: forward
// (sdf and features) over odd shapes, both reduce modes, H 64 and 24, 2 and 3 hidden layers, with
// points inside and outside the cube; the grid mode on odd lattices, also over a cube other than
// the planes'; the backward (d_params, d_points, d_planes, the feature gradient) against central
// finite differences of L = sum(w * sdf) + sum(v * features) and against the analytic host
// backward over several chunks and segments; += / = semantics; bit-identical repeats; sentinel
// guards; argument errors; hidden width 256 and 4 hidden layers. Batches of B scenes sharing one
// decoder: per scene against the host, against B unbatched calls, against finite differences,
// and repeated bit for bit.
#include "runtime/ops/sdf.hpp"
#include "runtime/ops/triplane.hpp"
#include "tests/support/slice_pool.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <ostream>
#include <string>
#include <vector>

using namespace gcray;
using ops::SdfDesc;
using ops::TriplaneReduce;

namespace {

// ---- Host reference (double) ----

constexpr int kPlaneAxes[3][2] = {{0, 1}, {0, 2}, {1, 2}}; // (a, b) of xy, xz, yz

struct Axis {
    int i0;
    double f, du;
};

struct HostSdf {
    SdfDesc d;
    std::vector<double> planes, params; // planes of every scene of the batch
    std::size_t scene_offset = 0;       // where the current scene's planes start in `planes`

    int Cf() const { return ops::sdf_feature_width(d); }

    Axis axis(double a) const {
        const double last = d.plane.resolution - 1;
        const double u = (a / d.plane.bound + 1.0) / 2.0 * last;
        const double uc = std::clamp(u, 0.0, last);
        const int i0 = std::min(static_cast<int>(std::floor(uc)), d.plane.resolution - 2);
        return {i0, uc - i0, (u >= 0 && u <= last) ? last / (2.0 * d.plane.bound) : 0.0};
    }
    // Offset of texel (row b, col a) of plane k, and the 4 corner offsets/weights.
    void corners(int k, const double* pt, std::size_t* off, double* w, Axis* A, Axis* B) const {
        const std::size_t R = d.plane.resolution, C = d.plane.channels;
        *A = axis(pt[kPlaneAxes[k][0]]);
        *B = axis(pt[kPlaneAxes[k][1]]);
        const std::size_t base = scene_offset + ((k * R + B->i0) * R + A->i0) * C;
        off[0] = base, off[1] = base + C, off[2] = base + R * C, off[3] = base + R * C + C;
        w[0] = (1 - A->f) * (1 - B->f), w[1] = A->f * (1 - B->f);
        w[2] = (1 - A->f) * B->f, w[3] = A->f * B->f;
    }
    std::vector<double> lookup(const double* pt) const {
        const int C = d.plane.channels;
        const bool concat = d.plane.reduce == TriplaneReduce::concat;
        std::vector<double> f(Cf(), 0.0);
        for (int k = 0; k < 3; ++k) {
            std::size_t off[4];
            double w[4];
            Axis A, B;
            corners(k, pt, off, w, &A, &B);
            for (int c = 0; c < C; ++c)
                for (int q = 0; q < 4; ++q)
                    f[(concat ? k * C : 0) + c] += w[q] * planes[off[q] + c];
        }
        return f;
    }
    static double softplus(double z, double beta) {
        return std::max(z, 0.0) + std::log1p(std::exp(-beta * std::fabs(z))) / beta;
    }
    static double sigmoid(double x) { return 1.0 / (1.0 + std::exp(-x)); }

    // Forward of one point; acts[l] = input of layer l (acts[0] = features), zs[l] =
    // pre-activation.
    double forward(const double* pt, std::vector<std::vector<double>>* acts = nullptr,
                   std::vector<std::vector<double>>* zs = nullptr) const {
        const auto layout = ops::sdf_param_layout(d);
        std::vector<double> a = lookup(pt);
        if (acts)
            acts->assign(1, a);
        if (zs)
            zs->clear();
        for (int l = 0; l < d.layers; ++l) {
            const auto& o = layout[l];
            std::vector<double> z(o.out), next(o.out);
            for (int j = 0; j < o.out; ++j) {
                double s = params[o.bias + j];
                for (int k = 0; k < o.in; ++k)
                    s += a[k] * params[o.weight + static_cast<std::size_t>(k) * o.out + j];
                z[j] = s;
                next[j] = softplus(s, d.beta);
            }
            if (zs)
                zs->push_back(z);
            if (acts)
                acts->push_back(next);
            a = next;
        }
        const auto& o = layout[d.layers];
        double s = params[o.bias];
        for (int k = 0; k < o.in; ++k)
            s += a[k] * params[o.weight + k];
        return s;
    }

    // Analytic backward of one point: accumulates dparams/dplanes, returns d_feature in dfeat
    // (ds from the sdf, plus dfeat_in) and the point gradient in dpt.
    void backward(const double* pt, double ds, const double* dfeat_in, std::vector<double>& dparams,
                  std::vector<double>& dplanes, std::vector<double>& dfeat, double* dpt) const {
        const auto layout = ops::sdf_param_layout(d);
        std::vector<std::vector<double>> acts, zs;
        forward(pt, &acts, &zs);
        const auto& out = layout[d.layers];
        std::vector<double> da(out.in);
        for (int k = 0; k < out.in; ++k) {
            dparams[out.weight + k] += acts[d.layers][k] * ds;
            da[k] = params[out.weight + k] * ds;
        }
        dparams[out.bias] += ds;
        for (int l = d.layers - 1; l >= 0; --l) {
            const auto& o = layout[l];
            std::vector<double> dz(o.out), prev(o.in, 0.0);
            for (int j = 0; j < o.out; ++j)
                dz[j] = da[j] * sigmoid(d.beta * zs[l][j]);
            for (int k = 0; k < o.in; ++k)
                for (int j = 0; j < o.out; ++j) {
                    const std::size_t w = o.weight + static_cast<std::size_t>(k) * o.out + j;
                    dparams[w] += acts[l][k] * dz[j];
                    prev[k] += params[w] * dz[j];
                }
            for (int j = 0; j < o.out; ++j)
                dparams[o.bias + j] += dz[j];
            da = prev;
        }
        dfeat = da;
        if (dfeat_in)
            for (int c = 0; c < Cf(); ++c)
                dfeat[c] += dfeat_in[c];
        const int C = d.plane.channels;
        const bool concat = d.plane.reduce == TriplaneReduce::concat;
        dpt[0] = dpt[1] = dpt[2] = 0;
        for (int k = 0; k < 3; ++k) {
            std::size_t off[4];
            double w[4];
            Axis A, B;
            corners(k, pt, off, w, &A, &B);
            const double* g = dfeat.data() + (concat ? k * C : 0);
            double ga = 0, gb = 0;
            for (int c = 0; c < C; ++c) {
                for (int q = 0; q < 4; ++q)
                    dplanes[off[q] + c] += w[q] * g[c];
                const double t00 = planes[off[0] + c], t01 = planes[off[1] + c];
                const double t10 = planes[off[2] + c], t11 = planes[off[3] + c];
                ga += g[c] * ((1 - B.f) * (t01 - t00) + B.f * (t11 - t10));
                gb += g[c] * ((1 - A.f) * (t10 - t00) + A.f * (t11 - t01));
            }
            dpt[kPlaneAxes[k][0]] += ga * A.du;
            dpt[kPlaneAxes[k][1]] += gb * B.du;
        }
    }
};

std::vector<double> to_double(const std::vector<float>& v) {
    return {v.begin(), v.end()};
}

// ---- Problems ----

struct Shape {
    int P, C, R;
    TriplaneReduce reduce;
    int H, L;
    float bound;
};

std::string name_of(const Shape& s) {
    return "P" + std::to_string(s.P) + "_C" + std::to_string(s.C) + "_R" + std::to_string(s.R) +
           (s.reduce == TriplaneReduce::concat ? "_concat" : "_sum") + "_H" + std::to_string(s.H) +
           "_L" + std::to_string(s.L);
}

void PrintTo(const Shape& s, std::ostream* os) {
    *os << name_of(s);
}

SdfDesc desc_of(const Shape& s) {
    SdfDesc d;
    d.plane.channels = s.C;
    d.plane.resolution = s.R;
    d.plane.bound = s.bound;
    d.plane.reduce = s.reduce;
    d.hidden = s.H;
    d.layers = s.L;
    d.beta = 100.f;
    return d;
}

// Host data of a problem: planes, parameters (fan-in scaled), points (some outside the cube), for
// a batch of B scenes of P points each (planes [B, 3, R, R, C], points [B, P, 3]).
struct Problem {
    SdfDesc d;
    int P = 0; // per scene
    std::vector<float> planes, params, points;
    int B() const { return d.plane.batch; }
    int N() const { return B() * P; } // points of the batch
    std::size_t plane_n() const {     // per scene
        return 3 * static_cast<std::size_t>(d.plane.resolution) * d.plane.resolution *
               d.plane.channels;
    }
};

Problem make_problem(const Shape& s, std::uint32_t seed, int batch = 1) {
    Problem pr;
    pr.d = desc_of(s);
    pr.d.plane.batch = batch;
    pr.P = s.P;
    const std::size_t R = s.R;
    pr.planes = test::random_floats(batch * 3 * R * R * s.C, seed, -1.f, 1.f);
    pr.params = test::random_floats(ops::sdf_param_count(pr.d), seed + 1, -1.f, 1.f);
    for (const auto& o : ops::sdf_param_layout(pr.d)) {
        const float scale = 1.7f / std::sqrt(static_cast<float>(o.in));
        for (std::size_t i = o.weight; i < o.bias; ++i)
            pr.params[i] *= scale;
        for (int j = 0; j < o.out; ++j)
            pr.params[o.bias + j] *= 0.2f;
    }
    pr.points = test::random_floats(3 * static_cast<std::size_t>(s.P) * batch, seed + 2,
                                    -1.15f * s.bound, 1.15f * s.bound);
    return pr;
}

HostSdf host_of(const Problem& pr) {
    return {pr.d, to_double(pr.planes), to_double(pr.params)};
}

struct Device {
    Tensor planes, params, points;
};

Device upload(Context& ctx, const Problem& pr) {
    return {test::upload(ctx, pr.planes), test::upload(ctx, pr.params),
            test::upload(ctx, pr.points)};
}

// Reference sdf and features of every point of the batch.
void host_forward(const Problem& pr, std::vector<double>& sdf, std::vector<double>& feat) {
    HostSdf h = host_of(pr);
    const int Cf = h.Cf();
    sdf.assign(pr.N(), 0);
    feat.assign(static_cast<std::size_t>(pr.N()) * Cf, 0);
    for (int p = 0; p < pr.N(); ++p) {
        h.scene_offset = static_cast<std::size_t>(p / pr.P) * pr.plane_n();
        const double pt[3] = {pr.points[3 * p], pr.points[3 * p + 1], pr.points[3 * p + 2]};
        sdf[p] = h.forward(pt);
        const std::vector<double> f = h.lookup(pt);
        std::copy(f.begin(), f.end(), feat.begin() + static_cast<std::ptrdiff_t>(p) * Cf);
    }
}

// ---- Forward ----

class SdfForward : public ::testing::TestWithParam<Shape> {};

TEST_P(SdfForward, MatchesHostReference) {
    Context& ctx = test::context();
    const Problem pr = make_problem(GetParam(), 101);
    const Device dev = upload(ctx, pr);
    const int Cf = ops::sdf_feature_width(pr.d);
    test::Guarded sdf = test::guarded(ctx, pr.P);
    test::Guarded feat = test::guarded(ctx, static_cast<std::size_t>(pr.P) * Cf);
    test::upload_guarded(ctx, sdf, {});
    test::upload_guarded(ctx, feat, {});
    ops::sdf_forward(ctx, pr.d, sdf.view, &feat.view, dev.points, dev.planes, dev.params, pr.P);
    std::vector<double> ref_sdf, ref_feat;
    host_forward(pr, ref_sdf, ref_feat);
    const std::vector<float> got_sdf = test::download_guarded(ctx, sdf);
    const std::vector<float> got_feat = test::download_guarded(ctx, feat);
    EXPECT_TRUE(test::all_close(got_sdf, ref_sdf, 5e-6, 2e-5));
    EXPECT_TRUE(test::all_close(got_feat, ref_feat, 1e-5, 1e-5));

    // Without the features output the sdf is the same, bit for bit.
    test::upload_guarded(ctx, sdf, {});
    ops::sdf_forward(ctx, pr.d, sdf.view, nullptr, dev.points, dev.planes, dev.params, pr.P);
    EXPECT_TRUE(test::bit_identical(test::download_guarded(ctx, sdf), got_sdf));

    // The inline lookup agrees with the triplane op's.
    Tensor tri = ctx.tensor({pr.P, Cf});
    ops::triplane_forward(ctx, pr.d.plane, tri, dev.points, dev.planes, pr.P);
    EXPECT_TRUE(test::all_close(test::download(ctx, tri), to_double(got_feat), 1e-6, 1e-6));
}

const Shape kShapes[] = {
    {1, 3, 8, TriplaneReduce::sum, 64, 2, 1.f},
    {13, 3, 33, TriplaneReduce::concat, 24, 3, 1.5f},
    {1000, 16, 33, TriplaneReduce::sum, 64, 2, 1.f},
    {4099, 16, 8, TriplaneReduce::concat, 64, 3, 1.f},
    {4099, 32, 33, TriplaneReduce::sum, 64, 3, 1.f},
    {1000, 32, 8, TriplaneReduce::concat, 24, 2, 0.75f},
    // H 13 and C 5 leave no vector width but 1; one hidden layer.
    {257, 5, 8, TriplaneReduce::concat, 13, 1, 1.f},
    // The widest and deepest supported decoders (one point per work-item at H 256).
    {301, 16, 9, TriplaneReduce::sum, 256, 2, 1.f},
    {301, 8, 9, TriplaneReduce::concat, 32, 4, 1.f},
};

INSTANTIATE_TEST_SUITE_P(Shapes, SdfForward, ::testing::ValuesIn(kShapes),
                         [](const auto& pi) { return name_of(pi.param); });

// ---- Grid mode ----

// (shape, G, lattice bound as a multiple of the planes' bound; 0 = the overload without one)
class SdfGrid : public ::testing::TestWithParam<std::tuple<Shape, int, float>> {};

TEST_P(SdfGrid, MatchesHostReference) {
    Context& ctx = test::context();
    const Shape shape = std::get<0>(GetParam());
    const int G = std::get<1>(GetParam());
    const float lattice = std::get<2>(GetParam());
    const Problem pr = make_problem(shape, 202);
    const Device dev = upload(ctx, pr);
    const std::size_t n = static_cast<std::size_t>(G) * G * G;
    test::Guarded grid = test::guarded(ctx, n);
    test::upload_guarded(ctx, grid, {});
    ops::SdfTunables tun = ops::sdf_default_tunables(ctx.device());
    tun.grid_slab = 101; // several slabs that do not align with rows or planes of the lattice
    const float B = lattice > 0.f ? lattice * pr.d.plane.bound : pr.d.plane.bound;
    if (lattice > 0.f)
        ops::sdf_grid(ctx, pr.d, grid.view, dev.planes, dev.params, G, B, &tun);
    else
        ops::sdf_grid(ctx, pr.d, grid.view, dev.planes, dev.params, G, &tun);
    const std::vector<float> got = test::download_guarded(ctx, grid);

    // The lattice coordinates as the kernel rounds them: one fma from -B in float.
    const HostSdf h = host_of(pr);
    const float step = 2.f * B / static_cast<float>(G - 1);
    std::vector<double> ref(n);
    for (int z = 0; z < G; ++z)
        for (int y = 0; y < G; ++y)
            for (int x = 0; x < G; ++x) {
                const double pt[3] = {std::fma(static_cast<float>(x), step, -B),
                                      std::fma(static_cast<float>(y), step, -B),
                                      std::fma(static_cast<float>(z), step, -B)};
                ref[(static_cast<std::size_t>(z) * G + y) * G + x] = h.forward(pt);
            }
    EXPECT_TRUE(test::all_close(got, ref, 5e-6, 2e-5));
    // The lattice's corners are the cube's corners.
    EXPECT_NEAR(std::fma(static_cast<float>(G - 1), step, -B), B, 1e-6 * B);

    // Grid mode agrees with the point mode on the same coordinates.
    std::vector<float> pts(3 * n);
    for (std::size_t i = 0; i < n; ++i) {
        pts[3 * i + 0] = std::fma(static_cast<float>(i % G), step, -B);
        pts[3 * i + 1] = std::fma(static_cast<float>((i / G) % G), step, -B);
        pts[3 * i + 2] = std::fma(static_cast<float>(i / (G * G)), step, -B);
    }
    Tensor tp = test::upload(ctx, pts), ts = ctx.tensor({static_cast<std::int64_t>(n)});
    ops::sdf_forward(ctx, pr.d, ts, nullptr, tp, dev.planes, dev.params, static_cast<int>(n));
    EXPECT_TRUE(test::bit_identical(test::download(ctx, ts), got));
}

INSTANTIATE_TEST_SUITE_P(Lattices, SdfGrid,
                         ::testing::Values(std::make_tuple(kShapes[2], 9, 0.f),
                                           std::make_tuple(kShapes[1], 17, 0.f),
                                           // Finer cells inside the planes' cube.
                                           std::make_tuple(kShapes[1], 17, 0.6f),
                                           // Past the planes: their clamped border.
                                           std::make_tuple(kShapes[2], 9, 1.3f)),
                         [](const auto& pi) {
                             const float L = std::get<2>(pi.param);
                             return name_of(std::get<0>(pi.param)) + "_G" +
                                    std::to_string(std::get<1>(pi.param)) +
                                    (L > 0.f ? "_L" + std::to_string(static_cast<int>(L * 10))
                                             : "");
                         });

// ---- Backward ----

struct Grads {
    std::vector<float> d_params, d_points, d_planes, d_features;
};

// Runs the backward with d_sdf = w (and the features' upstream gradient v when given), into
// zeroed d_params / d_planes and a garbage-filled d_points.
Grads device_backward(Context& ctx, const Problem& pr, const Device& dev,
                      const std::vector<float>& w, const std::vector<float>* v,
                      const ops::SdfTunables* tun = nullptr) {
    const int Cf = ops::sdf_feature_width(pr.d);
    const std::size_t np = ops::sdf_param_count(pr.d);
    test::Guarded dparams = test::guarded(ctx, np), dpoints = test::guarded(ctx, 3 * pr.N());
    test::Guarded dplanes = test::guarded(ctx, pr.planes.size());
    test::upload_guarded(ctx, dparams, std::vector<float>(np, 0.f));
    test::upload_guarded(ctx, dplanes, std::vector<float>(pr.planes.size(), 0.f));
    test::upload_guarded(ctx, dpoints, std::vector<float>(3 * pr.N(), 12345.f));
    Tensor tw = test::upload(ctx, w);
    Tensor tv = v ? test::upload(ctx, *v) : Tensor();
    // The workspace between sentinels: the op stays inside the size it asked for.
    test::Guarded ws =
        test::guarded(ctx, ops::sdf_backward_workspace_elements(ctx.device(), pr.d, pr.P, tun));
    test::upload_guarded(ctx, ws, {});
    ops::sdf_backward(ctx, pr.d, &dpoints.view, &dplanes.view, dparams.view, ws.view, tw,
                      v ? &tv : nullptr, dev.points, dev.planes, dev.params, pr.P, tun);
    Grads g;
    g.d_params = test::download_guarded(ctx, dparams);
    g.d_points = test::download_guarded(ctx, dpoints);
    g.d_planes = test::download_guarded(ctx, dplanes);
    test::download_guarded(ctx, ws);
    g.d_features = test::download(ctx, ops::sdf_backward_feature_gradient(pr.d, ws.view, pr.P));
    EXPECT_EQ(g.d_features.size(), static_cast<std::size_t>(pr.N()) * Cf);
    return g;
}

// The analytic host backward of L = sum w sdf + sum v features.
struct RefGrads {
    std::vector<double> d_params, d_points, d_planes, d_features;
};

RefGrads host_backward(const Problem& pr, const std::vector<float>& w,
                       const std::vector<float>* v) {
    HostSdf h = host_of(pr);
    const int Cf = h.Cf();
    RefGrads r;
    r.d_params.assign(pr.params.size(), 0);
    r.d_planes.assign(pr.planes.size(), 0);
    r.d_points.assign(3 * pr.N(), 0);
    r.d_features.assign(static_cast<std::size_t>(pr.N()) * Cf, 0);
    std::vector<double> df, vin(Cf);
    for (int p = 0; p < pr.N(); ++p) {
        h.scene_offset = static_cast<std::size_t>(p / pr.P) * pr.plane_n();
        const double pt[3] = {pr.points[3 * p], pr.points[3 * p + 1], pr.points[3 * p + 2]};
        if (v)
            for (int c = 0; c < Cf; ++c)
                vin[c] = (*v)[static_cast<std::size_t>(p) * Cf + c];
        h.backward(pt, w[p], v ? vin.data() : nullptr, r.d_params, r.d_planes, df,
                   &r.d_points[3 * p]);
        std::copy(df.begin(), df.end(), r.d_features.begin() + static_cast<std::ptrdiff_t>(p) * Cf);
    }
    return r;
}

// L = sum_p w_p sdf_p + sum v . features on the host in double, over the batch's points (point p
// in scene p / (N / B)).
double host_loss(HostSdf h, const std::vector<double>& pts, const std::vector<float>& w,
                 const std::vector<float>* v) {
    const int Cf = h.Cf();
    const std::size_t per_scene = w.size() / static_cast<std::size_t>(h.d.plane.batch);
    const std::size_t plane_n = h.planes.size() / static_cast<std::size_t>(h.d.plane.batch);
    double L = 0;
    for (std::size_t p = 0; p < w.size(); ++p) {
        h.scene_offset = p / per_scene * plane_n;
        L += w[p] * h.forward(&pts[3 * p]);
        if (v) {
            const std::vector<double> f = h.lookup(&pts[3 * p]);
            for (int c = 0; c < Cf; ++c)
                L += (*v)[p * Cf + c] * f[c];
        }
    }
    return L;
}

// Central differences of host_loss wrt the entries `which` of x (params, planes or points).
std::vector<double> finite_differences(HostSdf h, std::vector<double> pts,
                                       const std::vector<float>& w, const std::vector<float>* v,
                                       int target, const std::vector<std::size_t>& which,
                                       double step) {
    std::vector<double> out;
    for (std::size_t i : which) {
        double& x = target == 0 ? h.params[i] : target == 1 ? h.planes[i] : pts[i];
        const double x0 = x;
        x = x0 + step;
        const double up = host_loss(h, pts, w, v);
        x = x0 - step;
        const double down = host_loss(h, pts, w, v);
        x = x0;
        out.push_back((up - down) / (2 * step));
    }
    return out;
}

std::vector<float> pick(const std::vector<float>& v, const std::vector<std::size_t>& which) {
    std::vector<float> out;
    for (std::size_t i : which)
        out.push_back(v[i]);
    return out;
}

std::vector<std::size_t> every(std::size_t n, std::size_t stride, std::size_t first = 0) {
    std::vector<std::size_t> out;
    for (std::size_t i = first; i < n; i += stride)
        out.push_back(i);
    return out;
}

class SdfBackwardFd : public ::testing::TestWithParam<Shape> {};

// Device gradients against central differences (step 1e-6, in double on the host forward; the
// truncation error is ~1e-10, the device's float error up to ~1e-6 here, hence the tolerance
// atol 1e-5 + rtol 1e-4).
TEST_P(SdfBackwardFd, MatchesFiniteDifferences) {
    Context& ctx = test::context();
    const Problem pr = make_problem(GetParam(), 303);
    const Device dev = upload(ctx, pr);
    const int Cf = ops::sdf_feature_width(pr.d);
    const std::vector<float> w = test::random_floats(pr.P, 304, -1.f, 1.f);
    const std::vector<float> v = test::random_floats(static_cast<std::size_t>(pr.P) * Cf, 305);
    const HostSdf h = host_of(pr);
    const std::vector<double> pts = to_double(pr.points);
    const double step = 1e-6, atol = 1e-5, rtol = 1e-4;

    for (const std::vector<float>* vin : {static_cast<const std::vector<float>*>(nullptr), &v}) {
        SCOPED_TRACE(vin ? "with d_features" : "d_sdf only");
        const Grads g = device_backward(ctx, pr, dev, w, vin);
        // Every 7th parameter; about 200 of the wide decoders' (the host loss is O(P H^2)).
        std::vector<std::size_t> params_at =
            every(pr.params.size(), std::max<std::size_t>(7, pr.params.size() / 200), 3);
        params_at.push_back(pr.params.size() - 1); // the output bias
        EXPECT_TRUE(test::all_close(pick(g.d_params, params_at),
                                    finite_differences(h, pts, w, vin, 0, params_at, step), atol,
                                    rtol))
            << "d_params";
        const auto points_at = every(pts.size(), 1);
        EXPECT_TRUE(test::all_close(
            g.d_points, finite_differences(h, pts, w, vin, 2, points_at, step), atol, rtol))
            << "d_points";
        const auto planes_at = every(pr.planes.size(), 5, 1);
        EXPECT_TRUE(test::all_close(pick(g.d_planes, planes_at),
                                    finite_differences(h, pts, w, vin, 1, planes_at, step), atol,
                                    rtol))
            << "d_planes";
        // The feature gradient against the host adjoint (itself checked against differences in
        // SdfHostReference.BackwardMatchesFiniteDifferences).
        const RefGrads r = host_backward(pr, w, vin);
        EXPECT_TRUE(test::all_close(g.d_features, r.d_features, 2e-6, 2e-5)) << "d_features";
    }
}

// Each decoder shape (C, reduce, H, L) is a program of its own, compiled on first use, so the
// suites below reuse kShapes' decoders with their own point counts, resolutions and bounds:
// a cold kernel cache (CI) compiles each once.
INSTANTIATE_TEST_SUITE_P(Shapes, SdfBackwardFd,
                         ::testing::Values(Shape{13, 3, 8, TriplaneReduce::concat, 24, 3, 1.5f},
                                           Shape{13, 16, 8, TriplaneReduce::sum, 64, 2, 1.f},
                                           Shape{13, 5, 8, TriplaneReduce::concat, 13, 1, 1.f},
                                           Shape{7, 16, 8, TriplaneReduce::sum, 256, 2, 1.f},
                                           Shape{13, 8, 8, TriplaneReduce::concat, 32, 4, 1.f}),
                         [](const auto& pi) { return name_of(pi.param); });

// The host's analytic backward is itself checked against differences, so that the larger
// comparisons below rest on it.
TEST(SdfHostReference, BackwardMatchesFiniteDifferences) {
    const Problem pr = make_problem({5, 4, 8, TriplaneReduce::concat, 8, 2, 1.f}, 404);
    const std::vector<float> w = test::random_floats(pr.P, 405);
    const std::vector<float> v = test::random_floats(5 * 12, 406);
    const RefGrads r = host_backward(pr, w, &v);
    const HostSdf h = host_of(pr);
    const std::vector<double> pts = to_double(pr.points);
    const auto all_params = every(pr.params.size(), 1);
    const auto all_planes = every(pr.planes.size(), 1);
    const auto all_points = every(pts.size(), 1);
    const auto fd_p = finite_differences(h, pts, w, &v, 0, all_params, 1e-6);
    const auto fd_t = finite_differences(h, pts, w, &v, 1, all_planes, 1e-6);
    const auto fd_x = finite_differences(h, pts, w, &v, 2, all_points, 1e-6);
    for (std::size_t i = 0; i < fd_p.size(); ++i)
        ASSERT_NEAR(r.d_params[i], fd_p[i], 1e-6 + 1e-5 * std::fabs(fd_p[i])) << "param " << i;
    for (std::size_t i = 0; i < fd_t.size(); ++i)
        ASSERT_NEAR(r.d_planes[i], fd_t[i], 1e-6 + 1e-5 * std::fabs(fd_t[i])) << "plane " << i;
    for (std::size_t i = 0; i < fd_x.size(); ++i)
        ASSERT_NEAR(r.d_points[i], fd_x[i], 1e-6 + 1e-5 * std::fabs(fd_x[i])) << "point " << i;
}

class SdfBackward : public ::testing::TestWithParam<Shape> {};

// Bigger problems against the analytic host backward, with small chunks and several segments so
// that the chunk loop, the partial sums and their reduction are all exercised.
TEST_P(SdfBackward, MatchesHostBackward) {
    Context& ctx = test::context();
    const Problem pr = make_problem(GetParam(), 505);
    const Device dev = upload(ctx, pr);
    const int Cf = ops::sdf_feature_width(pr.d);
    const std::vector<float> w = test::random_floats(pr.P, 506);
    const std::vector<float> v = test::random_floats(static_cast<std::size_t>(pr.P) * Cf, 507);
    ops::SdfTunables tun = ops::sdf_default_tunables(ctx.device());
    tun.chunk = 1001;
    tun.segments = 3;
    const Grads g = device_backward(ctx, pr, dev, w, &v, &tun);
    const RefGrads r = host_backward(pr, w, &v);
    // d_params and d_planes sum many terms that partly cancel: their float error grows like
    // sqrt(P) * |term| rather than with |sum|.
    const double scale = std::sqrt(static_cast<double>(pr.P));
    EXPECT_TRUE(test::all_close(g.d_params, r.d_params, 2e-6 * scale, 2e-5)) << "d_params";
    EXPECT_TRUE(test::all_close(g.d_points, r.d_points, 3e-5, 1e-4)) << "d_points";
    EXPECT_TRUE(test::all_close(g.d_planes, r.d_planes, 2e-6 * scale, 2e-5)) << "d_planes";
    EXPECT_TRUE(test::all_close(g.d_features, r.d_features, 2e-6, 2e-5)) << "d_features";

    // The default chunking gives the same gradients up to rounding, and repeats bit for bit.
    const Grads a = device_backward(ctx, pr, dev, w, &v);
    const Grads b = device_backward(ctx, pr, dev, w, &v);
    EXPECT_TRUE(test::all_close(a.d_params, r.d_params, 2e-6 * scale, 2e-5));
    EXPECT_TRUE(test::bit_identical(a.d_params, b.d_params));
    EXPECT_TRUE(test::bit_identical(a.d_points, b.d_points));
    EXPECT_TRUE(test::bit_identical(a.d_planes, b.d_planes));
    EXPECT_TRUE(test::bit_identical(a.d_features, b.d_features));
}

INSTANTIATE_TEST_SUITE_P(Shapes, SdfBackward,
                         ::testing::Values(kShapes[3], kShapes[4], kShapes[5], kShapes[7],
                                           kShapes[8]),
                         [](const auto& pi) { return name_of(pi.param); });

// ---- Semantics, determinism, tunables ----

TEST(SdfSemantics, ParamsAndPlanesAccumulatePointsAssign) {
    Context& ctx = test::context();
    const Problem pr = make_problem(kShapes[2], 606);
    const Device dev = upload(ctx, pr);
    const std::vector<float> w = test::random_floats(pr.P, 607);
    const Grads g = device_backward(ctx, pr, dev, w, nullptr);

    const std::size_t np = pr.params.size();
    const std::vector<float> init_params = test::random_floats(np, 608);
    const std::vector<float> init_planes = test::random_floats(pr.planes.size(), 609);
    Tensor dparams = test::upload(ctx, init_params), dplanes = test::upload(ctx, init_planes);
    Tensor dpoints = test::upload(ctx, test::random_floats(3 * pr.P, 610, 1e3f, 1e4f));
    Tensor tw = test::upload(ctx, w);
    Tensor ws = ctx.tensor({static_cast<std::int64_t>(
        ops::sdf_backward_workspace_elements(ctx.device(), pr.d, pr.P))});
    for (int call = 1; call <= 2; ++call) {
        ops::sdf_backward(ctx, pr.d, &dpoints, &dplanes, dparams, ws, tw, nullptr, dev.points,
                          dev.planes, dev.params, pr.P);
        std::vector<double> want_params(np), want_planes(init_planes.size());
        for (std::size_t i = 0; i < np; ++i)
            want_params[i] = init_params[i] + call * static_cast<double>(g.d_params[i]);
        for (std::size_t i = 0; i < init_planes.size(); ++i)
            want_planes[i] = init_planes[i] + call * static_cast<double>(g.d_planes[i]);
        EXPECT_TRUE(test::all_close(test::download(ctx, dparams), want_params, 1e-5, 1e-5));
        EXPECT_TRUE(test::all_close(test::download(ctx, dplanes), want_planes, 1e-5, 1e-5));
        EXPECT_TRUE(test::bit_identical(test::download(ctx, dpoints), g.d_points));
    }
    // Without d_points and d_planes only the parameters move.
    ops::sdf_backward(ctx, pr.d, nullptr, nullptr, dparams, ws, tw, nullptr, dev.points, dev.planes,
                      dev.params, pr.P);
    std::vector<double> want(np);
    for (std::size_t i = 0; i < np; ++i)
        want[i] = init_params[i] + 3.0 * g.d_params[i];
    EXPECT_TRUE(test::all_close(test::download(ctx, dparams), want, 2e-5, 1e-5));
}

TEST(SdfDeterminism, RepeatsAreBitIdentical) {
    Context& ctx = test::context();
    const Problem pr = make_problem(kShapes[4], 707);
    const Device dev = upload(ctx, pr);
    Tensor s1 = ctx.tensor({pr.P}), s2 = ctx.tensor({pr.P});
    ops::sdf_forward(ctx, pr.d, s1, nullptr, dev.points, dev.planes, dev.params, pr.P);
    ops::sdf_forward(ctx, pr.d, s2, nullptr, dev.points, dev.planes, dev.params, pr.P);
    EXPECT_TRUE(test::bit_identical(test::download(ctx, s1), test::download(ctx, s2)));
    const int G = 9;
    Tensor g1 = ctx.tensor({G, G, G}), g2 = ctx.tensor({G, G, G});
    ops::sdf_grid(ctx, pr.d, g1, dev.planes, dev.params, G);
    ops::sdf_grid(ctx, pr.d, g2, dev.planes, dev.params, G);
    EXPECT_TRUE(test::bit_identical(test::download(ctx, g1), test::download(ctx, g2)));
    // (Backward repeats are checked in SdfBackward.MatchesHostBackward.)
}

// The GPU-style configuration (narrow vectors, one point per work-item, parameters staged in
// local memory, wide work-groups, many segments) computes the same function on this device.
TEST(SdfTunables, GpuStyleConfigurationMatchesHost) {
    Context& ctx = test::context();
    const Problem pr = make_problem({777, 16, 33, TriplaneReduce::sum, 64, 2, 1.f}, 808);
    const Device dev = upload(ctx, pr);
    ops::SdfTunables tun;
    tun.vector_width = 4;
    tun.points_per_item = 1;
    tun.local_params = 1;
    tun.grad_vectors = 1;
    tun.work_group = 64;
    tun.grad_work_group = 16;
    tun.chunk = 300;
    tun.segments = 7;
    test::Guarded sdf = test::guarded(ctx, pr.P);
    test::upload_guarded(ctx, sdf, {});
    ops::sdf_forward(ctx, pr.d, sdf.view, nullptr, dev.points, dev.planes, dev.params, pr.P, &tun);
    std::vector<double> ref_sdf, ref_feat;
    host_forward(pr, ref_sdf, ref_feat);
    EXPECT_TRUE(test::all_close(test::download_guarded(ctx, sdf), ref_sdf, 5e-6, 2e-5));
    const std::vector<float> w = test::random_floats(pr.P, 809);
    const Grads g = device_backward(ctx, pr, dev, w, nullptr, &tun);
    const RefGrads r = host_backward(pr, w, nullptr);
    const double scale = std::sqrt(static_cast<double>(pr.P));
    EXPECT_TRUE(test::all_close(g.d_params, r.d_params, 2e-6 * scale, 2e-5));
    EXPECT_TRUE(test::all_close(g.d_points, r.d_points, 3e-5, 1e-4));
    EXPECT_TRUE(test::all_close(g.d_planes, r.d_planes, 2e-6 * scale, 2e-5));
}

// A NaN coordinate reads the cube's lower face (as the triplane op does) and so can never index
// outside the planes; its gradient along that axis is zero.
TEST(SdfRobustness, NanCoordinateReadsTheLowerFace) {
    Context& ctx = test::context();
    Problem pr = make_problem(kShapes[2], 1001);
    pr.P = 2;
    const float B = pr.d.plane.bound, nan = std::numeric_limits<float>::quiet_NaN();
    pr.points = {nan, 0.3f, -0.2f, -B, 0.3f, -0.2f};
    const Device dev = upload(ctx, pr);
    test::Guarded sdf = test::guarded(ctx, 2);
    test::upload_guarded(ctx, sdf, {});
    ops::sdf_forward(ctx, pr.d, sdf.view, nullptr, dev.points, dev.planes, dev.params, 2);
    const std::vector<float> s = test::download_guarded(ctx, sdf);
    EXPECT_TRUE(std::isfinite(s[0]));
    EXPECT_EQ(s[0], s[1]);
    const Grads g = device_backward(ctx, pr, dev, {1.f, 1.f}, nullptr);
    EXPECT_EQ(g.d_points[0], 0.f);
    EXPECT_EQ(g.d_points[1], g.d_points[4]);
    EXPECT_EQ(g.d_points[2], g.d_points[5]);
}

// ---- Argument errors ----

TEST(SdfErrors, RejectsBadArguments) {
    Context& ctx = test::context();
    const Problem pr = make_problem({10, 3, 8, TriplaneReduce::sum, 64, 2, 1.f}, 909);
    const Device dev = upload(ctx, pr);
    Tensor sdf = ctx.tensor({10}),
           d_params = ctx.tensor({static_cast<std::int64_t>(ops::sdf_param_count(pr.d))});
    Tensor small_params = ctx.tensor({static_cast<std::int64_t>(pr.params.size() - 1)});
    Tensor small_points = ctx.tensor({29});
    Tensor ws = ctx.tensor({1 << 20});
    auto expect_invalid = [](auto&& fn, const char* needle) {
        try {
            fn();
            ADD_FAILURE() << "no InvalidArgument; expected one mentioning '" << needle << "'";
        } catch (const InvalidArgument& e) {
            EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
        }
    };
    expect_invalid(
        [&] {
            ops::sdf_forward(ctx, pr.d, sdf, nullptr, dev.points, dev.planes, small_params, 10);
        },
        "params");
    expect_invalid(
        [&] {
            ops::sdf_forward(ctx, pr.d, sdf, nullptr, small_points, dev.planes, dev.params, 10);
        },
        "points");
    expect_invalid(
        [&] { ops::sdf_forward(ctx, pr.d, sdf, nullptr, dev.points, dev.planes, dev.params, 11); },
        "points");
    expect_invalid(
        [&] { ops::sdf_forward(ctx, pr.d, sdf, nullptr, dev.points, dev.planes, dev.params, -1); },
        "negative");
    Tensor feat = ctx.tensor({29});
    expect_invalid(
        [&] { ops::sdf_forward(ctx, pr.d, sdf, &feat, dev.points, dev.planes, dev.params, 10); },
        "features");
    for (int H : {0, ops::kSdfMaxHidden + 1}) {
        SdfDesc bad = pr.d;
        bad.hidden = H;
        expect_invalid(
            [&] {
                ops::sdf_forward(ctx, bad, sdf, nullptr, dev.points, dev.planes, dev.params, 10);
            },
            "hidden width");
    }
    for (int L : {0, ops::kSdfMaxLayers + 1}) {
        SdfDesc bad = pr.d;
        bad.layers = L;
        expect_invalid(
            [&] {
                ops::sdf_forward(ctx, bad, sdf, nullptr, dev.points, dev.planes, dev.params, 10);
            },
            "layer count");
    }
    {
        SdfDesc bad = pr.d;
        bad.plane.resolution = 1;
        expect_invalid(
            [&] {
                ops::sdf_forward(ctx, bad, sdf, nullptr, dev.points, dev.planes, dev.params, 10);
            },
            "resolution");
        bad = pr.d;
        bad.beta = 0.f;
        expect_invalid(
            [&] {
                ops::sdf_forward(ctx, bad, sdf, nullptr, dev.points, dev.planes, dev.params, 10);
            },
            "beta");
        bad = pr.d;
        bad.plane.resolution = 9; // planes tensor now too small
        expect_invalid(
            [&] {
                ops::sdf_forward(ctx, bad, sdf, nullptr, dev.points, dev.planes, dev.params, 10);
            },
            "planes");
    }
    Tensor grid = ctx.tensor({9 * 9 * 9 - 1});
    expect_invalid([&] { ops::sdf_grid(ctx, pr.d, grid, dev.planes, dev.params, 9); }, "grid");
    expect_invalid([&] { ops::sdf_grid(ctx, pr.d, grid, dev.planes, dev.params, 1); }, "grid size");
    Tensor grid9 = ctx.tensor({9 * 9 * 9});
    expect_invalid([&] { ops::sdf_grid(ctx, pr.d, grid9, dev.planes, dev.params, 9, 0.f); },
                   "lattice bound");
    expect_invalid(
        [&] { ops::sdf_grid(ctx, pr.d, grid9, dev.planes, dev.params, 9, std::nanf("")); },
        "lattice bound");
    expect_invalid(
        [&] {
            ops::sdf_backward(ctx, pr.d, nullptr, nullptr, d_params, ws, sdf, nullptr, dev.points,
                              dev.planes, small_params, 10);
        },
        "params");
    expect_invalid(
        [&] {
            ops::sdf_backward(ctx, pr.d, nullptr, nullptr, small_params, ws, sdf, nullptr,
                              dev.points, dev.planes, dev.params, 10);
        },
        "d_params");
    expect_invalid(
        [&] {
            ops::sdf_backward(ctx, pr.d, nullptr, nullptr, d_params, ws, sdf, nullptr, small_points,
                              dev.planes, dev.params, 10);
        },
        "points");
    expect_invalid(
        [&] {
            ops::sdf_backward(ctx, pr.d, &small_points, nullptr, d_params, ws, sdf, nullptr,
                              dev.points, dev.planes, dev.params, 10);
        },
        "d_points");
}

TEST(SdfLayout, ParameterLayoutIsContiguousAndDocumented) {
    SdfDesc d = desc_of({1, 5, 4, TriplaneReduce::concat, 24, 3, 1.f});
    const auto layout = ops::sdf_param_layout(d);
    ASSERT_EQ(layout.size(), 4u);
    EXPECT_EQ(layout[0].weight, 0u);
    EXPECT_EQ(layout[0].in, 15);
    EXPECT_EQ(layout[0].bias, 15u * 24);
    EXPECT_EQ(layout[1].weight, 15u * 24 + 24);
    EXPECT_EQ(layout[1].in, 24);
    EXPECT_EQ(layout[3].out, 1);
    EXPECT_EQ(layout[3].bias + 1, ops::sdf_param_count(d));
    for (std::size_t l = 1; l < layout.size(); ++l)
        EXPECT_EQ(layout[l].weight, layout[l - 1].bias + layout[l - 1].out);
}

// ---- Batches of scenes sharing one decoder ----

std::int64_t i64(std::size_t n) {
    return static_cast<std::int64_t>(n);
}

template <class T>
std::vector<T> part(const std::vector<T>& v, std::size_t first, std::size_t count) {
    return std::vector<T>(v.begin() + static_cast<std::ptrdiff_t>(first),
                          v.begin() + static_cast<std::ptrdiff_t>(first + count));
}

class SdfBatch : public ::testing::TestWithParam<Shape> {};

// B = 3 scenes in one call, every tensor (workspace included) at an odd offset of one sentinel
// pool: forward, grid and backward against the host per scene (d_params summed over all scenes),
// and against three unbatched calls. Per-point results (sdf, features, grid, d_points, the feature
// gradient) and d_planes (one triplane block per scene at this P) do not depend on the batching,
// bit for bit; d_params sums the same terms in another grouping (chunks cross scenes), so it
// agrees to rounding.
TEST_P(SdfBatch, MatchesHostPerSceneAndSeparateCalls) {
    Context& ctx = test::context();
    const int B = 3, G = 7;
    const Problem pr = make_problem(GetParam(), 1101, B);
    const int P = pr.P, N = pr.N(), Cf = ops::sdf_feature_width(pr.d);
    const std::size_t n = pr.plane_n(), np = pr.params.size(), g3 = G * G * G;
    const std::vector<float> w = test::random_floats(N, 1102);
    const std::vector<float> v = test::random_floats(static_cast<std::size_t>(N) * Cf, 1103);
    ops::SdfTunables tun = ops::sdf_default_tunables(ctx.device());
    tun.grid_slab = 101;
    const std::size_t ws_n = ops::sdf_backward_workspace_elements(ctx.device(), pr.d, P, &tun);
    test::SlicePool pool(ctx,
                         3 * pr.planes.size() + 3 * np + N * (2 * Cf + 12) + B * g3 + ws_n + 4096);
    Tensor planes = pool.place({B, i64(n)}, pr.planes, "planes");
    Tensor params = pool.place({i64(np)}, pr.params, "params");
    Tensor points = pool.place({B, P, 3}, pr.points, "points");
    Tensor sdf = pool.place({B, P}, {}, "sdf"), feat = pool.place({B, P, Cf}, {}, "features");
    Tensor grid = pool.place({B, G, G, G}, {}, "grid");
    Tensor dsdf = pool.place({B, P}, w, "d_sdf"), dfeat = pool.place({B, P, Cf}, v, "d_features");
    Tensor dparams = pool.place({i64(np)}, std::vector<float>(np, 0.f), "d_params");
    Tensor dplanes = pool.place({B, i64(n)}, std::vector<float>(pr.planes.size(), 0.f), "d_planes");
    Tensor dpoints = pool.place({B, P, 3}, {}, "d_points");
    Tensor ws = pool.place({i64(ws_n)}, {}, "workspace");
    pool.upload();
    ops::sdf_forward(ctx, pr.d, sdf, &feat, points, planes, params, P, &tun);
    ops::sdf_grid(ctx, pr.d, grid, planes, params, G, &tun);
    ops::sdf_backward(ctx, pr.d, &dpoints, &dplanes, dparams, ws, dsdf, &dfeat, points, planes,
                      params, P, &tun);
    const auto got_sdf = test::download(ctx, sdf), got_feat = test::download(ctx, feat);
    const auto got_grid = test::download(ctx, grid), got_dparams = test::download(ctx, dparams);
    const auto got_dplanes = test::download(ctx, dplanes), got_dpts = test::download(ctx, dpoints);
    const auto got_dfeat = test::download(ctx, ops::sdf_backward_feature_gradient(pr.d, ws, P));
    EXPECT_TRUE(pool.guards_intact());

    std::vector<double> ref_sdf, ref_feat;
    host_forward(pr, ref_sdf, ref_feat);
    EXPECT_TRUE(test::all_close(got_sdf, ref_sdf, 5e-6, 2e-5)) << "sdf";
    EXPECT_TRUE(test::all_close(got_feat, ref_feat, 1e-5, 1e-5)) << "features";
    const RefGrads r = host_backward(pr, w, &v);
    const double scale = std::sqrt(static_cast<double>(N));
    EXPECT_TRUE(test::all_close(got_dparams, r.d_params, 2e-6 * scale, 2e-5)) << "d_params";
    EXPECT_TRUE(test::all_close(got_dpts, r.d_points, 3e-5, 1e-4)) << "d_points";
    EXPECT_TRUE(test::all_close(got_dplanes, r.d_planes, 2e-6 * scale, 2e-5)) << "d_planes";
    EXPECT_TRUE(test::all_close(got_dfeat, r.d_features, 2e-6, 2e-5)) << "d_features";

    // Scene by scene, each alone (B = 1) on buffers of its own; d_params accumulates over them.
    SdfDesc one = pr.d;
    one.plane.batch = 1;
    Tensor oparams = test::upload(ctx, pr.params);
    Tensor odparams = test::upload(ctx, std::vector<float>(np, 0.f));
    Tensor ows =
        ctx.tensor({i64(ops::sdf_backward_workspace_elements(ctx.device(), one, P, &tun))});
    const HostSdf h = host_of(pr);
    const float Bd = pr.d.plane.bound, step = 2.f * Bd / static_cast<float>(G - 1);
    for (int b = 0; b < B; ++b) {
        SCOPED_TRACE("scene " + std::to_string(b));
        const std::size_t q0 = static_cast<std::size_t>(b) * P;
        Tensor opl = test::upload(ctx, part(pr.planes, b * n, n));
        Tensor opts = test::upload(ctx, part(pr.points, 3 * q0, 3 * P));
        Tensor ods = test::upload(ctx, part(w, q0, P));
        Tensor odf = test::upload(ctx, part(v, q0 * Cf, static_cast<std::size_t>(P) * Cf));
        Tensor osdf = ctx.tensor({P}), ofeat = ctx.tensor({P, Cf}), ogrid = ctx.tensor({G, G, G});
        Tensor odpl = test::upload(ctx, std::vector<float>(n, 0.f)), odpts = ctx.tensor({P, 3});
        ops::sdf_forward(ctx, one, osdf, &ofeat, opts, opl, oparams, P, &tun);
        ops::sdf_grid(ctx, one, ogrid, opl, oparams, G, &tun);
        ops::sdf_backward(ctx, one, &odpts, &odpl, odparams, ows, ods, &odf, opts, opl, oparams, P,
                          &tun);
        EXPECT_TRUE(test::bit_identical(part(got_sdf, q0, P), test::download(ctx, osdf)));
        EXPECT_TRUE(test::bit_identical(part(got_feat, q0 * Cf, static_cast<std::size_t>(P) * Cf),
                                        test::download(ctx, ofeat)));
        EXPECT_TRUE(test::bit_identical(part(got_grid, b * g3, g3), test::download(ctx, ogrid)));
        EXPECT_TRUE(test::bit_identical(part(got_dpts, 3 * q0, 3 * P), test::download(ctx, odpts)));
        EXPECT_TRUE(test::bit_identical(part(got_dplanes, b * n, n), test::download(ctx, odpl)));
        EXPECT_TRUE(test::bit_identical(
            part(got_dfeat, q0 * Cf, static_cast<std::size_t>(P) * Cf),
            test::download(ctx, ops::sdf_backward_feature_gradient(one, ows, P))));
        // The scene's lattice against the host.
        HostSdf hb = h;
        hb.scene_offset = b * n;
        std::vector<double> ref(g3);
        for (std::size_t i = 0; i < g3; ++i) {
            const double pt[3] = {std::fma(static_cast<float>(i % G), step, -Bd),
                                  std::fma(static_cast<float>((i / G) % G), step, -Bd),
                                  std::fma(static_cast<float>(i / (G * G)), step, -Bd)};
            ref[i] = hb.forward(pt);
        }
        EXPECT_TRUE(test::all_close(part(got_grid, b * g3, g3), ref, 5e-6, 2e-5)) << "grid";
    }
    EXPECT_TRUE(
        test::all_close(got_dparams, to_double(test::download(ctx, odparams)), 2e-6 * scale, 2e-5))
        << "d_params batched vs accumulated over separate calls";
}

INSTANTIATE_TEST_SUITE_P(Shapes, SdfBatch,
                         ::testing::Values(Shape{301, 16, 9, TriplaneReduce::sum, 64, 2, 1.f},
                                           Shape{301, 3, 8, TriplaneReduce::concat, 24, 3, 1.5f},
                                           Shape{301, 16, 9, TriplaneReduce::sum, 256, 2, 1.f}),
                         [](const auto& pi) { return "B3_" + name_of(pi.param); });

// The batched backward against central differences of the batched host loss (scenes share the
// decoder, so d_params sums over them; d_planes and d_points are per scene).
TEST(SdfBatch, BackwardMatchesFiniteDifferences) {
    Context& ctx = test::context();
    const Problem pr = make_problem({13, 3, 8, TriplaneReduce::concat, 24, 3, 1.5f}, 1201, 3);
    const Device dev = upload(ctx, pr);
    const int Cf = ops::sdf_feature_width(pr.d);
    const std::vector<float> w = test::random_floats(pr.N(), 1202);
    const std::vector<float> v = test::random_floats(static_cast<std::size_t>(pr.N()) * Cf, 1203);
    const HostSdf h = host_of(pr);
    const std::vector<double> pts = to_double(pr.points);
    const double step = 1e-6, atol = 1e-5, rtol = 1e-4;
    const Grads g = device_backward(ctx, pr, dev, w, &v);
    const auto params_at = every(pr.params.size(), 5, 2);
    EXPECT_TRUE(test::all_close(pick(g.d_params, params_at),
                                finite_differences(h, pts, w, &v, 0, params_at, step), atol, rtol))
        << "d_params";
    const auto planes_at = every(pr.planes.size(), 4, 1);
    EXPECT_TRUE(test::all_close(pick(g.d_planes, planes_at),
                                finite_differences(h, pts, w, &v, 1, planes_at, step), atol, rtol))
        << "d_planes";
    const auto points_at = every(pts.size(), 1);
    EXPECT_TRUE(test::all_close(g.d_points, finite_differences(h, pts, w, &v, 2, points_at, step),
                                atol, rtol))
        << "d_points";
}

// Chunks that cross scene boundaries and several segments: the batched backward repeats bit for
// bit and still matches the host.
TEST(SdfBatch, RepeatsAreBitIdentical) {
    Context& ctx = test::context();
    const Problem pr = make_problem({1001, 16, 17, TriplaneReduce::sum, 64, 2, 1.f}, 1301, 3);
    const Device dev = upload(ctx, pr);
    const std::vector<float> w = test::random_floats(pr.N(), 1302);
    ops::SdfTunables tun = ops::sdf_default_tunables(ctx.device());
    tun.chunk = 700;
    tun.segments = 3;
    Tensor s1 = ctx.tensor({pr.N()}), s2 = ctx.tensor({pr.N()});
    ops::sdf_forward(ctx, pr.d, s1, nullptr, dev.points, dev.planes, dev.params, pr.P, &tun);
    ops::sdf_forward(ctx, pr.d, s2, nullptr, dev.points, dev.planes, dev.params, pr.P, &tun);
    EXPECT_TRUE(test::bit_identical(test::download(ctx, s1), test::download(ctx, s2)));
    const Grads a = device_backward(ctx, pr, dev, w, nullptr, &tun);
    const Grads b = device_backward(ctx, pr, dev, w, nullptr, &tun);
    EXPECT_TRUE(test::bit_identical(a.d_params, b.d_params));
    EXPECT_TRUE(test::bit_identical(a.d_points, b.d_points));
    EXPECT_TRUE(test::bit_identical(a.d_planes, b.d_planes));
    const RefGrads r = host_backward(pr, w, nullptr);
    const double scale = std::sqrt(static_cast<double>(pr.N()));
    EXPECT_TRUE(test::all_close(a.d_params, r.d_params, 2e-6 * scale, 2e-5));
    EXPECT_TRUE(test::all_close(a.d_planes, r.d_planes, 2e-6 * scale, 2e-5));
}

TEST(SdfBatch, RejectsTensorsSizedForOneScene) {
    Context& ctx = test::context();
    const Problem pr = make_problem({10, 3, 8, TriplaneReduce::sum, 64, 2, 1.f}, 1401, 1);
    const Device dev = upload(ctx, pr); // one scene's planes and points
    SdfDesc two = pr.d;
    two.plane.batch = 2;
    Tensor sdf = ctx.tensor({20}), pts = ctx.tensor({20, 3}), grid = ctx.tensor({2, 5, 5, 5});
    EXPECT_THROW(ops::sdf_forward(ctx, two, sdf, nullptr, pts, dev.planes, dev.params, 10),
                 InvalidArgument);
    EXPECT_THROW(ops::sdf_forward(ctx, two, sdf, nullptr, dev.points, dev.planes, dev.params, 10),
                 InvalidArgument);
    EXPECT_THROW(ops::sdf_grid(ctx, two, grid, dev.planes, dev.params, 5), InvalidArgument);
    two.plane.batch = 0;
    EXPECT_THROW(ops::sdf_forward(ctx, two, sdf, nullptr, pts, dev.planes, dev.params, 10),
                 InvalidArgument);
}

} // namespace
