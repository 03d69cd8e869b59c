// Finite-difference tests of every layer in model/nn at odd sizes (not multiples of any tile),
// with random (not zero) parameters so every path carries gradient.
#include "model/nn/attention.hpp"
#include "model/nn/block.hpp"
#include "model/nn/dit_block.hpp"
#include "model/nn/embeddings.hpp"
#include "model/nn/layernorm.hpp"
#include "model/nn/linear.hpp"
#include "model/nn/mlp.hpp"
#include "runtime/ops/elementwise.hpp"
#include "tests/nn/fd_check.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace gcray::test {
namespace {

using nn::Store;

void randomize(Context& ctx, const Store& store, std::uint32_t seed, float scale = 0.5f) {
    ctx.write(store.params_flat(), random_floats(store.params_flat().numel(), seed, -scale, scale));
}

Tensor input(Context& ctx, Shape shape, std::uint32_t seed) {
    return upload(ctx, random_floats(shape_numel(shape), seed), shape);
}

TEST(NnLayers, LinearWithBias) {
    Context& ctx = context();
    Store store(ctx);
    const int rows = 21, in = 13, out = 19;
    nn::Linear lin(store, "lin", in, out, rows + 4);
    store.allocate();
    randomize(ctx, store, 1);
    const Tensor x = input(ctx, {rows, in}, 2), d_x = ctx.tensor({rows, in});
    fd_check(
        ctx, store, [&] { return lin.forward(ctx, x, rows); },
        [&](const Tensor& d_y) { lin.backward(ctx, &d_x, d_y, x, rows); }, {{"x", x, d_x}});
}

TEST(NnLayers, LinearGeluAndAccumulation) {
    Context& ctx = context();
    Store store(ctx);
    const int rows = 17, in = 9, out = 23;
    nn::Linear lin(store, "fc", in, out, rows, nn::LinearOptions{true, true});
    store.allocate();
    randomize(ctx, store, 3, 1.f);
    const Tensor x = input(ctx, {rows, in}, 4), d_x = ctx.tensor({rows, in});
    fd_check(
        ctx, store, [&] { return lin.forward(ctx, x, rows); },
        [&](const Tensor& d_y) { lin.backward(ctx, &d_x, d_y, x, rows); }, {{"x", x, d_x}});
    // accumulate_dx adds to what d_x holds.
    const Tensor d_y = input(ctx, {rows, out}, 5);
    lin.forward(ctx, x, rows);
    lin.backward(ctx, &d_x, d_y, x, rows);
    const std::vector<float> once = download(ctx, d_x);
    lin.backward(ctx, &d_x, d_y, x, rows, true);
    const std::vector<float> twice = download(ctx, d_x);
    for (std::size_t i = 0; i < once.size(); ++i)
        ASSERT_FLOAT_EQ(twice[i], 2 * once[i]) << i;
}

TEST(NnLayers, LinearWithoutBiasIntoResidual) {
    Context& ctx = context();
    Store store(ctx);
    const int rows = 11, in = 7, out = 5;
    nn::Linear lin(store, "nobias", in, out, rows, nn::LinearOptions{false});
    store.allocate();
    EXPECT_EQ(store.parameters().size(), 1u);
    randomize(ctx, store, 6);
    const Tensor x = input(ctx, {rows, in}, 7), d_x = ctx.tensor({rows, in});
    const std::vector<float> base = random_floats(rows * out, 8);
    const Tensor res = ctx.tensor({rows, out});
    fd_check(
        ctx, store,
        [&] {
            ctx.write(res, base);
            lin.forward_into(ctx, res, x, rows, 1.f);
            return res;
        },
        [&](const Tensor& d_y) { lin.backward(ctx, &d_x, d_y, x, rows); }, {{"x", x, d_x}});
}

TEST(NnLayers, LayerNormAffineAndPlain) {
    Context& ctx = context();
    for (bool affine : {true, false}) {
        Store store(ctx);
        const int rows = 13, C = 37;
        nn::LayerNorm ln(store, "ln", C, rows, affine);
        nn::Linear pad(store, "pad", 1, 1, 1); // a store needs a parameter even without affine
        store.allocate();
        randomize(ctx, store, 9);
        if (affine) { // weights near 1, as trained norms are
            std::vector<float> w = random_floats(C, 10, 0.5f, 1.5f);
            store.set_parameter(Store::Slot{0}, w);
        }
        const Tensor x = input(ctx, {rows, C}, 11), d_x = ctx.tensor({rows, C});
        fd_check(
            ctx, store, [&] { return ln.forward(ctx, x, rows); },
            [&](const Tensor& d_y) { ln.backward(ctx, d_x, d_y, x, rows); }, {{"x", x, d_x}},
            FdOptions{1e-2, 3e-3, 3e-2});
    }
}

TEST(NnLayers, SelfAttention) {
    Context& ctx = context();
    Store store(ctx);
    const int B = 3, T = 11, C = 64;
    nn::SelfAttention attn(store, "attn", C, B, T + 2);
    store.allocate();
    randomize(ctx, store, 12, 0.3f);
    const Tensor x = input(ctx, {B * T, C}, 13), d_x = ctx.tensor({B * T, C});
    const Tensor out = ctx.tensor({B * T, C});
    fd_check(
        ctx, store,
        [&] {
            attn.forward_into(ctx, out, x, B, T);
            return out;
        },
        [&](const Tensor& d_y) { attn.backward(ctx, d_x, d_y, x, B, T); }, {{"x", x, d_x}});
}

TEST(NnLayers, CrossAttentionDifferentLengthsAndWidths) {
    Context& ctx = context();
    Store store(ctx);
    const int B = 2, Tq = 5, Tk = 13, Cq = 32, Ck = 24;
    nn::CrossAttention attn(store, "cross", Cq, Ck, B, Tq, Tk);
    store.allocate();
    randomize(ctx, store, 14, 0.4f);
    const Tensor x = input(ctx, {B * Tq, Cq}, 15), d_x = ctx.tensor({B * Tq, Cq});
    const Tensor c = input(ctx, {B * Tk, Ck}, 16), d_c = ctx.tensor({B * Tk, Ck});
    const Tensor out = ctx.tensor({B * Tq, Cq});
    fd_check(
        ctx, store,
        [&] {
            attn.forward_into(ctx, out, x, c, B, Tq, Tk);
            return out;
        },
        [&](const Tensor& d_y) { attn.backward(ctx, d_x, d_c, d_y, x, c, B, Tq, Tk); },
        {{"x", x, d_x}, {"context", c, d_c}});
}

TEST(NnLayers, Mlp) {
    Context& ctx = context();
    Store store(ctx);
    const int rows = 19, C = 12, H = 27;
    nn::Mlp mlp(store, "mlp", C, H, rows);
    store.allocate();
    randomize(ctx, store, 17, 0.6f);
    const Tensor x = input(ctx, {rows, C}, 18), d_x = ctx.tensor({rows, C});
    fd_check(
        ctx, store, [&] { return mlp.forward(ctx, x, rows); },
        [&](const Tensor& d_y) { mlp.backward(ctx, d_x, d_y, x, rows); }, {{"x", x, d_x}});
}

TEST(NnLayers, TransformerBlock) {
    Context& ctx = context();
    Store store(ctx);
    const int B = 2, T = 9, C = 32;
    nn::Block block(store, "blocks.0", C, 2, B, T);
    store.allocate();
    randomize(ctx, store, 19, 0.3f);
    const Tensor x = input(ctx, {B * T, C}, 20), d_res = ctx.tensor({B * T, C});
    fd_check(
        ctx, store, [&] { return block.forward(ctx, x, B, T); },
        [&](const Tensor& d_y) {
            ops::copy(ctx, d_res, d_y);
            block.backward(ctx, d_res, x, B, T);
        },
        {{"x", x, d_res}});
}

TEST(NnLayers, CrossBlock) {
    Context& ctx = context();
    Store store(ctx);
    const int B = 2, T = 4, Tk = 7, C = 32, Ck = 20;
    nn::CrossBlock block(store, "cross.0", C, Ck, 2, B, T, Tk);
    store.allocate();
    randomize(ctx, store, 21, 0.3f);
    const Tensor x = input(ctx, {B * T, C}, 22), d_res = ctx.tensor({B * T, C});
    const Tensor c = input(ctx, {B * Tk, Ck}, 23), d_c = ctx.tensor({B * Tk, Ck});
    fd_check(
        ctx, store, [&] { return block.forward(ctx, x, c, B, T, Tk); },
        [&](const Tensor& d_y) {
            ops::copy(ctx, d_res, d_y);
            ops::fill(ctx, d_c, 0.f);
            block.backward(ctx, d_res, d_c, x, c, B, T, Tk);
        },
        {{"x", x, d_res}, {"context", c, d_c}});
}

TEST(NnLayers, DiTBlockAdaLnZero) {
    Context& ctx = context();
    Store store(ctx);
    const int B = 3, T = 7, C = 32;
    nn::DiTBlock block(store, "dit", C, 2, B, T);
    store.allocate();
    randomize(ctx, store, 24, 0.3f);
    const Tensor x = input(ctx, {B * T, C}, 25), d_res = ctx.tensor({B * T, C});
    const Tensor c = input(ctx, {B, C}, 26), d_c = ctx.tensor({B, C});
    fd_check(
        ctx, store, [&] { return block.forward(ctx, x, c, B, T); },
        [&](const Tensor& d_y) {
            ops::copy(ctx, d_res, d_y);
            ops::fill(ctx, d_c, 0.f);
            block.backward(ctx, d_res, d_c, x, c, B, T);
        },
        {{"x", x, d_res}, {"c", c, d_c}});
}

TEST(NnLayers, DiTBlockStartsAsIdentity) {
    Context& ctx = context();
    Store store(ctx);
    const int B = 2, T = 5, C = 32;
    nn::DiTBlock block(store, "dit", C, 2, B, T);
    store.allocate();
    store.initialize(3); // adaLN-Zero: every gate is 0
    const std::vector<float> xv = random_floats(B * T * C, 27);
    const Tensor x = upload(ctx, xv, {B * T, C}), c = input(ctx, {B, C}, 28);
    EXPECT_TRUE(bit_identical(download(ctx, block.forward(ctx, x, c, B, T)), xv));
}

TEST(NnLayers, DiTFinalLayer) {
    Context& ctx = context();
    Store store(ctx);
    const int B = 2, T = 6, C = 32, out = 7;
    nn::DiTFinalLayer fin(store, "final", C, out, B, T);
    store.allocate();
    randomize(ctx, store, 29, 0.4f);
    const Tensor x = input(ctx, {B * T, C}, 30), d_x = ctx.tensor({B * T, C});
    const Tensor c = input(ctx, {B, C}, 31), d_c = ctx.tensor({B, C});
    fd_check(
        ctx, store, [&] { return fin.forward(ctx, x, c, B, T); },
        [&](const Tensor& d_y) {
            ops::fill(ctx, d_c, 0.f);
            fin.backward(ctx, d_x, d_c, d_y, x, c, B, T);
        },
        {{"x", x, d_x}, {"c", c, d_c}});
}

TEST(NnLayers, PatchEmbeddingWithViewMarker) {
    Context& ctx = context();
    Store store(ctx);
    const int B = 2, N = 3, grid = 2, L = grid * grid, in = 11, W = 8;
    nn::PatchEmbedding embed(store, "enc.patch_embed.proj", "enc.view_embed.weight", in, W, grid,
                             B + 1, N + 1);
    store.allocate();
    randomize(ctx, store, 32);
    const int rows = B * N * L;
    const Tensor p = input(ctx, {rows, in}, 33), d_p = ctx.tensor({rows, in});
    fd_check(
        ctx, store, [&] { return embed.forward(ctx, p, B, N); },
        [&](const Tensor& d_y) { embed.backward(ctx, &d_p, d_y, p, B, N); }, {{"patches", p, d_p}});
    // With zero weights the tokens are the positions plus the marker row of their view.
    ops::fill(ctx, store.params_flat(), 0.f);
    std::vector<float> marks(2 * W);
    for (int i = 0; i < 2 * W; ++i)
        marks[i] = i < W ? 0.f : 1.f;
    store.set_parameter(Store::Slot{2}, marks);
    const std::vector<float> got = download(ctx, embed.forward(ctx, p, B, N));
    const std::vector<float> pos = nn::sincos_2d_positions(grid, W);
    for (int r = 0; r < rows; ++r)
        for (int c = 0; c < W; ++c) {
            const float view0 = (r / L) % N == 0 ? 1.f : 0.f;
            ASSERT_FLOAT_EQ(got[r * W + c], pos[(r % L) * W + c] + view0) << r << "," << c;
        }
}

TEST(NnLayers, TimestepEmbedding) {
    Context& ctx = context();
    Store store(ctx);
    const int B = 5, W = 32, steps = 100;
    nn::TimestepEmbedding temb(store, "t_embed", W, steps, B);
    store.allocate();
    randomize(ctx, store, 34, 0.4f);
    const Tensor t = ctx.tensor({B}, DType::i32);
    ctx.write(t, std::vector<std::int32_t>{0, 99, 17, 3, 50});
    fd_check(
        ctx, store, [&] { return temb.forward(ctx, t, B); },
        [&](const Tensor& d_y) { temb.backward(ctx, d_y, B); }, {});
}

TEST(NnLayers, SinusoidalTables) {
    const std::vector<float> pos = nn::sincos_2d_positions(3, 8); // q = 2
    // patch (sy = 1, sx = 2): [sin(2 w0), sin(2 w1), cos(2 w0), cos(2 w1), sin(1 w0), ...]
    const float* r = pos.data() + (1 * 3 + 2) * 8;
    EXPECT_FLOAT_EQ(r[0], std::sin(2.f));
    EXPECT_FLOAT_EQ(r[1], static_cast<float>(std::sin(2.0 / 100.0)));
    EXPECT_FLOAT_EQ(r[3], static_cast<float>(std::cos(2.0 / 100.0)));
    EXPECT_FLOAT_EQ(r[4], std::sin(1.f));
    const std::vector<float> f = nn::timestep_frequencies(10, 4); // h = 2: w = 1, 1e-2
    EXPECT_FLOAT_EQ(f[7 * 4 + 0], std::cos(7.f));
    EXPECT_FLOAT_EQ(f[7 * 4 + 3], static_cast<float>(std::sin(0.07)));
    EXPECT_THROW(nn::sincos_2d_positions(2, 6), InvalidArgument);
}

} // namespace
} // namespace gcray::test
