// The SDF decoder D of F_θ (docs/model.md "SDF decoder") on the fused triplane + MLP kernels of
// runtime/ops/sdf.hpp. Its parameters are one flat block in the kernels' layout (each layer's
// weights [in, out] then bias); the checkpoint names them as PyTorch's Linear layers
// (`sdf.layers.i.weight` [out, in], transposed on the way out and in).
//
// F_θ is evaluated at several point sets per step (the L_sdf samples, the L_eik stencils, the ray
// endpoints of the conditioning and of L_surf); each is an SdfQuery with its own output slots.
#pragma once

#include "model/net/config.hpp"
#include "model/nn/store.hpp"
#include "runtime/ops/sdf.hpp"

#include <string>

namespace gcray::net {

ops::SdfDesc sdf_desc(const ModelConfig& c, int batch);

class SdfDecoder {
  public:
    SdfDecoder(nn::Store& store, const ModelConfig& config);
    ops::SdfDesc desc(int batch) const { return sdf_desc(config_, batch); }
    Tensor params() const { return store_.param(params_); }
    Tensor grads() const { return store_.grad(params_); }
    int feature_width() const;
    // Fills the block with PyTorch's default Linear initialisation's shape (Xavier-uniform
    // weights, zero biases), from `seed`; Store::initialize leaves the block to this.
    void initialize(std::uint64_t seed);
    nn::Store& store() const { return store_; }

  private:
    nn::Store& store_;
    ModelConfig config_;
    nn::Store::Slot params_;
};

class SdfQuery {
  public:
    // Up to max_points points per scene for up to max_batch scenes; with_features also returns
    // the looked-up features (the denoiser's conditioning).
    SdfQuery(SdfDecoder& decoder, const std::string& name, int max_batch, int max_points,
             bool with_features);

    // sdf [B, P] (and features [B, P, Cf]) of points [B, P, 3] in planes [B, 3, R, R, C].
    Tensor forward(Context& ctx, const Tensor& points, const Tensor& planes, int B, int P);
    Tensor sdf(int B, int P) const;
    Tensor features(int B, int P) const;
    // From d_sdf [B, P] (and d_features [B, P, Cf] or null): d_points [B, P, 3] assigned when
    // non-null, d_planes [B, 3, R, R, C] ACCUMULATED, the decoder's gradients accumulated.
    void backward(Context& ctx, const Tensor* d_points, const Tensor& d_planes, const Tensor& d_sdf,
                  const Tensor* d_features, const Tensor& points, const Tensor& planes, int B,
                  int P);

  private:
    SdfDecoder& decoder_;
    std::string name_;
    int max_batch_, max_points_;
    bool with_features_;
    nn::Store::Slot sdf_, features_;
};

} // namespace gcray::net
