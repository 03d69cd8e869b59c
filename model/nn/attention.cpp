// Self- and cross-attention layers (attention.hpp).
#include "model/nn/attention.hpp"

#include "runtime/error.hpp"
#include "runtime/ops/attention.hpp"
#include "runtime/profiler.hpp"

namespace gcray::nn {

namespace {

int heads_of(int channels, const std::string& name) {
    if (channels % kHeadDim != 0)
        throw InvalidArgument("nn attention '" + name + "': width " + std::to_string(channels) +
                              " is not a multiple of the head dim 32");
    return channels / kHeadDim;
}

// q, k, v inside one fused [B T, 3C] projection.
ops::AttentionDesc self_desc(int B, int T, int C) {
    ops::AttentionDesc d;
    d.batch = B;
    d.heads = C / kHeadDim;
    d.q_len = d.kv_len = T;
    d.head_dim = kHeadDim;
    d.q_token_stride = d.k_token_stride = d.v_token_stride = 3 * C;
    d.k_offset = C;
    d.v_offset = 2 * C;
    return d;
}

// q [B Tq, Cq]; k and v inside one fused [B Tk, 2 Cq] projection.
ops::AttentionDesc cross_desc(int B, int Tq, int Tk, int Cq) {
    ops::AttentionDesc d;
    d.batch = B;
    d.heads = Cq / kHeadDim;
    d.q_len = Tq;
    d.kv_len = Tk;
    d.head_dim = kHeadDim;
    d.k_token_stride = d.v_token_stride = 2 * Cq;
    d.v_offset = Cq;
    return d;
}

} // namespace

SelfAttention::SelfAttention(Store& store, const std::string& name, int channels, int max_batch,
                             int max_len)
    : store_(store), channels_(channels),
      qkv_(store, name + ".qkv", channels, 3 * channels, max_batch * max_len),
      proj_(store, name + ".proj", channels, channels, max_batch * max_len) {
    label_ = scope_label(name);
    const int heads = heads_of(channels, name);
    const std::size_t rows = static_cast<std::size_t>(max_batch) * max_len;
    attn_ = store.activation(name + ".attn", rows * channels);
    lse_ = store.activation(name + ".lse", static_cast<std::size_t>(max_batch) * heads * max_len);
    d_attn_ = store.shared("grad.attn", rows * channels);
    d_qkv_ = store.shared("grad.qkv", rows * 3 * channels);
    store.need_workspace(
        ops::attention_workspace_elements(self_desc(max_batch, max_len, channels)));
}

void SelfAttention::forward_into(Context& ctx, const Tensor& out, const Tensor& x, int B, int T,
                                 float beta) {
    ProfileScope scope(ctx, label_);
    const int rows = B * T, C = channels_;
    const Tensor qkv = qkv_.forward(ctx, x, rows);
    const Tensor attn = store_.act(attn_, {rows, C});
    ops::attention_forward(ctx, self_desc(B, T, C), attn, store_.act(lse_, {B, C / kHeadDim, T}),
                           qkv, qkv, qkv, nullptr);
    proj_.forward_into(ctx, out, attn, rows, beta);
}

void SelfAttention::backward(Context& ctx, const Tensor& d_x, const Tensor& d_out, const Tensor& x,
                             int B, int T, bool accumulate_dx) {
    ProfileScope scope(ctx, label_);
    const int rows = B * T, C = channels_;
    const Tensor attn = store_.act(attn_, {rows, C});
    const Tensor d_attn = store_.act(d_attn_, {rows, C});
    proj_.backward(ctx, &d_attn, d_out, attn, rows);
    const ops::AttentionDesc d = self_desc(B, T, C);
    const Tensor qkv = qkv_.output(rows);
    const Tensor d_qkv = store_.act(d_qkv_, {rows, 3 * C});
    ops::AttentionWorkspace ws{store_.workspace(ops::attention_workspace_elements(d))};
    ops::attention_backward(ctx, d, d_qkv, d_qkv, d_qkv, ws, d_attn, qkv, qkv, qkv, nullptr, attn,
                            store_.act(lse_, {B, C / kHeadDim, T}));
    qkv_.backward(ctx, &d_x, d_qkv, x, rows, accumulate_dx);
}

double SelfAttention::forward_flops(int B, int T) const {
    const int rows = B * T;
    return qkv_.forward_flops(rows) + proj_.forward_flops(rows) + 4.0 * B * T * T * channels_;
}

CrossAttention::CrossAttention(Store& store, const std::string& name, int q_channels,
                               int kv_channels, int max_batch, int max_q_len, int max_kv_len)
    : store_(store), q_channels_(q_channels), kv_channels_(kv_channels),
      q_(store, name + ".q", q_channels, q_channels, max_batch * max_q_len),
      kv_(store, name + ".kv", kv_channels, 2 * q_channels, max_batch * max_kv_len),
      proj_(store, name + ".proj", q_channels, q_channels, max_batch * max_q_len) {
    label_ = scope_label(name);
    const int heads = heads_of(q_channels, name);
    const std::size_t q_rows = static_cast<std::size_t>(max_batch) * max_q_len;
    const std::size_t kv_rows = static_cast<std::size_t>(max_batch) * max_kv_len;
    attn_ = store.activation(name + ".attn", q_rows * q_channels);
    lse_ = store.activation(name + ".lse", q_rows * heads);
    d_attn_ = store.shared("grad.attn", q_rows * q_channels);
    d_q_ = store.shared("grad.cross_q", q_rows * q_channels);
    d_kv_ = store.shared("grad.cross_kv", kv_rows * 2 * q_channels);
    store.need_workspace(ops::attention_workspace_elements(
        cross_desc(max_batch, max_q_len, max_kv_len, q_channels)));
}

void CrossAttention::forward_into(Context& ctx, const Tensor& out, const Tensor& x,
                                  const Tensor& context, int B, int Tq, int Tk, float beta) {
    ProfileScope scope(ctx, label_);
    const int C = q_channels_;
    const Tensor q = q_.forward(ctx, x, B * Tq);
    const Tensor kv = kv_.forward(ctx, context, B * Tk);
    const Tensor attn = store_.act(attn_, {B * Tq, C});
    ops::attention_forward(ctx, cross_desc(B, Tq, Tk, C), attn,
                           store_.act(lse_, {B, C / kHeadDim, Tq}), q, kv, kv, nullptr);
    proj_.forward_into(ctx, out, attn, B * Tq, beta);
}

void CrossAttention::backward(Context& ctx, const Tensor& d_x, const Tensor& d_context,
                              const Tensor& d_out, const Tensor& x, const Tensor& context, int B,
                              int Tq, int Tk, bool accumulate) {
    ProfileScope scope(ctx, label_);
    const int C = q_channels_;
    const Tensor attn = store_.act(attn_, {B * Tq, C});
    const Tensor d_attn = store_.act(d_attn_, {B * Tq, C});
    proj_.backward(ctx, &d_attn, d_out, attn, B * Tq);
    const ops::AttentionDesc d = cross_desc(B, Tq, Tk, C);
    const Tensor q = q_.output(B * Tq), kv = kv_.output(B * Tk);
    const Tensor d_q = store_.act(d_q_, {B * Tq, C});
    const Tensor d_kv = store_.act(d_kv_, {B * Tk, 2 * C});
    ops::AttentionWorkspace ws{store_.workspace(ops::attention_workspace_elements(d))};
    ops::attention_backward(ctx, d, d_q, d_kv, d_kv, ws, d_attn, q, kv, kv, nullptr, attn,
                            store_.act(lse_, {B, C / kHeadDim, Tq}));
    q_.backward(ctx, &d_x, d_q, x, B * Tq, accumulate);
    kv_.backward(ctx, &d_context, d_kv, context, B * Tk, accumulate);
}

double CrossAttention::forward_flops(int B, int Tq, int Tk) const {
    return q_.forward_flops(B * Tq) + kv_.forward_flops(B * Tk) + proj_.forward_flops(B * Tq) +
           4.0 * B * Tq * Tk * q_channels_;
}

} // namespace gcray::nn
