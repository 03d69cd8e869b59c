// Self-check of kernels/rows.cl: gather of 37 rows of a 3-row table (one index out of range),
// its scatter-add backward, per-row scaling of 9 x 129 with its backward, and axpby_rows, against
// double-precision host sums (max abs error).
#include "examples/gcray/selfcheck.hpp"
#include "runtime/ops/rows.hpp"

#include <cmath>
#include <vector>

namespace gcray::cli {
namespace {

SelfCheckResult check_rows(Context& ctx) {
    SelfCheckResult r;
    auto err = [&r](float got, double ref) { r.error = std::fmax(r.error, std::fabs(got - ref)); };
    const int n = 37, trows = 3, C = 5;
    std::vector<float> table(trows * C), g(n * C);
    std::vector<int> idx(n);
    for (int i = 0; i < trows * C; ++i)
        table[static_cast<std::size_t>(i)] = std::sin(0.7f * static_cast<float>(i));
    for (int i = 0; i < n * C; ++i)
        g[static_cast<std::size_t>(i)] = std::cos(0.3f * static_cast<float>(i));
    for (int i = 0; i < n; ++i)
        idx[static_cast<std::size_t>(i)] =
            i == 5 ? trows : (i * 7) % trows; // index 5: out of range
    Tensor tt = ctx.tensor({trows, C}), tg = ctx.tensor({n, C}), out = ctx.tensor({n, C});
    Tensor ti = ctx.tensor({n}, DType::i32), dt = ctx.tensor({trows, C});
    ctx.write(tt, table);
    ctx.write(tg, g);
    ctx.write(ti, idx);
    ctx.write(dt, std::vector<float>(trows * C, 1.f));
    ops::gather_rows(ctx, out, ti, tt, n, trows, C);
    ops::scatter_add_rows(ctx, dt, tg, ti, n, trows, C);
    const auto got = ctx.read<float>(out), got_dt = ctx.read<float>(dt);
    std::vector<double> ref_dt(static_cast<std::size_t>(trows * C), 1.0);
    for (int i = 0; i < n; ++i)
        for (int c = 0; c < C; ++c) {
            const int row = idx[static_cast<std::size_t>(i)];
            const bool ok = row >= 0 && row < trows;
            err(got[static_cast<std::size_t>(i * C + c)],
                ok ? table[static_cast<std::size_t>(row * C + c)] : 0.0);
            if (ok)
                ref_dt[static_cast<std::size_t>(row * C + c)] +=
                    g[static_cast<std::size_t>(i * C + c)];
        }
    for (int i = 0; i < trows * C; ++i)
        err(got_dt[static_cast<std::size_t>(i)], ref_dt[static_cast<std::size_t>(i)]);

    const int R = 9, W = 129;
    std::vector<float> x(R * W), y(R * W), d(R * W), s(R), b(R);
    for (int i = 0; i < R * W; ++i) {
        x[static_cast<std::size_t>(i)] = std::sin(0.11f * static_cast<float>(i));
        y[static_cast<std::size_t>(i)] = std::cos(0.05f * static_cast<float>(i));
        d[static_cast<std::size_t>(i)] = std::sin(0.23f * static_cast<float>(i) + 1.f);
    }
    for (int i = 0; i < R; ++i) {
        s[static_cast<std::size_t>(i)] = 0.1f * static_cast<float>(i + 1);
        b[static_cast<std::size_t>(i)] = 1.f - 0.05f * static_cast<float>(i);
    }
    Tensor tx = ctx.tensor({R, W}), ty = ctx.tensor({R, W}), td = ctx.tensor({R, W});
    Tensor ts = ctx.tensor({R}), tb = ctx.tensor({R}), sc = ctx.tensor({R, W});
    Tensor dx = ctx.tensor({R, W}), ds = ctx.tensor({R}), nz = ctx.tensor({R, W});
    ctx.write(tx, x);
    ctx.write(ty, y);
    ctx.write(td, d);
    ctx.write(ts, s);
    ctx.write(tb, b);
    ops::scale_rows(ctx, sc, tx, ts, R, W);
    ops::scale_rows_backward(ctx, dx, ds, td, tx, ts, R, W);
    ops::axpby_rows(ctx, nz, ts, tx, tb, ty, R, W);
    const auto gsc = ctx.read<float>(sc), gdx = ctx.read<float>(dx), gds = ctx.read<float>(ds);
    const auto gnz = ctx.read<float>(nz);
    for (int row = 0; row < R; ++row) {
        double sum = 0;
        for (int c = 0; c < W; ++c) {
            const auto i = static_cast<std::size_t>(row * W + c);
            const double sr = s[static_cast<std::size_t>(row)],
                         br = b[static_cast<std::size_t>(row)];
            err(gsc[i], sr * x[i]);
            err(gdx[i], sr * d[i]);
            err(gnz[i], sr * x[i] + br * y[i]);
            sum += static_cast<double>(d[i]) * x[i];
        }
        err(gds[static_cast<std::size_t>(row)], sum);
    }
    r.tolerance = 1e-5;
    r.detail = "gather/scatter-add, scale_rows fwd/bwd, axpby_rows";
    return r;
}

const bool registered = register_selfcheck({"rows", check_rows});

} // namespace
} // namespace gcray::cli
