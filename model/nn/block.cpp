// Pre-LN transformer blocks (block.hpp).
#include "model/nn/block.hpp"

#include "runtime/profiler.hpp"

#include "runtime/ops/elementwise.hpp"

namespace gcray::nn {

Block::Block(Store& store, const std::string& name, int channels, int mlp_ratio, int max_batch,
             int max_len)
    : store_(store), channels_(channels),
      norm1_(store, name + ".norm1", channels, max_batch * max_len),
      attn_(store, name + ".attn", channels, max_batch, max_len),
      norm2_(store, name + ".norm2", channels, max_batch * max_len),
      mlp_(store, name + ".mlp", channels, mlp_ratio * channels, max_batch * max_len) {
    label_ = scope_label(name);
    const std::size_t n = static_cast<std::size_t>(max_batch) * max_len * channels;
    mid_ = store.activation(name + ".mid", n);
    out_ = store.activation(name + ".out", n);
    d_norm_ = store.shared("grad.block_norm", n);
}

Tensor Block::forward(Context& ctx, const Tensor& x, int B, int T) {
    ProfileScope scope(ctx, label_);
    const int rows = B * T;
    const Tensor mid = store_.act(mid_, {rows, channels_});
    const Tensor out = store_.act(out_, {rows, channels_});
    ops::copy(ctx, mid, x);
    attn_.forward_into(ctx, mid, norm1_.forward(ctx, x, rows), B, T, 1.f);
    ops::copy(ctx, out, mid);
    mlp_.forward_into(ctx, out, norm2_.forward(ctx, mid, rows), rows, 1.f);
    return out;
}

void Block::backward(Context& ctx, const Tensor& d_res, const Tensor& x, int B, int T) {
    ProfileScope scope(ctx, label_);
    const int rows = B * T;
    const long n = static_cast<long>(rows) * channels_;
    const Tensor mid = store_.act(mid_, {rows, channels_});
    const Tensor d_norm = store_.act(d_norm_, {rows, channels_});
    mlp_.backward(ctx, d_norm, d_res, norm2_.output(rows), rows);
    norm2_.backward(ctx, d_norm, d_norm, mid, rows);
    ops::axpby(ctx, d_res, 1.f, d_res, 1.f, d_norm, n);
    attn_.backward(ctx, d_norm, d_res, norm1_.output(rows), B, T);
    norm1_.backward(ctx, d_norm, d_norm, x, rows);
    ops::axpby(ctx, d_res, 1.f, d_res, 1.f, d_norm, n);
}

double Block::forward_flops(int B, int T) const {
    return attn_.forward_flops(B, T) + mlp_.forward_flops(B * T);
}

CrossBlock::CrossBlock(Store& store, const std::string& name, int channels, int context_channels,
                       int mlp_ratio, int max_batch, int max_len, int max_context_len)
    : store_(store), channels_(channels), context_channels_(context_channels),
      norm_q_(store, name + ".norm_q", channels, max_batch * max_len),
      norm_kv_(store, name + ".norm_kv", context_channels, max_batch * max_context_len),
      attn_(store, name + ".attn", channels, context_channels, max_batch, max_len, max_context_len),
      norm2_(store, name + ".norm2", channels, max_batch * max_len),
      mlp_(store, name + ".mlp", channels, mlp_ratio * channels, max_batch * max_len) {
    label_ = scope_label(name);
    const std::size_t n = static_cast<std::size_t>(max_batch) * max_len * channels;
    mid_ = store.activation(name + ".mid", n);
    out_ = store.activation(name + ".out", n);
    d_norm_ = store.shared("grad.block_norm", n);
    d_norm_kv_ = store.shared("grad.block_norm_kv", static_cast<std::size_t>(max_batch) *
                                                        max_context_len * context_channels);
}

Tensor CrossBlock::forward(Context& ctx, const Tensor& x, const Tensor& context, int B, int T,
                           int Tk) {
    ProfileScope scope(ctx, label_);
    const int rows = B * T;
    const Tensor mid = store_.act(mid_, {rows, channels_});
    const Tensor out = store_.act(out_, {rows, channels_});
    ops::copy(ctx, mid, x);
    attn_.forward_into(ctx, mid, norm_q_.forward(ctx, x, rows),
                       norm_kv_.forward(ctx, context, B * Tk), B, T, Tk, 1.f);
    ops::copy(ctx, out, mid);
    mlp_.forward_into(ctx, out, norm2_.forward(ctx, mid, rows), rows, 1.f);
    return out;
}

void CrossBlock::backward(Context& ctx, const Tensor& d_res, const Tensor& d_context,
                          const Tensor& x, const Tensor& context, int B, int T, int Tk) {
    ProfileScope scope(ctx, label_);
    const int rows = B * T, ctx_rows = B * Tk;
    const long n = static_cast<long>(rows) * channels_;
    const Tensor mid = store_.act(mid_, {rows, channels_});
    const Tensor d_norm = store_.act(d_norm_, {rows, channels_});
    const Tensor d_norm_kv = store_.act(d_norm_kv_, {ctx_rows, context_channels_});
    mlp_.backward(ctx, d_norm, d_res, norm2_.output(rows), rows);
    norm2_.backward(ctx, d_norm, d_norm, mid, rows);
    ops::axpby(ctx, d_res, 1.f, d_res, 1.f, d_norm, n);
    attn_.backward(ctx, d_norm, d_norm_kv, d_res, norm_q_.output(rows), norm_kv_.output(ctx_rows),
                   B, T, Tk);
    norm_q_.backward(ctx, d_norm, d_norm, x, rows);
    ops::axpby(ctx, d_res, 1.f, d_res, 1.f, d_norm, n);
    norm_kv_.backward(ctx, d_norm_kv, d_norm_kv, context, ctx_rows);
    ops::axpby(ctx, d_context, 1.f, d_context, 1.f, d_norm_kv,
               static_cast<long>(ctx_rows) * context_channels_);
}

double CrossBlock::forward_flops(int B, int T, int Tk) const {
    return attn_.forward_flops(B, T, Tk) + mlp_.forward_flops(B * T);
}

} // namespace gcray::nn
