// Self-check of kernels/activation.cl: GELU, SiLU and softplus (beta 2), forward and backward on
// 1001 points in [-8, 8] against a double-precision host evaluation.
#include "examples/gcray/selfcheck.hpp"
#include "runtime/ops/activation.hpp"

#include <cmath>
#include <vector>

namespace gcray::cli {
namespace {

SelfCheckResult check_activation(Context& ctx) {
    const int n = 1001;
    const double beta = 2.0, k0 = 0.79788456080286535588, k1 = 0.044715;
    std::vector<float> x(n), dy(n);
    for (int i = 0; i < n; ++i) {
        x[i] = -8.f + 16.f * static_cast<float>(i) / (n - 1);
        dy[i] = std::cos(0.3f * static_cast<float>(i));
    }
    Tensor tx = ctx.tensor({n}), tdy = ctx.tensor({n}), out = ctx.tensor({n}), dx = ctx.tensor({n});
    ctx.write(tx, x);
    ctx.write(tdy, dy);
    SelfCheckResult r;
    for (const ops::Activation a :
         {ops::Activation::gelu, ops::Activation::silu, ops::Activation::softplus}) {
        ops::activation_forward(ctx, a, out, tx, n, static_cast<float>(beta));
        ops::activation_backward(ctx, a, dx, tdy, tx, n, static_cast<float>(beta));
        const auto y = ctx.read<float>(out), g = ctx.read<float>(dx);
        for (int i = 0; i < n; ++i) {
            const double v = x[i];
            double f = 0, df = 0;
            if (a == ops::Activation::gelu) {
                const double t = std::tanh(k0 * (v + k1 * v * v * v));
                f = 0.5 * v * (1 + t);
                df = 0.5 * (1 + t) + 0.5 * v * (1 - t * t) * k0 * (1 + 3 * k1 * v * v);
            } else if (a == ops::Activation::silu) {
                const double s = 1 / (1 + std::exp(-v));
                f = v * s;
                df = s * (1 + v * (1 - s));
            } else {
                f = std::log1p(std::exp(beta * v)) / beta;
                df = 1 / (1 + std::exp(-beta * v));
            }
            r.error = std::fmax(r.error, std::fabs(y[i] - f) / (1 + std::fabs(f)));
            r.error = std::fmax(r.error, std::fabs(g[i] - dy[i] * df));
        }
    }
    r.tolerance = 1e-5;
    r.detail = "gelu, silu, softplus fwd+bwd; n=1001";
    return r;
}

const bool registered = register_selfcheck({"activation", check_activation});

} // namespace
} // namespace gcray::cli
