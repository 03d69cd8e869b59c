// The SDF-conditioned ray denoiser g_φ (docs/model.md "Denoiser"): per ray token the noisy ray,
// the image feature of its patch, F_θ at the ray's endpoint (SDF value and triplane feature) and
// the patch's NDC go through one linear layer; DiT blocks with adaLN-Zero on the timestep attend
// over all N L tokens of a scene; a final adaLN layer outputs 7 numbers per ray (R̂_0 or ε̂).
#pragma once

#include "model/net/config.hpp"
#include "model/nn/concat_linear.hpp"
#include "model/nn/dit_block.hpp"
#include "model/nn/embeddings.hpp"

#include <memory>
#include <vector>

namespace gcray::net {

struct DenoiserInputs {
    Tensor rays;      // [B M, 7] noisy rays R_t
    Tensor features;  // [B M, We] F_I
    Tensor cond_sdf;  // [B M, 1] F_θ(e(R_t)) (zeros without SDF conditioning)
    Tensor cond_feat; // [B M, Cf] the triplane feature at e(R_t)
    Tensor t;         // [B] i32 timesteps
};

struct DenoiserGradients {
    Tensor features;  // [B M, We] ACCUMULATED (the image features feed the triplane head too)
    Tensor cond_sdf;  // [B M, 1] assigned, or empty
    Tensor cond_feat; // [B M, Cf] assigned, or empty
};

class Denoiser {
  public:
    Denoiser(nn::Store& store, const ModelConfig& config, int feature_width, int max_batch);

    // out [B M, 7] (this network's slot), M = N L tokens per scene.
    Tensor forward(Context& ctx, const DenoiserInputs& in, int B, int N);
    // Parameter gradients from d_out [B M, 7], and the input gradients asked for.
    void backward(Context& ctx, const DenoiserGradients& d_in, const Tensor& d_out,
                  const DenoiserInputs& in, int B, int N);
    double forward_flops(int B, int N) const;
    Tensor output(int rows) const { return final_.output(rows); }

  private:
    Tensor block_input(std::size_t i, int rows) const;
    nn::Store& store_;
    int width_, feature_width_, tokens_per_view_, max_batch_, max_views_;
    nn::ConcatLinear input_;
    nn::TimestepEmbedding t_embed_;
    std::vector<std::unique_ptr<nn::DiTBlock>> blocks_;
    nn::DiTFinalLayer final_;
    nn::Store::Slot ndc_, d_res_, d_c_, d_scratch_;
};

// [L, 2] patch-centre NDC of an S x S grid, row-major: ((sx + 0.5) / S * 2 - 1, (sy + ...)).
std::vector<float> patch_ndc(int grid);

} // namespace gcray::net
