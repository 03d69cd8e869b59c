// Self-check of kernels/adamw.cl: three AdamW steps (weight decay, device grad scale) on 1001
// parameters against a double-precision host optimiser.
#include "examples/gcray/selfcheck.hpp"
#include "runtime/ops/adamw.hpp"

#include <cmath>
#include <vector>

namespace gcray::cli {
namespace {

SelfCheckResult check_adamw(Context& ctx) {
    const int n = 1001;
    std::vector<float> p(n), zeros(n, 0.f);
    for (int i = 0; i < n; ++i)
        p[i] = std::sin(0.37f * static_cast<float>(i));
    Tensor tp = ctx.tensor({n}), tg = ctx.tensor({n}), tm = ctx.tensor({n}), tv = ctx.tensor({n});
    Tensor scale = ctx.tensor({1});
    ctx.write(tp, p);
    ctx.write(tm, zeros);
    ctx.write(tv, zeros);
    ctx.write(scale, std::vector<float>{0.5f});
    ops::AdamWConfig c;
    c.lr = 1e-2f;
    c.weight_decay = 0.1f;
    c.grad_scale = scale;
    std::vector<double> rp(p.begin(), p.end()), rm(n, 0.0), rv(n, 0.0);
    for (int step = 1; step <= 3; ++step) {
        std::vector<float> g(n);
        for (int i = 0; i < n; ++i)
            g[i] = std::cos(0.11f * static_cast<float>(i * step));
        ctx.write(tg, g);
        c.step = step;
        ops::adamw_step(ctx, tp, tg, tm, tv, c);
        const double bc1 = 1 - std::pow(double(c.beta1), step);
        const double bc2 = 1 - std::pow(double(c.beta2), step);
        for (int i = 0; i < n; ++i) {
            const double gs = 0.5 * g[i];
            rm[i] = c.beta1 * rm[i] + (1 - double(c.beta1)) * gs;
            rv[i] = c.beta2 * rv[i] + (1 - double(c.beta2)) * gs * gs;
            rp[i] -=
                c.lr * (rm[i] / bc1 / (std::sqrt(rv[i] / bc2) + c.eps) + c.weight_decay * rp[i]);
        }
    }
    const auto got = ctx.read<float>(tp);
    SelfCheckResult r;
    for (int i = 0; i < n; ++i)
        r.error = std::fmax(r.error, std::fabs(got[i] - rp[i]));
    r.tolerance = 1e-5;
    r.detail = "3 steps, wd 0.1, grad scale; n=1001";
    return r;
}

const bool registered = register_selfcheck({"adamw", check_adamw});

} // namespace
} // namespace gcray::cli
