// Self-check of kernels/layout.cl: patchify of 2 images 24x40x3 in 8x8 patches and back (exact),
// and the bilinear resampling 5 -> 13 of 3 planes with 4 channels and its adjoint, against
// double-precision host formulas (max abs error); and the 3x3 unfolding (im2col) of 2 images
// 9x7x3 times a [5, 27] weight through GEMM against a direct convolution (max abs error).
#include "examples/gcray/selfcheck.hpp"
#include "runtime/ops/gemm.hpp"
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

SelfCheckResult check_im2col(Context& ctx) {
    const int N = 2, H = 9, W = 7, C = 3, Cout = 5, rows = N * H * W;
    std::vector<float> img(static_cast<std::size_t>(rows * C)), w(Cout * C * 9);
    for (std::size_t i = 0; i < img.size(); ++i)
        img[i] = std::sin(0.23f * static_cast<float>(i) + 0.1f);
    for (std::size_t i = 0; i < w.size(); ++i)
        w[i] = std::cos(0.41f * static_cast<float>(i));
    Tensor ti = ctx.tensor({rows * C}), tw = ctx.tensor({Cout, 9 * C});
    Tensor cols = ctx.tensor({rows, 9 * C}), out = ctx.tensor({rows, Cout});
    ctx.write(ti, img);
    ctx.write(tw, w);
    ops::im2col3x3(ctx, {N, H, W, C}, cols, ti);
    ops::GemmDesc g;
    g.M = rows;
    g.N = Cout;
    g.K = 9 * C;
    g.trans_b = true; // the Conv2d weight [Cout, C, 3, 3] as [Cout, 9 C]
    ops::gemm(ctx, g, out, cols, tw);
    const auto got_cols = ctx.read<float>(cols), got = ctx.read<float>(out);
    SelfCheckResult r;
    for (int row = 0; row < rows; ++row) {
        const int x = row % W, y = (row / W) % H, n = row / (W * H);
        std::vector<double> acc(Cout, 0.0);
        for (int c = 0; c < C; ++c)
            for (int k = 0; k < 9; ++k) {
                const int yy = y + k / 3 - 1, xx = x + k % 3 - 1;
                const bool inside = yy >= 0 && yy < H && xx >= 0 && xx < W;
                const double v =
                    inside ? img[static_cast<std::size_t>(((n * H + yy) * W + xx) * C + c)] : 0.0;
                r.error = std::fmax(
                    r.error,
                    std::fabs(got_cols[static_cast<std::size_t>(row * 9 * C + c * 9 + k)] - v));
                for (int o = 0; o < Cout; ++o)
                    acc[static_cast<std::size_t>(o)] +=
                        w[static_cast<std::size_t>((o * C + c) * 9 + k)] * v;
            }
        for (int o = 0; o < Cout; ++o)
            r.error = std::fmax(r.error, std::fabs(got[static_cast<std::size_t>(row * Cout + o)] -
                                                   acc[static_cast<std::size_t>(o)]));
    }
    r.tolerance = 1e-5;
    r.detail = "im2col3x3 2x9x7x3, conv 3->5 via gemm";
    return r;
}

const bool registered = register_selfcheck({"layout", check_layout});
const bool registered_im2col = register_selfcheck({"im2col", check_im2col});

} // namespace
} // namespace gcray::cli
