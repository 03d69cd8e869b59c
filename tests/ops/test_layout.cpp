// Layout ops against double-precision host references: patchify / unpatchify (exact, inverse and
// adjoint of each other) on odd image and patch sizes, and the aligned-corner bilinear plane
// resampling up, down and at equal size with its adjoint (host transpose, dot-product identity,
// central finite differences), views at odd offsets, sentinels and bit-identical repeats; the
// 3x3 unfolding (im2col) of the conv stem, exact against the index formula and, through a GEMM,
// against a direct convolution in double.
#include "runtime/ops/gemm.hpp"
#include "runtime/ops/layout.hpp"
#include "tests/support/slice_pool.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

using namespace gcray;

namespace {

using Floats = std::vector<float>;

std::size_t numel(const ops::PatchDesc& d) {
    return static_cast<std::size_t>(d.batch) * d.height * d.width * d.channels;
}

// Host patchify in double, straight from the documented index formula.
std::vector<double> patchify_ref(const ops::PatchDesc& d, const Floats& img) {
    const int P = d.patch, C = d.channels, Sy = d.height / P, Sx = d.width / P;
    std::vector<double> out(img.size());
    for (int n = 0; n < d.batch; ++n)
        for (int sy = 0; sy < Sy; ++sy)
            for (int sx = 0; sx < Sx; ++sx)
                for (int py = 0; py < P; ++py)
                    for (int px = 0; px < P; ++px)
                        for (int c = 0; c < C; ++c) {
                            const std::size_t t = (static_cast<std::size_t>(n) * Sy + sy) * Sx + sx;
                            const std::size_t k = (static_cast<std::size_t>(py) * P + px) * C + c;
                            const std::size_t i =
                                ((static_cast<std::size_t>(n) * d.height + sy * P + py) * d.width +
                                 sx * P + px) *
                                    C +
                                c;
                            out[t * P * P * C + k] = img[i];
                        }
    return out;
}

// The resampling operator in double: weights of one axis from the documented formula.
struct Axis {
    int i0;
    double f;
};
Axis axis(int j, int Rs, int Rd) {
    const double u = static_cast<double>(j) * (Rs - 1) / (Rd - 1);
    int i = static_cast<int>(std::floor(u));
    if (i > Rs - 2)
        i = Rs - 2;
    return {i, u - i};
}

std::vector<double> resample_ref(const ops::PlaneResampleDesc& d, const std::vector<double>& src) {
    const int Rs = d.src_res, Rd = d.dst_res, C = d.channels;
    std::vector<double> dst(static_cast<std::size_t>(3 * d.batch) * Rd * Rd * C);
    for (int k = 0; k < 3 * d.batch; ++k)
        for (int r = 0; r < Rd; ++r)
            for (int q = 0; q < Rd; ++q) {
                const Axis y = axis(r, Rs, Rd), x = axis(q, Rs, Rd);
                for (int c = 0; c < C; ++c) {
                    auto at = [&](int row, int col) {
                        return src[((static_cast<std::size_t>(k) * Rs + row) * Rs + col) * C + c];
                    };
                    dst[((static_cast<std::size_t>(k) * Rd + r) * Rd + q) * C + c] =
                        (1 - y.f) * ((1 - x.f) * at(y.i0, x.i0) + x.f * at(y.i0, x.i0 + 1)) +
                        y.f * ((1 - x.f) * at(y.i0 + 1, x.i0) + x.f * at(y.i0 + 1, x.i0 + 1));
                }
            }
    return dst;
}

// U^T in double: scatter of every destination texel's weights.
std::vector<double> adjoint_ref(const ops::PlaneResampleDesc& d, const Floats& g) {
    const int Rs = d.src_res, Rd = d.dst_res, C = d.channels;
    std::vector<double> out(static_cast<std::size_t>(3 * d.batch) * Rs * Rs * C, 0.0);
    for (int k = 0; k < 3 * d.batch; ++k)
        for (int r = 0; r < Rd; ++r)
            for (int q = 0; q < Rd; ++q) {
                const Axis y = axis(r, Rs, Rd), x = axis(q, Rs, Rd);
                const double w[4] = {(1 - y.f) * (1 - x.f), (1 - y.f) * x.f, y.f * (1 - x.f),
                                     y.f * x.f};
                const int rows[4] = {y.i0, y.i0, y.i0 + 1, y.i0 + 1};
                const int cols[4] = {x.i0, x.i0 + 1, x.i0, x.i0 + 1};
                for (int c = 0; c < C; ++c) {
                    const double v = g[((static_cast<std::size_t>(k) * Rd + r) * Rd + q) * C + c];
                    for (int e = 0; e < 4; ++e)
                        out[((static_cast<std::size_t>(k) * Rs + rows[e]) * Rs + cols[e]) * C +
                            c] += w[e] * v;
                }
            }
    return out;
}

std::size_t src_numel(const ops::PlaneResampleDesc& d) {
    return static_cast<std::size_t>(3 * d.batch) * d.src_res * d.src_res * d.channels;
}
std::size_t dst_numel(const ops::PlaneResampleDesc& d) {
    return static_cast<std::size_t>(3 * d.batch) * d.dst_res * d.dst_res * d.channels;
}

std::string name(const ops::PlaneResampleDesc& d) {
    return "B " + std::to_string(d.batch) + ", " + std::to_string(d.src_res) + " -> " +
           std::to_string(d.dst_res) + ", C " + std::to_string(d.channels);
}

} // namespace

