// DiT blocks with adaLN-Zero on the timestep (docs/model.md): the denoiser's blocks and its final
// layer. The conditioning c = SiLU(temb) [B, C] is shared by every block; each block projects it
// to its own six modulation vectors (`adaLN`, zero-initialised, so every block starts as the
// identity and the final layer outputs zeros).
#pragma once

#include "model/nn/attention.hpp"
#include "model/nn/layernorm.hpp"
#include "model/nn/mlp.hpp"

#include <string>

namespace gcray::nn {

class DiTBlock {
  public:
    DiTBlock(Store& store, const std::string& name, int channels, int mlp_ratio, int max_batch,
             int max_len);

    // The block's output [B T, C] (its own slot) from x [B T, C] and c [B, C].
    Tensor forward(Context& ctx, const Tensor& x, const Tensor& c, int B, int T);
    // d_res as in nn::Block (in place: output gradient in, input gradient out); d_c [B, C]
    // ACCUMULATES (every block reads the same c).
    void backward(Context& ctx, const Tensor& d_res, const Tensor& d_c, const Tensor& x,
                  const Tensor& c, int B, int T);
    Tensor output(int rows) const { return store_.act(out_, {rows, channels_}); }
    double forward_flops(int B, int T) const;

  private:
    Store& store_;
    std::string label_;
    int channels_;
    Linear ada_;
    LayerNorm norm1_;
    SelfAttention attn_;
    LayerNorm norm2_;
    Mlp mlp_;
    Store::Slot h1_, a_, mid_, h2_, out_, d_ada_, d_a_, d_h_;
};

// out = linear(norm(x) * (1 + scale) + shift), (shift, scale) = adaLN(c): the denoiser's head.
class DiTFinalLayer {
  public:
    DiTFinalLayer(Store& store, const std::string& name, int channels, int out_channels,
                  int max_batch, int max_len);

    Tensor forward(Context& ctx, const Tensor& x /* [B T, C] */, const Tensor& c /* [B, C] */,
                   int B, int T);
    // d_x [B T, C] assigned from d_out [B T, out]; d_c [B, C] accumulates.
    void backward(Context& ctx, const Tensor& d_x, const Tensor& d_c, const Tensor& d_out,
                  const Tensor& x, const Tensor& c, int B, int T);
    double forward_flops(int B, int T) const;
    Tensor output(int rows) const { return linear_.output(rows); }

  private:
    Store& store_;
    std::string label_;
    int channels_, out_channels_;
    Linear ada_;
    LayerNorm norm_;
    Linear linear_;
    Store::Slot h_, d_ada_, d_h_;
};

} // namespace gcray::nn
