// Self-check of kernels/loss.cl: the masked mean |x| of 10007 values (a {0, 1} mask) into a device
// scalar and its backward, and |x| with its sign backward, against double-precision host sums
// (max error relative to the mean's magnitude).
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

const bool registered = register_selfcheck({"loss", check_loss});

} // namespace
} // namespace gcray::cli
