// Self-check of kernels/sdf.cl: the fused triplane + MLP decoder's forward, grid mode and
// backward (d_params, d_points) once on small odd shapes, against a double-precision host
// computation. Error: max |got - ref| / (1 + max |ref|) over all outputs.
#include "examples/gcray/selfcheck.hpp"
#include "runtime/ops/sdf.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

namespace gcray::cli {
namespace {

// A small decoder in double: forward of one point and its backward into params and the point.
struct HostDecoder {
    ops::SdfDesc d;
    std::vector<double> planes, params;

    void axis(double a, int* i, double* f, double* du) const {
        const double last = d.plane.resolution - 1;
        const double u = (a / d.plane.bound + 1) / 2 * last;
        const double uc = std::clamp(u, 0.0, last);
        *i = std::min(static_cast<int>(std::floor(uc)), d.plane.resolution - 2);
        *f = uc - *i;
        *du = (u >= 0 && u <= last) ? last / (2 * d.plane.bound) : 0;
    }

    // Returns s; when ds != 0 accumulates d_params and writes d_point.
    double run(const double* pt, double ds, std::vector<double>* d_params, double* d_point) const {
        const int C = d.plane.channels, R = d.plane.resolution, H = d.hidden;
        static const int axes[3][2] = {{0, 1}, {0, 2}, {1, 2}};
        int ia[3], ib[3];
        double fa[3], fb[3], sa[3], sb[3];
        std::vector<double> feat(C, 0.0);
        for (int k = 0; k < 3; ++k) {
            axis(pt[axes[k][0]], &ia[k], &fa[k], &sa[k]);
            axis(pt[axes[k][1]], &ib[k], &fb[k], &sb[k]);
            const std::size_t o = ((static_cast<std::size_t>(k) * R + ib[k]) * R + ia[k]) * C;
            for (int c = 0; c < C; ++c)
                feat[c] += (1 - fa[k]) * (1 - fb[k]) * planes[o + c] +
                           fa[k] * (1 - fb[k]) * planes[o + C + c] +
                           (1 - fa[k]) * fb[k] * planes[o + R * C + c] +
                           fa[k] * fb[k] * planes[o + R * C + C + c];
        }
        const auto layout = ops::sdf_param_layout(d);
        std::vector<std::vector<double>> acts{feat}, zs;
        for (int l = 0; l < d.layers; ++l) {
            std::vector<double> z(H), a(H);
            for (int j = 0; j < H; ++j) {
                double s = params[layout[l].bias + j];
                for (int k = 0; k < layout[l].in; ++k)
                    s +=
                        acts[l][k] * params[layout[l].weight + static_cast<std::size_t>(k) * H + j];
                z[j] = s;
                a[j] = std::max(s, 0.0) + std::log1p(std::exp(-d.beta * std::fabs(s))) / d.beta;
            }
            zs.push_back(z);
            acts.push_back(a);
        }
        const auto& out = layout[d.layers];
        double s = params[out.bias];
        for (int j = 0; j < H; ++j)
            s += acts[d.layers][j] * params[out.weight + j];
        if (!d_params)
            return s;
        std::vector<double> da(H);
        for (int j = 0; j < H; ++j) {
            (*d_params)[out.weight + j] += acts[d.layers][j] * ds;
            da[j] = params[out.weight + j] * ds;
        }
        (*d_params)[out.bias] += ds;
        for (int l = d.layers - 1; l >= 0; --l) {
            std::vector<double> prev(layout[l].in, 0.0);
            for (int j = 0; j < H; ++j) {
                const double dz = da[j] / (1 + std::exp(-d.beta * zs[l][j]));
                (*d_params)[layout[l].bias + j] += dz;
                for (int k = 0; k < layout[l].in; ++k) {
                    const std::size_t w = layout[l].weight + static_cast<std::size_t>(k) * H + j;
                    (*d_params)[w] += acts[l][k] * dz;
                    prev[k] += params[w] * dz;
                }
            }
            da = prev;
        }
        d_point[0] = d_point[1] = d_point[2] = 0;
        for (int k = 0; k < 3; ++k) {
            const std::size_t o = ((static_cast<std::size_t>(k) * R + ib[k]) * R + ia[k]) * C;
            double ga = 0, gb = 0;
            for (int c = 0; c < C; ++c) {
                const double t00 = planes[o + c], t01 = planes[o + C + c];
                const double t10 = planes[o + R * C + c], t11 = planes[o + R * C + C + c];
                ga += da[c] * ((1 - fb[k]) * (t01 - t00) + fb[k] * (t11 - t10));
                gb += da[c] * ((1 - fa[k]) * (t10 - t00) + fa[k] * (t11 - t01));
            }
            d_point[axes[k][0]] += ga * sa[k];
            d_point[axes[k][1]] += gb * sb[k];
        }
        return s;
    }
};

double max_abs(const std::vector<double>& v) {
    double m = 0;
    for (double x : v)
        m = std::max(m, std::fabs(x));
    return m;
}

double normalised_error(const std::vector<float>& got, const std::vector<double>& ref) {
    double e = 0;
    for (std::size_t i = 0; i < ref.size(); ++i)
        e = std::max(e, std::fabs(got[i] - ref[i]));
    return e / (1 + max_abs(ref));
}

std::vector<float> wave(std::size_t n, double f, double amp) {
    std::vector<float> v(n);
    for (std::size_t i = 0; i < n; ++i)
        v[i] = static_cast<float>(amp * std::sin(f * static_cast<double>(i) + 0.3));
    return v;
}

SelfCheckResult check_sdf(Context& ctx) {
    ops::SdfDesc d;
    d.plane.channels = 8;
    d.plane.resolution = 17;
    d.hidden = 64;
    d.layers = 2;
    const int P = 257, G = 9, C = d.plane.channels, R = d.plane.resolution;
    const std::size_t n_params = ops::sdf_param_count(d);
    const std::vector<float> planes = wave(3 * static_cast<std::size_t>(R) * R * C, 0.37, 1.0);
    const std::vector<float> params = wave(n_params, 0.71, 0.25);
    const std::vector<float> points = wave(3 * static_cast<std::size_t>(P), 1.13, 1.1);
    const std::vector<float> d_sdf = wave(P, 0.53, 1.0);
    Tensor t_planes = ctx.tensor({3, R, R, C}),
           t_params = ctx.tensor({static_cast<long>(n_params)});
    Tensor t_points = ctx.tensor({P, 3}), t_sdf = ctx.tensor({P}), t_dsdf = ctx.tensor({P});
    Tensor t_grid = ctx.tensor({G, G, G}), t_dparams = ctx.tensor({static_cast<long>(n_params)});
    Tensor t_dpoints = ctx.tensor({P, 3});
    ctx.write(t_planes, planes);
    ctx.write(t_params, params);
    ctx.write(t_points, points);
    ctx.write(t_dsdf, d_sdf);
    ctx.write(t_dparams, std::vector<float>(n_params, 0.f));

    ops::sdf_forward(ctx, d, t_sdf, nullptr, t_points, t_planes, t_params, P);
    ops::sdf_grid(ctx, d, t_grid, t_planes, t_params, G);
    Tensor ws =
        ctx.tensor({static_cast<long>(ops::sdf_backward_workspace_elements(ctx.device(), d, P))});
    ops::sdf_backward(ctx, d, &t_dpoints, nullptr, t_dparams, ws, t_dsdf, nullptr, t_points,
                      t_planes, t_params, P);

    const HostDecoder host{d, {planes.begin(), planes.end()}, {params.begin(), params.end()}};
    std::vector<double> ref_sdf(P), ref_grid(static_cast<std::size_t>(G) * G * G);
    std::vector<double> ref_dparams(n_params, 0.0), ref_dpoints(3 * static_cast<std::size_t>(P));
    for (int p = 0; p < P; ++p) {
        const double pt[3] = {points[3 * p], points[3 * p + 1], points[3 * p + 2]};
        ref_sdf[p] = host.run(pt, d_sdf[p], &ref_dparams, &ref_dpoints[3 * p]);
    }
    const float B = d.plane.bound, step = 2.f * B / static_cast<float>(G - 1);
    for (std::size_t i = 0; i < ref_grid.size(); ++i) {
        const double pt[3] = {std::fma(static_cast<float>(i % G), step, -B),
                              std::fma(static_cast<float>((i / G) % G), step, -B),
                              std::fma(static_cast<float>(i / (G * G)), step, -B)};
        ref_grid[i] = host.run(pt, 0, nullptr, nullptr);
    }
    SelfCheckResult r;
    r.error = std::max({normalised_error(ctx.read<float>(t_sdf), ref_sdf),
                        normalised_error(ctx.read<float>(t_grid), ref_grid),
                        normalised_error(ctx.read<float>(t_dparams), ref_dparams),
                        normalised_error(ctx.read<float>(t_dpoints), ref_dpoints)});
    r.tolerance = 3e-5;
    r.detail = "fwd, grid 9^3, bwd; P=257 C=8 R=17 H=64 L=2";
    return r;
}

const bool registered = register_selfcheck({"sdf", check_sdf});

} // namespace
} // namespace gcray::cli
