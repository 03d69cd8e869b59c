// Multi-head attention layers (head dim 32, docs/model.md): self-attention with a fused qkv
// projection, and cross-attention whose keys and values come from another sequence of another
// width and length (the triplane queries reading all image tokens). Both on the fused kernels of
// runtime/ops/attention.hpp, which read q, k and v straight out of the projections.
#pragma once

#include "model/nn/linear.hpp"

#include <string>

namespace gcray::nn {

constexpr int kHeadDim = 32;

class SelfAttention {
  public:
    // `name.qkv` Linear(C, 3C) and `name.proj` Linear(C, C), for up to max_batch sequences of
    // up to max_len tokens.
    SelfAttention(Store& store, const std::string& name, int channels, int max_batch, int max_len);

    // out [B T, C] (+)= proj(attention(qkv(x))); beta = 1 adds to out (a residual stream).
    void forward_into(Context& ctx, const Tensor& out, const Tensor& x /* [B T, C] */, int B, int T,
                      float beta = 0.f);
    // d_x [B T, C] assigned (or added with accumulate_dx) from d_out [B T, C].
    void backward(Context& ctx, const Tensor& d_x, const Tensor& d_out, const Tensor& x, int B,
                  int T, bool accumulate_dx = false);
    double forward_flops(int B, int T) const;

  private:
    Store& store_;
    std::string label_;
    int channels_;
    Linear qkv_, proj_;
    Store::Slot attn_, lse_, d_attn_, d_qkv_;
};

class CrossAttention {
  public:
    // `name.q` Linear(Cq, Cq), `name.kv` Linear(Ckv, 2 Cq), `name.proj` Linear(Cq, Cq).
    CrossAttention(Store& store, const std::string& name, int q_channels, int kv_channels,
                   int max_batch, int max_q_len, int max_kv_len);

    // out [B Tq, Cq] (+)= proj(attention(q(x), kv(context))).
    void forward_into(Context& ctx, const Tensor& out, const Tensor& x /* [B Tq, Cq] */,
                      const Tensor& context /* [B Tk, Ckv] */, int B, int Tq, int Tk,
                      float beta = 0.f);
    // d_x [B Tq, Cq] and d_context [B Tk, Ckv] assigned (or added with accumulate).
    void backward(Context& ctx, const Tensor& d_x, const Tensor& d_context, const Tensor& d_out,
                  const Tensor& x, const Tensor& context, int B, int Tq, int Tk,
                  bool accumulate = false);
    double forward_flops(int B, int Tq, int Tk) const;

  private:
    Store& store_;
    std::string label_;
    int q_channels_, kv_channels_;
    Linear q_, kv_, proj_;
    Store::Slot attn_, lse_, d_attn_, d_q_, d_kv_;
};

} // namespace gcray::nn
