// The whole GCRayDiffusion network for training (docs/model.md): encoder -> triplane head -> SDF
// decoder, the forward noising, the SDF-conditioned denoiser, and the four losses, forward and
// backward, all on the device. One object plans every buffer for the largest batch it is built
// for; a step allocates nothing and reads nothing back (the losses stay on the device until the
// caller asks for them).
#pragma once

#include "model/diffusion/schedule.hpp"
#include "model/net/config.hpp"
#include "model/net/denoiser.hpp"
#include "model/net/encoder.hpp"
#include "model/net/sdf_decoder.hpp"
#include "model/net/triplane_head.hpp"
#include "model/nn/optimizer.hpp"

#include <memory>

namespace gcray::net {

// The largest batch the network plans for.
struct Limits {
    int batch = 8;         // B scenes
    int sdf_points = 1024; // Q L_sdf samples per scene
    int eik_points = 256;  // E L_eik points per scene
};

// The sizes of one batch: B scenes of N views, Q and E sample points per scene.
struct BatchSize {
    int B = 1, N = 2, Q = 1, E = 1;
};

// The inputs of a batch (docs/model.md "Inputs of a batch"), device views in the activation arena.
struct BatchTensors {
    Tensor images;     // [B N, I, I, 3] in [-1, 1]
    Tensor rays;       // [B M, 7] R_0
    Tensor fg;         // [B M] 1 = foreground ray
    Tensor t;          // [B] i32
    Tensor noise;      // [B M, 7]
    Tensor sdf_points; // [B, Q, 3]
    Tensor sdf_values; // [B, Q]
    Tensor eik_points; // [B, E, 3]
};

// Indices into losses().
enum LossIndex { kLossDiff = 0, kLossSdf, kLossEik, kLossSurf, kLossTotal, kLossCount };

class GCRayNet {
  public:
    GCRayNet(Context& ctx, const ModelConfig& config, Limits limits = {});

    const ModelConfig& config() const { return config_; }
    const Limits& limits() const { return limits_; }
    nn::Store& store() { return store_; }
    const nn::Store& store() const { return store_; }
    const diffusion::Schedule& schedule() const { return schedule_; }

    // Every parameter from `seed` (docs/model.md "Initialisation").
    void initialize(std::uint64_t seed);

    // Views of the input slots for this batch size (write them, then run forward).
    BatchTensors inputs(const BatchSize& s) const;
    // The losses [kLossCount] of the last forward, on the device.
    Tensor losses() const;

    // Inference pieces: encode() runs the encoder and triplane head on inputs(s).images; denoise()
    // runs the conditioning and the denoiser on rays_t(s) at the timesteps inputs(s).t and returns
    // R̂_0 [B M, 7] (a view of the network's slots, valid until the next call).
    void encode(Context& ctx, const BatchSize& s);
    Tensor rays_t(const BatchSize& s) const;
    Tensor denoise(Context& ctx, const BatchSize& s);

    // Forward pass and losses for the batch in inputs(s).
    void forward(Context& ctx, const BatchSize& s);
    // Gradients of losses()[kLossTotal] into the store's gradient arena (accumulated: zero them
    // first, e.g. ops::fill(ctx, store().grads_flat(), 0)).
    void backward(Context& ctx, const BatchSize& s);

    // Intermediates of the last forward (the PyTorch comparison dumps them).
    Tensor image_features(const BatchSize& s) const; // F_I [B, M, We]
    Tensor planes(const BatchSize& s) const;         // [B, 3, R, R, C]
    Tensor cond_sdf(const BatchSize& s) const;       // [B, M]
    Tensor cond_feat(const BatchSize& s) const;      // [B, M, Cf]
    Tensor output(const BatchSize& s) const;         // the denoiser's [B, M, 7]
    Tensor r0_hat(const BatchSize& s) const;         // R̂_0 [B, M, 7]

    // One training step: zero the gradients, forward, backward, clip and AdamW (`step` 1-based).
    // Enqueues only: no allocation, no host synchronisation.
    void train_step(Context& ctx, const BatchSize& s, const nn::AdamWSettings& settings, int step);
    nn::AdamW& optimizer() { return *optimizer_; }

    // Multiply-adds x 2 of one forward at this size, the layers' GEMMs, attention and the SDF
    // decoder at every point it is evaluated at (the backward is about twice that).
    double forward_flops(const BatchSize& s) const;
    int tokens_per_view() const { return encoder_->tokens_per_view(); }

    // The pieces, for inference (model/diffusion/sampler).
    Encoder& encoder() { return *encoder_; }
    TriplaneHead& head() { return *head_; }
    SdfDecoder& sdf() { return *sdf_; }
    Denoiser& denoiser() { return *denoiser_; }

  private:
    void check(const BatchSize& s) const;
    ModelConfig config_;
    Limits limits_;
    diffusion::Schedule schedule_;
    nn::Store store_;
    std::unique_ptr<Encoder> encoder_;
    std::unique_ptr<TriplaneHead> head_;
    std::unique_ptr<SdfDecoder> sdf_;
    std::unique_ptr<Denoiser> denoiser_;
    std::unique_ptr<nn::AdamW> optimizer_;
    std::unique_ptr<SdfQuery> q_sdf_, q_eik_, q_cond_, q_surf_;
    int cf_ = 0;
    // Inputs, intermediates and gradients (nn::Store slots).
    nn::Store::Slot images_, rays_, fg_, t_, noise_, sdf_points_, sdf_values_, eik_points_;
    nn::Store::Slot sqrt_abar_, sqrt_1m_abar_, inv_sqrt_abar_, eps_to_x0_, loss_weights_;
    nn::Store::Slot coef_a_, coef_s_, coef_inv_, coef_e2x_, rays_t_, ends_t_, zeros_sdf_,
        zeros_feat_, r0_hat_, ends_0_, diff_, sdf_resid_, eik6_, losses_, wsum_sdf_, wsum_surf_;
    nn::Store::Slot d_features_, d_planes_, d_out_, d_r0_, d_ends_, d_surf_, d_cond_sdf_,
        d_cond_feat_, d_sdf_, d_eik6_;
};

} // namespace gcray::net