TEST(Patches, PatchifyAndUnpatchifyMatchHost) {
    Context& ctx = test::context();
    const std::vector<ops::PatchDesc> shapes = {
        {2, 64, 64, 3, 8}, {3, 9, 15, 3, 3}, {1, 25, 10, 1, 5}, {2, 7, 7, 5, 7}, {1, 1, 1, 3, 1}};
    for (const ops::PatchDesc& d : shapes) {
        SCOPED_TRACE("N " + std::to_string(d.batch) + ", H " + std::to_string(d.height) + ", W " +
                     std::to_string(d.width) + ", C " + std::to_string(d.channels) + ", P " +
                     std::to_string(d.patch));
        const std::size_t n = numel(d);
        EXPECT_EQ(static_cast<std::size_t>(ops::patch_tokens(d)) * d.patch * d.patch * d.channels,
                  n);
        const Floats img = test::random_floats(n, 1), tok = test::random_floats(n, 2);
        Tensor ti = test::upload(ctx, img), tt = test::upload(ctx, tok);
        test::Guarded out = test::guarded(ctx, n), back = test::guarded(ctx, n);
        test::upload_guarded(ctx, out, {});
        test::upload_guarded(ctx, back, {});
        ops::patchify(ctx, d, out.view, ti);
        EXPECT_TRUE(test::close_logged("patchify", test::download_guarded(ctx, out),
                                       patchify_ref(d, img), 0, 0));
        // unpatchify is the inverse (and, being a permutation, the adjoint): patchify of its
        // output gives the tokens back exactly.
        ops::unpatchify(ctx, d, back.view, tt);
        const std::vector<double> again = patchify_ref(d, test::download_guarded(ctx, back));
        EXPECT_TRUE(test::bit_identical(Floats(again.begin(), again.end()), tok));
        ops::unpatchify(ctx, d, back.view, out.view);
        EXPECT_TRUE(test::bit_identical(test::download_guarded(ctx, back), img));
    }
}

class Resample : public ::testing::TestWithParam<ops::PlaneResampleDesc> {};

