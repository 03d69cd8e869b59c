// Self-check of kernels/layernorm.cl: forward and backward on 37 x 129 against a double-precision
// host evaluation (error normalised by the largest reference magnitude of each output).
#include "examples/gcray/selfcheck.hpp"
#include "runtime/ops/layernorm.hpp"

#include <cmath>
#include <vector>

namespace gcray::cli {
namespace {

double max_rel_error(const std::vector<float>& got, const std::vector<double>& ref) {
    double err = 0, scale = 1e-30;
    for (std::size_t i = 0; i < ref.size(); ++i) {
        err = std::fmax(err, std::fabs(got[i] - ref[i]));
        scale = std::fmax(scale, std::fabs(ref[i]));
    }
    return err / scale;
}

SelfCheckResult check_layernorm(Context& ctx) {
    const int R = 37, C = 129;
    const double eps = 1e-5;
    std::vector<float> x(R * C), dy(R * C), gamma(C), beta(C);
    for (int i = 0; i < R * C; ++i) {
        x[i] = 2.f * std::sin(0.37f * static_cast<float>(i)) + 0.1f * static_cast<float>(i % 7);
        dy[i] = std::cos(0.23f * static_cast<float>(i));
    }
    for (int c = 0; c < C; ++c) {
        gamma[c] = 1.f + 0.5f * std::sin(0.1f * static_cast<float>(c));
        beta[c] = 0.3f * std::cos(0.2f * static_cast<float>(c));
    }
    Tensor tx = ctx.tensor({R, C}), tdy = ctx.tensor({R, C}), tg = ctx.tensor({C});
    Tensor tb = ctx.tensor({C}), out = ctx.tensor({R, C}), mean = ctx.tensor({R});
    Tensor rstd = ctx.tensor({R}), dx = ctx.tensor({R, C}), dg = ctx.tensor({C});
    Tensor db = ctx.tensor({C});
    Tensor ws = ctx.tensor(
        {static_cast<std::int64_t>(ops::layernorm_backward_workspace(ctx.device(), R, C))});
    ctx.write(tx, x);
    ctx.write(tdy, dy);
    ctx.write(tg, gamma);
    ctx.write(tb, beta);
    ctx.write(dg, std::vector<float>(C, 0.f));
    ctx.write(db, std::vector<float>(C, 0.f));
    ops::layernorm_forward(ctx, out, mean, rstd, tx, tg, tb, R, C, static_cast<float>(eps));
    ops::layernorm_backward(ctx, dx, dg, db, ws, tdy, tx, mean, rstd, tg, R, C);

    std::vector<double> ref_out(R * C), ref_dx(R * C), ref_dg(C, 0.0), ref_db(C, 0.0);
    for (int r = 0; r < R; ++r) {
        const int o = r * C;
        double mu = 0, var = 0, mg = 0, mgx = 0;
        for (int c = 0; c < C; ++c)
            mu += x[o + c];
        mu /= C;
        for (int c = 0; c < C; ++c)
            var += (x[o + c] - mu) * (x[o + c] - mu);
        const double rs = 1 / std::sqrt(var / C + eps);
        for (int c = 0; c < C; ++c) {
            const double xhat = (x[o + c] - mu) * rs;
            ref_out[o + c] = xhat * gamma[c] + beta[c];
            mg += dy[o + c] * gamma[c] / C;
            mgx += dy[o + c] * gamma[c] * xhat / C;
            ref_dg[c] += dy[o + c] * xhat;
            ref_db[c] += dy[o + c];
        }
        for (int c = 0; c < C; ++c)
            ref_dx[o + c] = rs * (dy[o + c] * gamma[c] - mg - (x[o + c] - mu) * rs * mgx);
    }
    SelfCheckResult r;
    r.error = std::fmax(std::fmax(max_rel_error(ctx.read<float>(out), ref_out),
                                  max_rel_error(ctx.read<float>(dx), ref_dx)),
                        std::fmax(max_rel_error(ctx.read<float>(dg), ref_dg),
                                  max_rel_error(ctx.read<float>(db), ref_db)));
    r.tolerance = 1e-5;
    r.detail = "fwd+bwd 37x129; max err / max |ref|";
    return r;
}

const bool registered = register_selfcheck({"layernorm", check_layernorm});

} // namespace
} // namespace gcray::cli
