// Self-check of kernels/triplane.cl: a concat forward and the backward (planes and points) on a
// small odd shape, against a double-precision host evaluation.
#include "examples/gcray/selfcheck.hpp"
#include "runtime/ops/triplane.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

namespace gcray::cli {
namespace {

constexpr int kC = 5, kR = 9, kP = 301;
constexpr int kAxes[3][2] = {{0, 1}, {0, 2}, {1, 2}}; // (a, b) of the xy, xz, yz planes

// Lower corner, fraction and du/da of one coordinate, in double.
void axis(double a, double bound, int& i0, double& f, double& du) {
    const double hi = kR - 1, u_raw = (a / bound + 1) / 2 * hi;
    const double u = std::clamp(u_raw, 0.0, hi);
    i0 = std::min(static_cast<int>(std::floor(u)), kR - 2);
    f = u - i0;
    du = (u_raw >= 0 && u_raw <= hi) ? hi / (2 * bound) : 0;
}

SelfCheckResult check_triplane(Context& ctx) {
    ops::TriplaneDesc d;
    d.channels = kC;
    d.resolution = kR;
    d.bound = 1.5f;
    d.reduce = ops::TriplaneReduce::concat;
    const int W = 3 * kC, n_planes = 3 * kR * kR * kC;
    std::vector<float> planes(n_planes), pts(3 * kP), df(kP * W);
    for (int i = 0; i < n_planes; ++i)
        planes[i] = std::sin(0.37f * static_cast<float>(i));
    for (int i = 0; i < 3 * kP; ++i) // a smooth spread over [-1.2 B, 1.2 B]: some points outside
        pts[i] = 1.8f * std::sin(1.13f * static_cast<float>(i) + 0.3f);
    for (int i = 0; i < kP * W; ++i)
        df[i] = std::cos(0.21f * static_cast<float>(i));
    Tensor tp = ctx.tensor({3, kR, kR, kC}), tx = ctx.tensor({kP, 3});
    Tensor tf = ctx.tensor({kP, W}), tdf = ctx.tensor({kP, W});
    Tensor tg = ctx.tensor({3, kR, kR, kC}), tgx = ctx.tensor({kP, 3});
    ctx.write(tp, planes);
    ctx.write(tx, pts);
    ctx.write(tdf, df);
    ctx.write(tg, std::vector<float>(n_planes, 0.f));
    ops::triplane_forward(ctx, d, tf, tx, tp, kP);
    Tensor ws = ctx.tensor(
        {static_cast<long>(ops::triplane_backward_workspace_elements(ctx.device(), d, kP))});
    ops::triplane_backward(ctx, d, &tgx, tg, ws, tdf, tx, tp, kP);
    const auto feats = ctx.read<float>(tf), grad = ctx.read<float>(tg), gx = ctx.read<float>(tgx);

    std::vector<double> ref_f(kP * W, 0.0), ref_g(n_planes, 0.0), ref_x(3 * kP, 0.0);
    for (int p = 0; p < kP; ++p)
        for (int k = 0; k < 3; ++k) {
            int ia, ib;
            double fa, fb, da, db;
            axis(pts[3 * p + kAxes[k][0]], d.bound, ia, fa, da);
            axis(pts[3 * p + kAxes[k][1]], d.bound, ib, fb, db);
            const int o = ((k * kR + ib) * kR + ia) * kC, RC = kR * kC;
            for (int c = 0; c < kC; ++c) {
                const double t00 = planes[o + c], t01 = planes[o + kC + c];
                const double t10 = planes[o + RC + c], t11 = planes[o + RC + kC + c];
                const double g = df[p * W + k * kC + c];
                ref_f[p * W + k * kC + c] =
                    (1 - fb) * ((1 - fa) * t00 + fa * t01) + fb * ((1 - fa) * t10 + fa * t11);
                ref_g[o + c] += (1 - fa) * (1 - fb) * g;
                ref_g[o + kC + c] += fa * (1 - fb) * g;
                ref_g[o + RC + c] += (1 - fa) * fb * g;
                ref_g[o + RC + kC + c] += fa * fb * g;
                ref_x[3 * p + kAxes[k][0]] += g * ((1 - fb) * (t01 - t00) + fb * (t11 - t10)) * da;
                ref_x[3 * p + kAxes[k][1]] += g * ((1 - fa) * (t10 - t00) + fa * (t11 - t01)) * db;
            }
        }
    // Errors relative to each output's largest reference magnitude (at least 1).
    auto rel = [](const std::vector<float>& got, const std::vector<double>& ref) {
        double scale = 1, err = 0;
        for (std::size_t i = 0; i < ref.size(); ++i) {
            scale = std::max(scale, std::fabs(ref[i]));
            err = std::max(err, std::isfinite(got[i]) ? std::fabs(got[i] - ref[i]) : 1e30);
        }
        return err / scale;
    };
    SelfCheckResult r;
    r.error = std::max({rel(feats, ref_f), rel(grad, ref_g), rel(gx, ref_x)});
    r.tolerance = 1e-4;
    r.detail = "concat fwd+bwd, C=5 R=9 P=301; err / max |ref|";
    return r;
}

const bool registered = register_selfcheck({"triplane", check_triplane});

} // namespace
} // namespace gcray::cli