TEST_P(Resample, ForwardAndAdjointMatchHost) {
    Context& ctx = test::context();
    const ops::PlaneResampleDesc d = GetParam();
    SCOPED_TRACE(name(d));
    const Floats src = test::random_floats(src_numel(d), 3),
                 g = test::random_floats(dst_numel(d), 4);
    Tensor ts = test::upload(ctx, src), tg = test::upload(ctx, g);
    test::Guarded dst = test::guarded(ctx, dst_numel(d)), ds = test::guarded(ctx, src_numel(d));
    test::upload_guarded(ctx, dst, {});
    test::upload_guarded(ctx, ds, {});
    ops::plane_resample(ctx, d, dst.view, ts);
    ops::plane_resample_adjoint(ctx, d, ds.view, tg);
    const Floats got = test::download_guarded(ctx, dst), got_ds = test::download_guarded(ctx, ds);
    EXPECT_TRUE(test::close_logged("resample " + name(d), got,
                                   resample_ref(d, std::vector<double>(src.begin(), src.end())),
                                   1e-6, 1e-6));
    EXPECT_TRUE(test::close_logged("adjoint " + name(d), got_ds, adjoint_ref(d, g), 1e-5, 1e-5));
    // <U a, g> = <a, U^T g>, both from the device results.
    double lhs = 0, rhs = 0, scale = 0;
    for (std::size_t i = 0; i < got.size(); ++i) {
        lhs += static_cast<double>(got[i]) * g[i];
        scale += std::fabs(static_cast<double>(got[i]) * g[i]);
    }
    for (std::size_t i = 0; i < src.size(); ++i)
        rhs += static_cast<double>(src[i]) * got_ds[i];
    EXPECT_NEAR(lhs, rhs, 1e-6 * scale + 1e-9);
    if (d.src_res == d.dst_res) { // equal resolution is an exact copy both ways
        EXPECT_TRUE(test::bit_identical(got, src));
        EXPECT_TRUE(test::bit_identical(got_ds, g));
    }
}

INSTANTIATE_TEST_SUITE_P(Shapes, Resample,
                         ::testing::Values(ops::PlaneResampleDesc{1, 8, 32, 16},
                                           ops::PlaneResampleDesc{2, 5, 13, 3},
                                           ops::PlaneResampleDesc{1, 16, 64, 1},
                                           ops::PlaneResampleDesc{2, 3, 7, 5},
                                           ops::PlaneResampleDesc{1, 7, 3, 2},   // down
                                           ops::PlaneResampleDesc{1, 8, 5, 3},   // down, fractional
                                           ops::PlaneResampleDesc{1, 2, 2, 1},   // smallest
                                           ops::PlaneResampleDesc{2, 11, 11, 3}, // equal
                                           ops::PlaneResampleDesc{1, 9, 33, 17}));

// L = <resample(src), g>: the device adjoint against central differences of the double forward.
TEST(ResampleBackward, MatchesFiniteDifferences) {
    Context& ctx = test::context();
    const ops::PlaneResampleDesc d{1, 4, 9, 2};
    const Floats src = test::random_floats(src_numel(d), 5),
                 g = test::random_floats(dst_numel(d), 6);
    Tensor tg = test::upload(ctx, g);
    Tensor ds = ctx.tensor({static_cast<std::int64_t>(src_numel(d))});
    ops::plane_resample_adjoint(ctx, d, ds, tg);
    std::vector<double> sd(src.begin(), src.end()), fd(src.size());
    auto loss = [&] {
        const std::vector<double> out = resample_ref(d, sd);
        double l = 0;
        for (std::size_t i = 0; i < out.size(); ++i)
            l += out[i] * g[i];
        return l;
    };
    const double h = 1e-3; // linear: central differences are exact up to rounding
    for (std::size_t i = 0; i < sd.size(); ++i) {
        const double keep = sd[i];
        sd[i] = keep + h;
        const double lp = loss();
        sd[i] = keep - h;
        const double lm = loss();
        sd[i] = keep;
        fd[i] = (lp - lm) / (2 * h);
    }
    EXPECT_TRUE(test::close_logged("adjoint vs finite differences", test::download(ctx, ds), fd,
                                   1e-6, 1e-5));
}

