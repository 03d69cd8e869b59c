// Self-check of kernels/loss.cl: the masked mean |x| of 10007 values (a {0, 1} mask) into a device
// scalar and its backward, and |x| with its sign backward, against double-precision host sums
// (max error relative to the mean's magnitude); and the eikonal loss of F = |x|^2 - 1/4 sampled at
// the central-difference points of 1001 points, with its backward (errors relative to the loss
// and to the gradient's scale alpha d_out / (n h)).
#include "examples/gcray/selfcheck.hpp"
#include "runtime/ops/loss.hpp"

#include <cmath>
#include <vector>

namespace gcray::cli {
namespace {

SelfCheckResult check_loss(Context& ctx) {
    const int n = 10007;
    std::vector<float> x(n), w(n);
    for (int i = 0; i < n; ++i) {
        x[i] = std::sin(0.37f * static_cast<float>(i)) + 0.1f;
        w[i] = (i % 3 == 0) ? 0.f : 1.f;
    }
    Tensor tx = ctx.tensor({n}), tw = ctx.tensor({n}), out = ctx.tensor({1});
    Tensor wsum = ctx.tensor({1}), d = ctx.tensor({1}), dx = ctx.tensor({n});
    Tensor ta = ctx.tensor({n}), tda = ctx.tensor({n});
    Tensor ws = ctx.tensor(
        {static_cast<std::int64_t>(ops::masked_abs_mean_workspace_elements(ctx.device()))});
    ctx.write(tx, x);
    ctx.write(tw, w);
    ctx.write(d, std::vector<float>{2.f});
    ops::masked_abs_mean(ctx, out, wsum, ws, tx, tw);
    ops::masked_abs_mean_backward(ctx, dx, d, tx, tw, wsum);
    ops::abs_forward(ctx, ta, tx);
    ops::abs_backward(ctx, tda, tx, tx); // d_out = x: gives |x|
    double num = 0, den = 0;
    for (int i = 0; i < n; ++i) {
        num += std::fabs(x[i]) * w[i];
        den += w[i];
    }
    const double mean = num / den;
    SelfCheckResult r;
    r.error = std::fabs(ctx.read<float>(out)[0] - mean) / mean;
    r.error = std::fmax(r.error, std::fabs(ctx.read<float>(wsum)[0] - den) / den);
    const auto g = ctx.read<float>(dx), a = ctx.read<float>(ta), da = ctx.read<float>(tda);
    for (int i = 0; i < n; ++i) {
        const double s = x[i] > 0 ? 1.0 : x[i] < 0 ? -1.0 : 0.0;
        r.error = std::fmax(r.error, std::fabs(g[i] - 2.0 * w[i] * s / den) * den);
        r.error = std::fmax(r.error, std::fabs(a[i] - std::fabs(x[i])));
        r.error = std::fmax(r.error, std::fabs(da[i] - std::fabs(x[i])));
    }
    r.tolerance = 1e-5;
    r.detail = "masked mean |x| fwd/bwd, abs; n=10007; rel err";
    return r;
}

SelfCheckResult check_eikonal(Context& ctx) {
    const int n = 1001;
    const float h = 0.01f, d_loss = 2.f;
    std::vector<float> x(3 * n);
    for (int i = 0; i < 3 * n; ++i)
        x[static_cast<std::size_t>(i)] = 0.8f * std::sin(0.61f * static_cast<float>(i) + 0.2f);
    Tensor tx = ctx.tensor({n, 3}), p6 = ctx.tensor({n, 6, 3}), s6 = ctx.tensor({n, 6});
    Tensor out = ctx.tensor({1}), d = ctx.tensor({1}), ds = ctx.tensor({n, 6});
    Tensor ws =
        ctx.tensor({static_cast<std::int64_t>(ops::eikonal_loss_workspace_elements(ctx.device()))});
    ctx.write(tx, x);
    ctx.write(d, std::vector<float>{d_loss});
    ops::eikonal_points(ctx, p6, tx, h);
    const auto pts = ctx.read<float>(p6);
    SelfCheckResult r;
    std::vector<float> s(6 * static_cast<std::size_t>(n));
    for (std::size_t e = 0; e < s.size(); ++e) { // sample e = (i, 2k + side)
        double f = -0.25;
        for (std::size_t j = 0; j < 3; ++j) {
            const std::size_t k = (e % 6) / 2;
            const double step = j == k ? (e % 2 ? -h : h) : 0.0;
            const double ref = x[(e / 6) * 3 + j] + step;
            r.error = std::fmax(r.error, std::fabs(pts[3 * e + j] - ref));
            f += static_cast<double>(pts[3 * e + j]) * pts[3 * e + j];
        }
        s[e] = static_cast<float>(f);
    }
    ctx.write(s6, s);
    ops::eikonal_loss(ctx, out, ws, s6, h);
    ops::eikonal_loss_backward(ctx, ds, d, s6, h);
    const auto g = ctx.read<float>(ds);
    double loss = 0, grad_err = 0;
    for (std::size_t i = 0; i < static_cast<std::size_t>(n); ++i) {
        double gk[3], len = 0;
        for (std::size_t k = 0; k < 3; ++k) {
            gk[k] = (static_cast<double>(s[6 * i + 2 * k]) - s[6 * i + 2 * k + 1]) / (2.0 * h);
            len += gk[k] * gk[k];
        }
        len = std::sqrt(len);
        loss += (len - 1) * (len - 1);
        for (std::size_t k = 0; k < 3; ++k) {
            const double ref = 2.0 * d_loss / n * (len - 1) * gk[k] / len / (2.0 * h);
            grad_err = std::fmax(grad_err, std::fabs(g[6 * i + 2 * k] - ref));
            grad_err = std::fmax(grad_err, std::fabs(g[6 * i + 2 * k + 1] + ref));
        }
    }
    loss /= n;
    r.error = std::fmax(r.error, std::fabs(ctx.read<float>(out)[0] - loss) / loss);
    r.error = std::fmax(r.error, grad_err * n * h / d_loss); // the scale d_loss / (n h)
    r.tolerance = 1e-5;
    r.detail = "eikonal points, loss fwd/bwd; n=1001; rel err";
    return r;
}

const bool registered = register_selfcheck({"loss", check_loss});
const bool registered_eikonal = register_selfcheck({"eikonal", check_eikonal});

} // namespace
} // namespace gcray::cli
