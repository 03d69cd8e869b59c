// Self-check of kernels/layout.cl: patchify of 2 images 24x40x3 in 8x8 patches and back (exact),
// and the bilinear resampling 5 -> 13 of 3 planes with 4 channels and its adjoint, against
// double-precision host formulas (max abs error).
#include "examples/gcray/selfcheck.hpp"
#include "runtime/ops/layout.hpp"

#include <cmath>
#include <vector>

namespace gcray::cli {
namespace {

SelfCheckResult check_layout(Context& ctx) {
    SelfCheckResult r;
    const ops::PatchDesc pd{2, 24, 40, 3, 8};
    const int pn = 2 * 24 * 40 * 3;
    std::vector<float> img(pn);
    for (int i = 0; i < pn; ++i)
        img[static_cast<std::size_t>(i)] = std::sin(0.13f * static_cast<float>(i));
    Tensor ti = ctx.tensor({pn}), tt = ctx.tensor({pn}), tb = ctx.tensor({pn});
    ctx.write(ti, img);
    ops::patchify(ctx, pd, tt, ti);
    ops::unpatchify(ctx, pd, tb, tt);
    const auto tok = ctx.read<float>(tt), back = ctx.read<float>(tb);
    for (int n = 0; n < 2; ++n)
        for (int y = 0; y < 24; ++y)
            for (int x = 0; x < 40; ++x)
                for (int c = 0; c < 3; ++c) {
                    const int t = (n * 3 + y / 8) * 5 + x / 8, k = ((y % 8) * 8 + x % 8) * 3 + c;
                    const int i = ((n * 24 + y) * 40 + x) * 3 + c;
                    r.error =
                        std::fmax(r.error, std::fabs(tok[static_cast<std::size_t>(t * 192 + k)] -
                                                     img[static_cast<std::size_t>(i)]));
                    r.error = std::fmax(r.error, std::fabs(back[static_cast<std::size_t>(i)] -
                                                           img[static_cast<std::size_t>(i)]));
                }

    const int Rs = 5, Rd = 13, C = 4, sn = 3 * Rs * Rs * C, dn = 3 * Rd * Rd * C;
    const ops::PlaneResampleDesc rd{1, Rs, Rd, C};
    std::vector<float> src(sn), g(dn);
    for (int i = 0; i < sn; ++i)
        src[static_cast<std::size_t>(i)] = std::cos(0.29f * static_cast<float>(i));
    for (int i = 0; i < dn; ++i)
        g[static_cast<std::size_t>(i)] = std::sin(0.17f * static_cast<float>(i));
    Tensor ts = ctx.tensor({sn}), td = ctx.tensor({dn}), tg = ctx.tensor({dn}),
           tds = ctx.tensor({sn});
    ctx.write(ts, src);
    ctx.write(tg, g);
    ops::plane_resample(ctx, rd, td, ts);
    ops::plane_resample_adjoint(ctx, rd, tds, tg);
    const auto dst = ctx.read<float>(td), ds = ctx.read<float>(tds);
    std::vector<double> ref_ds(static_cast<std::size_t>(sn), 0.0);
    auto axis = [&](int j, int* i0, double* f) {
        const double u = static_cast<double>(j) * (Rs - 1) / (Rd - 1);
        *i0 = std::min(static_cast<int>(u), Rs - 2);
        *f = u - *i0;
    };
    for (int k = 0; k < 3; ++k)
        for (int row = 0; row < Rd; ++row)
            for (int col = 0; col < Rd; ++col) {
                int iy, ix;
                double fy, fx;
                axis(row, &iy, &fy);
                axis(col, &ix, &fx);
                const double w[4] = {(1 - fy) * (1 - fx), (1 - fy) * fx, fy * (1 - fx), fy * fx};
                const int at[4] = {(k * Rs + iy) * Rs + ix, (k * Rs + iy) * Rs + ix + 1,
                                   (k * Rs + iy + 1) * Rs + ix, (k * Rs + iy + 1) * Rs + ix + 1};
                for (int c = 0; c < C; ++c) {
                    const int o = ((k * Rd + row) * Rd + col) * C + c;
                    double v = 0;
                    for (int e = 0; e < 4; ++e) {
                        v += w[e] * src[static_cast<std::size_t>(at[e] * C + c)];
                        ref_ds[static_cast<std::size_t>(at[e] * C + c)] +=
                            w[e] * g[static_cast<std::size_t>(o)];
                    }
                    r.error = std::fmax(r.error, std::fabs(dst[static_cast<std::size_t>(o)] - v));
                }
            }
    for (int i = 0; i < sn; ++i)
        r.error = std::fmax(r.error, std::fabs(ds[static_cast<std::size_t>(i)] -
                                               ref_ds[static_cast<std::size_t>(i)]));
    r.tolerance = 1e-5;
    r.detail = "patchify/unpatchify, resample 5->13 + adjoint";
    return r;
}

const bool registered = register_selfcheck({"layout", check_layout});

} // namespace
} // namespace gcray::cli
