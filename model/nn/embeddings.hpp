// Embeddings of the model's inputs (docs/model.md): the fixed 2-D sin-cos patch positions, the
// ViT patch embedding with the view-0 marker, and the sinusoidal timestep embedding + MLP that
// conditions the DiT blocks.
#pragma once

#include "model/nn/linear.hpp"

#include <string>
#include <vector>

namespace gcray::nn {

// [S*S, width] positions of an S x S patch grid, row-major (sy, sx): MAE's 2-D sin-cos,
// [sin(sx w), cos(sx w), sin(sy w), cos(sy w)] with w_k = 10000^(-k / q), q = width / 4.
std::vector<float> sincos_2d_positions(int grid, int width);
// [steps, width] sinusoidal timestep features (DiT's): [cos(t w), sin(t w)], w_k = e^(-ln(1e4)
// k/h).
std::vector<float> timestep_frequencies(int steps, int width);

// x = proj(patches) + pos[token % L] + view_embed[view == 0] for the tokens of B scenes of N
// views each (token order (b, n, patch)). `name.proj` Linear(in, width) and
// `view_embed.weight` [2, width] live under the names given.
class PatchEmbedding {
  public:
    PatchEmbedding(Store& store, const std::string& proj_name, const std::string& view_name, int in,
                   int width, int grid, int max_batch, int max_views);

    // patches [B N L, in] -> tokens [B N L, width] (this layer's slot).
    Tensor forward(Context& ctx, const Tensor& patches, int B, int N);
    // d_patches [B N L, in] assigned when non-null; parameter gradients accumulate.
    void backward(Context& ctx, const Tensor* d_patches, const Tensor& d_tokens,
                  const Tensor& patches, int B, int N);
    double forward_flops(int B, int N) const {
        return proj_.forward_flops(B * N * tokens_per_view_);
    }
    Tensor output(int rows) const { return store_.act(out_, {rows, width_}); }

  private:
    Store& store_;
    std::string label_;
    int width_, tokens_per_view_, max_batch_, max_views_;
    Linear proj_;
    Store::Slot view_embed_, pos_, marker_, out_;
    std::vector<Store::Slot> view_index_; // per N: [max_batch N L] i32 = (view == 0)
};

// c = SiLU(fc2(SiLU(fc1(freq(t))))) [B, width]: the DiT conditioning vector (the outer SiLU is
// DiT's adaLN input nonlinearity, applied once here since every block reads the same c).
class TimestepEmbedding {
  public:
    TimestepEmbedding(Store& store, const std::string& name, int width, int steps, int max_batch);

    // t [B] i32 (0 <= t < steps) -> c [B, width] (this layer's slot).
    Tensor forward(Context& ctx, const Tensor& t, int B);
    // Parameter gradients from d_c [B, width].
    void backward(Context& ctx, const Tensor& d_c, int B);
    double forward_flops(int B) const { return fc1_.forward_flops(B) + fc2_.forward_flops(B); }
    Tensor output(int B) const { return store_.act(c_, {B, width_}); }

  private:
    Store& store_;
    std::string label_;
    int width_, steps_;
    Linear fc1_, fc2_;
    Store::Slot table_, freq_, h1_, temb_, c_, d_h_;
};

} // namespace gcray::nn
