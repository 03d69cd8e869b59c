// The AdamW update over a flat parameter arena (kernels/adamw.cl): one kernel reading param, grad,
// m, v; decoupled weight decay; bias correction from the step number; an optional device scalar
// multiplied into the gradient (the clipping factor from reduce.hpp), so no host sync is needed.
#pragma once

#include "runtime/context.hpp"

namespace gcray::ops {

struct AdamWConfig {
    float lr = 1e-3f;
    float beta1 = 0.9f;
    float beta2 = 0.999f;
    float eps = 1e-8f;
    float weight_decay = 0.f; // decoupled: param -= lr * weight_decay * param
    int step = 1;             // 1-based step number, for the bias corrections 1 - beta^step
    Tensor grad_scale;        // [1] or empty: when set, the gradient is multiplied by grad_scale[0]
};

// Tunables of kernels/adamw.cl.
struct AdamWParams {
    int vec = 8;    // floats per work-item: 1, 2, 4, 8 or 16
    int local = 64; // work-items per work-group
};

// This device's defaults (vendor -> architecture -> device lookup).
AdamWParams adamw_params(const DeviceInfo& d);

// For i < n (n < 0: param.numel()), with g = grad[i] * (grad_scale ? grad_scale[0] : 1):
//   m = beta1 m + (1 - beta1) g;  v = beta2 v + (1 - beta2) g^2
//   param -= lr * ((m / (1 - beta1^step)) / (sqrt(v / (1 - beta2^step)) + eps)
//                  + weight_decay * param)
// Parameters that must not decay (biases, norms) take a second call on their sub-range.
void adamw_step(Context& ctx, const Tensor& param, // [n] updated
                const Tensor& grad,                // [n]
                const Tensor& m,                   // [n] first moment, zero before step 1
                const Tensor& v,                   // [n] second moment, zero before step 1
                const AdamWConfig& config, long n = -1);
void adamw_step(Context& ctx, const Tensor& param, const Tensor& grad, const Tensor& m,
                const Tensor& v, const AdamWConfig& config, long n, const AdamWParams& params);

} // namespace gcray::ops
