// Self-check of kernels/softmax.cl: forward (with large-magnitude rows) and backward on 37 x 129
// against a double-precision host evaluation.
#include "examples/gcray/selfcheck.hpp"
#include "runtime/ops/softmax.hpp"

#include <cmath>
#include <vector>

namespace gcray::cli {
namespace {

SelfCheckResult check_softmax(Context& ctx) {
    const int R = 37, C = 129;
    const float scale = 0.25f;
    std::vector<float> x(R * C), dy(R * C);
    for (int i = 0; i < R * C; ++i) {
        // Every fifth row is offset by 1e4: without the max subtraction exp would overflow.
        const float offset = (i / C) % 5 == 0 ? 1e4f : 0.f;
        x[i] = offset + 8.f * std::sin(0.37f * static_cast<float>(i));
        dy[i] = std::cos(0.23f * static_cast<float>(i));
    }
    Tensor tx = ctx.tensor({R, C}), tdy = ctx.tensor({R, C}), y = ctx.tensor({R, C});
    Tensor dx = ctx.tensor({R, C});
    ctx.write(tx, x);
    ctx.write(tdy, dy);
    ops::softmax_forward(ctx, y, tx, R, C, scale);
    ops::softmax_backward(ctx, dx, tdy, y, R, C, scale);
    const auto got_y = ctx.read<float>(y), got_dx = ctx.read<float>(dx);
    SelfCheckResult r;
    for (int row = 0; row < R; ++row) {
        const int o = row * C;
        double m = -1e300, z = 0, dot = 0;
        for (int c = 0; c < C; ++c)
            m = std::fmax(m, double(scale) * x[o + c]);
        std::vector<double> p(C);
        for (int c = 0; c < C; ++c)
            z += p[c] = std::exp(double(scale) * x[o + c] - m);
        for (int c = 0; c < C; ++c) {
            p[c] /= z;
            dot += dy[o + c] * p[c];
        }
        for (int c = 0; c < C; ++c) {
            r.error = std::fmax(r.error, std::fabs(got_y[o + c] - p[c]));
            r.error =
                std::fmax(r.error, std::fabs(got_dx[o + c] - scale * p[c] * (dy[o + c] - dot)));
        }
    }
    r.tolerance = 1e-5;
    r.detail = "fwd+bwd 37x129, rows offset 1e4; max abs err";
    return r;
}

const bool registered = register_selfcheck({"softmax", check_softmax});

} // namespace
} // namespace gcray::cli
