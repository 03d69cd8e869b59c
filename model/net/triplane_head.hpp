// The triplane head Φ (docs/model.md "Triplane head"): 3 Rq^2 learned query tokens cross-attend to
// all image tokens of a scene, then self-attend; a LayerNorm and a linear map give three C x Rq x
// Rq planes, bilinearly resampled to the R x R planes the SDF reads.
#pragma once

#include "model/net/config.hpp"
#include "model/nn/block.hpp"

#include <memory>
#include <vector>

namespace gcray::net {

class TriplaneHead {
  public:
    TriplaneHead(nn::Store& store, const ModelConfig& config, int max_batch);

    // F_I [B, M, We] (M = N L image tokens per scene) -> planes [B, 3, R, R, C].
    Tensor forward(Context& ctx, const Tensor& features, int B, int M);
    // Parameter gradients from d_planes [B, 3, R, R, C]; d_features [B, M, We] ACCUMULATES.
    void backward(Context& ctx, const Tensor& d_features, const Tensor& d_planes,
                  const Tensor& features, int B, int M);

    int queries() const { return queries_; }
    Tensor planes(int B) const {
        return store_.act(planes_, {B, 3, resolution_, resolution_, channels_});
    }
    double forward_flops(int B, int M) const;

  private:
    Tensor block_input(std::size_t i, int rows) const;
    nn::Store& store_;
    int width_, query_res_, queries_, channels_, resolution_, feature_width_, max_batch_;
    nn::Store::Slot query_param_, x0_, coarse_d_, d_res_;
    std::vector<std::unique_ptr<nn::CrossBlock>> cross_;
    std::vector<std::unique_ptr<nn::Block>> blocks_;
    nn::LayerNorm norm_;
    nn::Linear out_;
    nn::Store::Slot planes_;
};

} // namespace gcray::net