// Views at odd offsets of one shared buffer, bit for bit against tensors of their own, twice.
TEST(LayoutViews, OddOffsetsMatchOwnTensorsAndRepeat) {
    Context& ctx = test::context();
    const ops::PatchDesc pd{2, 15, 9, 3, 3};
    const ops::PlaneResampleDesc rd{2, 5, 17, 7};
    const auto pn = static_cast<std::int64_t>(numel(pd));
    const auto sn = static_cast<std::int64_t>(src_numel(rd)),
               dn = static_cast<std::int64_t>(dst_numel(rd));
    const Floats img = test::random_floats(numel(pd), 7),
                 src = test::random_floats(src_numel(rd), 8);
    const Floats g = test::random_floats(dst_numel(rd), 9);
    test::SlicePool pool(ctx, static_cast<std::size_t>(3 * pn + 2 * sn + 2 * dn + 100));
    Tensor pimg = pool.place({pn}, img, "images"), ptok = pool.place({pn}, {}, "tokens");
    Tensor pback = pool.place({pn}, {}, "unpatchified"), psrc = pool.place({sn}, src, "src");
    Tensor pdst = pool.place({dn}, {}, "dst"), pg = pool.place({dn}, g, "d_dst");
    Tensor pds = pool.place({sn}, {}, "d_src");
    pool.upload();
    Tensor timg = test::upload(ctx, img), ttok = ctx.tensor({pn}), tback = ctx.tensor({pn});
    Tensor tsrc = test::upload(ctx, src), tdst = ctx.tensor({dn}), tg = test::upload(ctx, g);
    Tensor tds = ctx.tensor({sn});
    for (int run = 0; run < 2; ++run) {
        ops::patchify(ctx, pd, ptok, pimg);
        ops::unpatchify(ctx, pd, pback, ptok);
        ops::plane_resample(ctx, rd, pdst, psrc);
        ops::plane_resample_adjoint(ctx, rd, pds, pg);
        ops::patchify(ctx, pd, ttok, timg);
        ops::unpatchify(ctx, pd, tback, ttok);
        ops::plane_resample(ctx, rd, tdst, tsrc);
        ops::plane_resample_adjoint(ctx, rd, tds, tg);
        EXPECT_TRUE(test::bit_identical(test::download(ctx, ptok), test::download(ctx, ttok)));
        EXPECT_TRUE(test::bit_identical(test::download(ctx, pback), img));
        EXPECT_TRUE(test::bit_identical(test::download(ctx, pdst), test::download(ctx, tdst)));
        EXPECT_TRUE(test::bit_identical(test::download(ctx, pds), test::download(ctx, tds)));
    }
    EXPECT_TRUE(pool.guards_intact());
}

TEST(LayoutErrors, BadArgumentsAreRejected) {
    Context& ctx = test::context();
    Tensor a = ctx.tensor({2 * 8 * 8 * 3}), b = ctx.tensor({2 * 8 * 8 * 3}),
           small = ctx.tensor({5});
    EXPECT_THROW(ops::patchify(ctx, {2, 8, 8, 3, 3}, a, b), InvalidArgument); // 8 % 3
    EXPECT_THROW(ops::patchify(ctx, {2, 8, 8, 3, 4}, small, b), InvalidArgument);
    EXPECT_THROW(ops::patchify(ctx, {2, 8, 8, 3, 4}, a, a), InvalidArgument); // overlap
    EXPECT_THROW(ops::unpatchify(ctx, {2, 8, 8, 3, 0}, a, b), InvalidArgument);
    EXPECT_THROW(ops::plane_resample(ctx, {1, 1, 4, 1}, a, b), InvalidArgument); // Rs = 1
    EXPECT_THROW(ops::plane_resample(ctx, {1, 4, 8, 2}, small, b), InvalidArgument);
    EXPECT_THROW(ops::plane_resample_adjoint(ctx, {1, 4, 8, 2}, a, a), InvalidArgument);
    EXPECT_NO_THROW(ops::plane_resample(ctx, {0, 4, 8, 2}, a, b)); // an empty batch does nothing
}

