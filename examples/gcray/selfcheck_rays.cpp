// Self-check of kernels/rays.cl: endpoints, their backward and the reverse-step fix-up of 101
// rays against double-precision host formulas (max abs error).
#include "examples/gcray/selfcheck.hpp"
#include "runtime/ops/rays.hpp"

#include <cmath>
#include <vector>

namespace gcray::cli {
namespace {

SelfCheckResult check_rays(Context& ctx) {
    const int n = 101;
    std::vector<float> rays(static_cast<std::size_t>(n) * 7), g(static_cast<std::size_t>(n) * 3);
    for (std::size_t i = 0; i < rays.size(); ++i)
        rays[i] = std::sin(0.61f * static_cast<float>(i) + 0.3f);
    for (std::size_t i = 0; i < g.size(); ++i)
        g[i] = std::cos(0.43f * static_cast<float>(i));
    Tensor tr = ctx.tensor({n, 7}), tg = ctx.tensor({n, 3}), te = ctx.tensor({n, 3});
    Tensor td = ctx.tensor({n, 7}), tf = ctx.tensor({n, 7});
    ctx.write(tr, rays);
    ctx.write(tg, g);
    ops::ray_endpoints(ctx, te, tr, n);
    ops::ray_endpoints_backward(ctx, td, tg, tr, n);
    ops::ray_fixup(ctx, tf, tr, n);
    const auto e = ctx.read<float>(te), d = ctx.read<float>(td), f = ctx.read<float>(tf);
    SelfCheckResult r;
    auto err = [&r](float got, double ref) { r.error = std::fmax(r.error, std::fabs(got - ref)); };
    for (int i = 0; i < n; ++i) {
        const float* q = &rays[static_cast<std::size_t>(i) * 7];
        const float* gi = &g[static_cast<std::size_t>(i) * 3];
        const double v[3] = {q[0], q[1], q[2]}, m[3] = {q[3], q[4], q[5]}, dd = q[6];
        const double cr[3] = {v[1] * m[2] - v[2] * m[1], v[2] * m[0] - v[0] * m[2],
                              v[0] * m[1] - v[1] * m[0]};
        const double len = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
        const double u[3] = {v[0] / len, v[1] / len, v[2] / len};
        const double mu = u[0] * m[0] + u[1] * m[1] + u[2] * m[2];
        const double gv = gi[0] * v[0] + gi[1] * v[1] + gi[2] * v[2];
        const double mg[3] = {m[1] * gi[2] - m[2] * gi[1], m[2] * gi[0] - m[0] * gi[2],
                              m[0] * gi[1] - m[1] * gi[0]};
        const double gx[3] = {gi[1] * v[2] - gi[2] * v[1], gi[2] * v[0] - gi[0] * v[2],
                              gi[0] * v[1] - gi[1] * v[0]};
        for (int k = 0; k < 3; ++k) {
            err(e[static_cast<std::size_t>(i) * 3 + k], cr[k] + dd * v[k]);
            err(d[static_cast<std::size_t>(i) * 7 + k], mg[k] + dd * gi[k]);
            err(d[static_cast<std::size_t>(i) * 7 + 3 + k], gx[k]);
            err(f[static_cast<std::size_t>(i) * 7 + k], u[k]);
            err(f[static_cast<std::size_t>(i) * 7 + 3 + k], m[k] - mu * u[k]);
        }
        err(d[static_cast<std::size_t>(i) * 7 + 6], gv);
        err(f[static_cast<std::size_t>(i) * 7 + 6], dd);
    }
    r.tolerance = 1e-5;
    r.detail = "endpoints fwd/bwd, fix-up; n=101; max abs err";
    return r;
}

const bool registered = register_selfcheck({"rays", check_rays});

} // namespace
} // namespace gcray::cli
