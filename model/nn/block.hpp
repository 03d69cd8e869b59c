// Pre-LN transformer blocks (docs/model.md): the self-attention Block
//   x = x + attn(norm1(x)); x = x + mlp(norm2(x))
// and the CrossBlock of the triplane head, whose attention reads another sequence:
//   x = x + attn(norm_q(x), norm_kv(context)); x = x + mlp(norm2(x)).
#pragma once

#include "model/nn/attention.hpp"
#include "model/nn/layernorm.hpp"
#include "model/nn/mlp.hpp"

#include <string>

namespace gcray::nn {

class Block {
  public:
    Block(Store& store, const std::string& name, int channels, int mlp_ratio, int max_batch,
          int max_len);

    // This block's output [B T, C] (its own slot) from x [B T, C].
    Tensor forward(Context& ctx, const Tensor& x, int B, int T);
    // d_res [B T, C]: on entry the gradient wrt the block's output, on return wrt its input x
    // (updated in place: the residual stream's gradient flows through every block in one buffer).
    void backward(Context& ctx, const Tensor& d_res, const Tensor& x, int B, int T);
    Tensor output(int rows) const { return store_.act(out_, {rows, channels_}); }
    double forward_flops(int B, int T) const;

  private:
    Store& store_;
    std::string label_;
    int channels_;
    LayerNorm norm1_;
    SelfAttention attn_;
    LayerNorm norm2_;
    Mlp mlp_;
    Store::Slot mid_, out_, d_norm_;
};

class CrossBlock {
  public:
    CrossBlock(Store& store, const std::string& name, int channels, int context_channels,
               int mlp_ratio, int max_batch, int max_len, int max_context_len);

    Tensor forward(Context& ctx, const Tensor& x /* [B T, C] */,
                   const Tensor& context /* [B Tk, Ck] */, int B, int T, int Tk);
    // d_res as in Block; d_context [B Tk, Ck] ACCUMULATES (the image tokens feed several users).
    void backward(Context& ctx, const Tensor& d_res, const Tensor& d_context, const Tensor& x,
                  const Tensor& context, int B, int T, int Tk);
    Tensor output(int rows) const { return store_.act(out_, {rows, channels_}); }
    double forward_flops(int B, int T, int Tk) const;

  private:
    Store& store_;
    std::string label_;
    int channels_, context_channels_;
    LayerNorm norm_q_, norm_kv_;
    CrossAttention attn_;
    LayerNorm norm2_;
    Mlp mlp_;
    Store::Slot mid_, out_, d_norm_, d_norm_kv_;
};

} // namespace gcray::nn