namespace {

std::size_t image_numel(const ops::Im2colDesc& d) {
    return static_cast<std::size_t>(d.batch) * d.height * d.width * d.channels;
}

std::string name(const ops::Im2colDesc& d) {
    return "N " + std::to_string(d.batch) + ", H " + std::to_string(d.height) + ", W " +
           std::to_string(d.width) + ", C " + std::to_string(d.channels);
}

// images[n, y, x, c] in double, 0 outside the image.
double pixel(const ops::Im2colDesc& d, const Floats& img, int n, int y, int x, int c) {
    if (y < 0 || y >= d.height || x < 0 || x >= d.width)
        return 0.0;
    return img[((static_cast<std::size_t>(n) * d.height + y) * d.width + x) * d.channels + c];
}

// The documented formula: cols[(n H + y) W + x, c 9 + ky 3 + kx] = images[n, y+ky-1, x+kx-1, c].
std::vector<double> im2col_ref(const ops::Im2colDesc& d, const Floats& img) {
    const int C = d.channels;
    std::vector<double> cols(9 * image_numel(d));
    for (int n = 0; n < d.batch; ++n)
        for (int y = 0; y < d.height; ++y)
            for (int x = 0; x < d.width; ++x)
                for (int c = 0; c < C; ++c)
                    for (int ky = 0; ky < 3; ++ky)
                        for (int kx = 0; kx < 3; ++kx) {
                            const std::size_t row =
                                (static_cast<std::size_t>(n) * d.height + y) * d.width + x;
                            cols[row * 9 * C + c * 9 + ky * 3 + kx] =
                                pixel(d, img, n, y + ky - 1, x + kx - 1, c);
                        }
    return cols;
}

} // namespace

class Im2col : public ::testing::TestWithParam<ops::Im2colDesc> {};

TEST_P(Im2col, MatchesHost) {
    Context& ctx = test::context();
    const ops::Im2colDesc d = GetParam();
    SCOPED_TRACE(name(d));
    const Floats img = test::random_floats(image_numel(d), 11);
    Tensor ti = test::upload(ctx, img);
    test::Guarded cols = test::guarded(ctx, 9 * image_numel(d));
    test::upload_guarded(ctx, cols, {});
    ops::im2col3x3(ctx, d, cols.view, ti);
    EXPECT_TRUE(test::close_logged("im2col3x3 " + name(d), test::download_guarded(ctx, cols),
                                   im2col_ref(d, img), 0, 0));
}

INSTANTIATE_TEST_SUITE_P(Shapes, Im2col,
                         ::testing::Values(ops::Im2colDesc{2, 7, 5, 3}, ops::Im2colDesc{1, 1, 1, 1},
                                           ops::Im2colDesc{3, 13, 17, 5},
                                           ops::Im2colDesc{1, 2, 9, 3}, ops::Im2colDesc{1, 6, 1, 2},
                                           ops::Im2colDesc{2, 33, 31, 3}));

