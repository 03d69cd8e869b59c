// The image encoder (docs/model.md "Encoder"): an optional 3x3 convolution stem, 8x8 patches
// embedded with 2-D sin-cos positions and the view-0 marker, ViT blocks over each image, and a
// final LayerNorm: the per-patch image features F_I.
#pragma once

#include "model/net/config.hpp"
#include "model/nn/block.hpp"
#include "model/nn/embeddings.hpp"

#include <memory>
#include <vector>

namespace gcray::net {

class Encoder {
  public:
    Encoder(nn::Store& store, const ModelConfig& config, int max_batch);

    // images [B N, I, I, 3] in [-1, 1] -> F_I [B N L, We] (L = (I / P)^2 tokens per image).
    Tensor forward(Context& ctx, const Tensor& images, int B, int N);
    // Parameter gradients from d_features [B N L, We] (read only; the images are not needed:
    // forward() saved the patches and the stem's unfolded columns).
    void backward(Context& ctx, const Tensor& d_features, int B, int N);

    int width() const { return width_; }
    Tensor output(int rows) const { return norm_.output(rows); }
    int tokens_per_view() const { return tokens_; }
    double forward_flops(int B, int N) const;

  private:
    Tensor embed_output(int rows) const;
    int channels() const { return stem_channels_ > 0 ? stem_channels_ : 3; }
    nn::Store& store_;
    int image_, patch_, grid_, tokens_, width_, stem_channels_, max_batch_, max_views_;
    std::unique_ptr<nn::Linear> stem_; // the 3x3 convolution as a GEMM over im2col columns
    nn::PatchEmbedding embed_;
    std::vector<std::unique_ptr<nn::Block>> blocks_;
    nn::LayerNorm norm_;
    nn::Store::Slot cols_, patches_, d_res_, d_patches_, d_stem_;
};

} // namespace gcray::net
