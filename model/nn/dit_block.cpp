// DiT blocks with adaLN-Zero (dit_block.hpp).
#include "model/nn/dit_block.hpp"

#include "runtime/profiler.hpp"

#include "runtime/ops/elementwise.hpp"

namespace gcray::nn {

namespace {

// Chunk k of the [B, chunks C] adaLN projection, used in place.
ops::RowVectors chunk(const Tensor& ada, int chunks, int C, int k) {
    return ops::RowVectors{ada, chunks * C, k * C};
}

} // namespace

DiTBlock::DiTBlock(Store& store, const std::string& name, int channels, int mlp_ratio,
                   int max_batch, int max_len)
    : store_(store), channels_(channels),
      ada_(store, name + ".adaLN", channels, 6 * channels, max_batch,
           LinearOptions{true, false, Init::zeros, Init::zeros}),
      norm1_(store, name + ".norm1", channels, max_batch * max_len, false),
      attn_(store, name + ".attn", channels, max_batch, max_len),
      norm2_(store, name + ".norm2", channels, max_batch * max_len, false),
      mlp_(store, name + ".mlp", channels, mlp_ratio * channels, max_batch * max_len) {
    label_ = scope_label(name);
    const std::size_t n = static_cast<std::size_t>(max_batch) * max_len * channels;
    h1_ = store.activation(name + ".h1", n);
    a_ = store.activation(name + ".attn_out", n);
    mid_ = store.activation(name + ".mid", n);
    h2_ = store.activation(name + ".h2", n);
    out_ = store.activation(name + ".out", n);
    d_ada_ = store.shared("grad.dit_ada", static_cast<std::size_t>(max_batch) * 6 * channels);
    d_a_ = store.shared("grad.dit_branch", n);
    d_h_ = store.shared("grad.dit_h", n);
}

Tensor DiTBlock::forward(Context& ctx, const Tensor& x, const Tensor& c, int B, int T) {
    ProfileScope scope(ctx, label_);
    const int rows = B * T, C = channels_;
    const Tensor ada = ada_.forward(ctx, c, B);
    const Tensor h1 = store_.act(h1_, {rows, C}), a = store_.act(a_, {rows, C});
    const Tensor mid = store_.act(mid_, {rows, C}), h2 = store_.act(h2_, {rows, C});
    const Tensor out = store_.act(out_, {rows, C});
    ops::modulate(ctx, h1, norm1_.forward(ctx, x, rows), chunk(ada, 6, C, 0), chunk(ada, 6, C, 1),
                  B, T, C);
    attn_.forward_into(ctx, a, h1, B, T);
    ops::gated_add(ctx, mid, x, chunk(ada, 6, C, 2), a, B, T, C);
    ops::modulate(ctx, h2, norm2_.forward(ctx, mid, rows), chunk(ada, 6, C, 3), chunk(ada, 6, C, 4),
                  B, T, C);
    ops::gated_add(ctx, out, mid, chunk(ada, 6, C, 5), mlp_.forward(ctx, h2, rows), B, T, C);
    return out;
}

void DiTBlock::backward(Context& ctx, const Tensor& d_res, const Tensor& d_c, const Tensor& x,
                        const Tensor& c, int B, int T) {
    ProfileScope scope(ctx, label_);
    const int rows = B * T, C = channels_;
    const long n = static_cast<long>(rows) * C;
    const Tensor ada = ada_.output(B);
    const Tensor d_ada = store_.act(d_ada_, {B, 6 * C});
    const Tensor d_a = store_.act(d_a_, {rows, C}), d_h = store_.act(d_h_, {rows, C});
    const Tensor mid = store_.act(mid_, {rows, C});
    // MLP branch: out = mid + gate2 * mlp(h2), h2 = norm2(mid) * (1 + scale2) + shift2.
    ops::gated_add_backward(ctx, d_a, chunk(d_ada, 6, C, 5), d_res, mlp_.output(rows),
                            chunk(ada, 6, C, 5), B, T, C);
    mlp_.backward(ctx, d_h, d_a, store_.act(h2_, {rows, C}), rows);
    ops::modulate_backward(ctx, d_h, chunk(d_ada, 6, C, 3), chunk(d_ada, 6, C, 4), d_h,
                           norm2_.output(rows), chunk(ada, 6, C, 4), B, T, C);
    norm2_.backward(ctx, d_h, d_h, mid, rows);
    ops::axpby(ctx, d_res, 1.f, d_res, 1.f, d_h, n);
    // Attention branch: mid = x + gate1 * attn(h1), h1 = norm1(x) * (1 + scale1) + shift1.
    ops::gated_add_backward(ctx, d_a, chunk(d_ada, 6, C, 2), d_res, store_.act(a_, {rows, C}),
                            chunk(ada, 6, C, 2), B, T, C);
    attn_.backward(ctx, d_h, d_a, store_.act(h1_, {rows, C}), B, T);
    ops::modulate_backward(ctx, d_h, chunk(d_ada, 6, C, 0), chunk(d_ada, 6, C, 1), d_h,
                           norm1_.output(rows), chunk(ada, 6, C, 1), B, T, C);
    norm1_.backward(ctx, d_h, d_h, x, rows);
    ops::axpby(ctx, d_res, 1.f, d_res, 1.f, d_h, n);
    ada_.backward(ctx, &d_c, d_ada, c, B, /*accumulate_dx=*/true);
}

double DiTBlock::forward_flops(int B, int T) const {
    return ada_.forward_flops(B) + attn_.forward_flops(B, T) + mlp_.forward_flops(B * T);
}

DiTFinalLayer::DiTFinalLayer(Store& store, const std::string& name, int channels, int out_channels,
                             int max_batch, int max_len)
    : store_(store), channels_(channels), out_channels_(out_channels),
      ada_(store, name + ".adaLN", channels, 2 * channels, max_batch,
           LinearOptions{true, false, Init::zeros, Init::zeros}),
      norm_(store, name + ".norm", channels, max_batch * max_len, false),
      linear_(store, name + ".linear", channels, out_channels, max_batch * max_len,
              LinearOptions{true, false, Init::zeros, Init::zeros}) {
    label_ = scope_label(name);
    const std::size_t n = static_cast<std::size_t>(max_batch) * max_len * channels;
    h_ = store.activation(name + ".h", n);
    d_ada_ = store.shared("grad.dit_ada", static_cast<std::size_t>(max_batch) * 6 * channels);
    d_h_ = store.shared("grad.dit_h", n);
}

Tensor DiTFinalLayer::forward(Context& ctx, const Tensor& x, const Tensor& c, int B, int T) {
    ProfileScope scope(ctx, label_);
    const int C = channels_;
    const Tensor ada = ada_.forward(ctx, c, B);
    const Tensor h = store_.act(h_, {B * T, C});
    ops::modulate(ctx, h, norm_.forward(ctx, x, B * T), chunk(ada, 2, C, 0), chunk(ada, 2, C, 1), B,
                  T, C);
    return linear_.forward(ctx, h, B * T);
}

void DiTFinalLayer::backward(Context& ctx, const Tensor& d_x, const Tensor& d_c,
                             const Tensor& d_out, const Tensor& x, const Tensor& c, int B, int T) {
    ProfileScope scope(ctx, label_);
    const int rows = B * T, C = channels_;
    const Tensor ada = ada_.output(B);
    const Tensor d_ada = store_.act(d_ada_, {B, 2 * C});
    const Tensor d_h = store_.act(d_h_, {rows, C});
    linear_.backward(ctx, &d_h, d_out, store_.act(h_, {rows, C}), rows);
    ops::modulate_backward(ctx, d_h, chunk(d_ada, 2, C, 0), chunk(d_ada, 2, C, 1), d_h,
                           norm_.output(rows), chunk(ada, 2, C, 1), B, T, C);
    norm_.backward(ctx, d_x, d_h, x, rows);
    ada_.backward(ctx, &d_c, d_ada, c, B, /*accumulate_dx=*/true);
}

} // namespace gcray::nn

namespace gcray::nn {

double DiTFinalLayer::forward_flops(int B, int T) const {
    return ada_.forward_flops(B) + linear_.forward_flops(B * T);
}

} // namespace gcray::nn