// The conv stem as im2col + GEMM (weight [Cout, C, 3, 3] as [Cout, 9 C], trans_b, bias
// epilogue) against a direct 3x3 convolution with zero padding in double.
TEST(Im2col, ConvolutionThroughGemmMatchesDirect) {
    Context& ctx = test::context();
    for (const auto& [d, cout] :
         {std::pair{ops::Im2colDesc{2, 13, 11, 3}, 17}, std::pair{ops::Im2colDesc{1, 9, 7, 5}, 4},
          std::pair{ops::Im2colDesc{1, 32, 32, 3}, 13}}) {
        SCOPED_TRACE(name(d) + ", Cout " + std::to_string(cout));
        const int C = d.channels, rows = d.batch * d.height * d.width;
        const Floats img = test::random_floats(image_numel(d), 12);
        const Floats w = test::random_floats(static_cast<std::size_t>(cout) * C * 9, 13);
        const Floats bias = test::random_floats(static_cast<std::size_t>(cout), 14);
        Tensor ti = test::upload(ctx, img), tw = test::upload(ctx, w), tb = test::upload(ctx, bias);
        Tensor cols = ctx.tensor({rows, 9 * C}), out = ctx.tensor({rows, cout});
        ops::im2col3x3(ctx, d, cols, ti);
        ops::GemmDesc g;
        g.M = rows;
        g.N = cout;
        g.K = 9 * C;
        g.trans_b = true; // B = the weight [Cout, 9 C]
        g.epilogue = ops::GemmEpilogue::bias;
        ops::gemm(ctx, g, out, nullptr, nullptr, cols, tw, &tb);
        std::vector<double> ref(static_cast<std::size_t>(rows) * cout);
        for (int n = 0; n < d.batch; ++n)
            for (int y = 0; y < d.height; ++y)
                for (int x = 0; x < d.width; ++x)
                    for (int o = 0; o < cout; ++o) {
                        double acc = bias[static_cast<std::size_t>(o)];
                        for (int c = 0; c < C; ++c)
                            for (int ky = 0; ky < 3; ++ky)
                                for (int kx = 0; kx < 3; ++kx)
                                    acc += w[((static_cast<std::size_t>(o) * C + c) * 3 + ky) * 3 +
                                             kx] *
                                           pixel(d, img, n, y + ky - 1, x + kx - 1, c);
                        ref[((static_cast<std::size_t>(n) * d.height + y) * d.width + x) * cout +
                            o] = acc;
                    }
        // Sums of 9 C + 1 products of magnitude < 1.
        EXPECT_TRUE(test::close_logged("conv via im2col + gemm, " + name(d),
                                       test::download(ctx, out), ref, 1e-5, 1e-5));
    }
}

// Views at odd offsets of one shared buffer, bit for bit against tensors of their own, twice.
TEST(Im2colViews, OddOffsetsMatchOwnTensorsAndRepeat) {
    Context& ctx = test::context();
    const ops::Im2colDesc d{2, 11, 7, 3};
    const auto in = static_cast<std::int64_t>(image_numel(d));
    const Floats img = test::random_floats(image_numel(d), 15);
    test::SlicePool pool(ctx, static_cast<std::size_t>(11 * in + 100));
    Tensor pimg = pool.place({in}, img, "images"), pcols = pool.place({9 * in}, {}, "cols");
    pool.upload();
    Tensor timg = test::upload(ctx, img), tcols = ctx.tensor({9 * in});
    Floats first;
    for (int run = 0; run < 2; ++run) {
        ops::im2col3x3(ctx, d, pcols, pimg);
        ops::im2col3x3(ctx, d, tcols, timg);
        const Floats got = test::download(ctx, pcols);
        EXPECT_TRUE(test::bit_identical(got, test::download(ctx, tcols)));
        if (run == 0)
            first = got;
        else
            EXPECT_TRUE(test::bit_identical(first, got));
    }
    EXPECT_TRUE(pool.guards_intact());
}

TEST(Im2colErrors, BadArgumentsAreRejected) {
    Context& ctx = test::context();
    const ops::Im2colDesc d{1, 5, 4, 3};
    Tensor img = ctx.tensor({60}), cols = ctx.tensor({540}), small = ctx.tensor({539});
    EXPECT_THROW(ops::im2col3x3(ctx, {1, 5, 4, 0}, cols, img), InvalidArgument);
    EXPECT_THROW(ops::im2col3x3(ctx, {-1, 5, 4, 3}, cols, img), InvalidArgument);
    EXPECT_THROW(ops::im2col3x3(ctx, d, small, img), InvalidArgument);
    EXPECT_THROW(ops::im2col3x3(ctx, d, cols, img.prefix({59})), InvalidArgument);
    EXPECT_THROW(ops::im2col3x3(ctx, d, cols, cols.slice(100, {60})), InvalidArgument); // overlap
    EXPECT_THROW(ops::im2col3x3(ctx, {1000, 1000, 1000, 3}, cols, img), InvalidArgument);
    EXPECT_NO_THROW(ops::im2col3x3(ctx, {0, 5, 4, 3}, cols, img)); // an empty batch does nothing
}
