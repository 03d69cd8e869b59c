// AdamW over a Store's parameters with global gradient-norm clipping, all on the device: one
// sum of squares over the gradient arena, the clip factor as a device scalar, and one AdamW launch
// per group (matrices decay, the rest do not), so a step needs no host synchronisation.
#pragma once

#include "model/nn/store.hpp"
#include "runtime/ops/adamw.hpp"

namespace gcray::nn {

struct AdamWSettings {
    float lr = 3e-4f;
    float beta1 = 0.9f, beta2 = 0.999f, eps = 1e-8f;
    float weight_decay = 0.01f; // the decay group only
    float max_grad_norm = 1.f;  // <= 0: no clipping
};

class AdamW {
  public:
    // Plans its device scalars in `store` (before Store::allocate).
    explicit AdamW(Store& store);

    // One update with step number `step` (1-based, for the bias corrections).
    void step(Context& ctx, const AdamWSettings& settings, int step);
    // The gradient norm before clipping of the last step, [1] on the device.
    Tensor grad_norm_squared() const;

  private:
    Store& store_;
    Store::Slot sumsq_, factor_;
};

} // namespace gcray::nn
