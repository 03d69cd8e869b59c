// Pointwise activations (kernels/activation.cl), forward and backward. Backwards take the
// pre-activation input and assign d_in = d_out * f'(in) (activation-gradient convention). Every
// output may alias its inputs.
#pragma once

#include "runtime/context.hpp"

namespace gcray::ops {

// Tunables of kernels/activation.cl.
struct ActivationParams {
    int vec = 8;    // floats per work-item (vector math): 1, 2, 4, 8 or 16
    int local = 64; // work-items per work-group
};

// This device's defaults (vendor -> architecture -> device lookup).
ActivationParams activation_params(const DeviceInfo& d);

enum class Activation {
    gelu,     // 0.5 x (1 + tanh(sqrt(2/pi) (x + 0.044715 x^3))), as the GEMM epilogue
    silu,     // x * sigmoid(x)
    softplus, // log(1 + exp(beta x)) / beta
};
const char* activation_name(Activation a);

// out[0:n] = f(in[0:n]); n < 0: out.numel(). beta is softplus's sharpness (> 0), unused otherwise.
void activation_forward(Context& ctx, Activation a, const Tensor& out, const Tensor& in,
                        long n = -1, float beta = 1.f);
// d_in[0:n] = d_out * f'(in).
void activation_backward(Context& ctx, Activation a, const Tensor& d_in, const Tensor& d_out,
                         const Tensor& in, long n = -1, float beta = 1.f);
// Both with explicit tunables.
void activation_forward(Context& ctx, Activation a, const Tensor& out, const Tensor& in, long n,
                        float beta, const ActivationParams& params);
void activation_backward(Context& ctx, Activation a, const Tensor& d_in, const Tensor& d_out,
                         const Tensor& in, long n, float beta, const ActivationParams& params);

// Shorthands.
inline void gelu_forward(Context& ctx, const Tensor& out, const Tensor& in, long n = -1) {
    activation_forward(ctx, Activation::gelu, out, in, n);
}
inline void gelu_backward(Context& ctx, const Tensor& d_in, const Tensor& d_out, const Tensor& in,
                          long n = -1) {
    activation_backward(ctx, Activation::gelu, d_in, d_out, in, n);
}
inline void silu_forward(Context& ctx, const Tensor& out, const Tensor& in, long n = -1) {
    activation_forward(ctx, Activation::silu, out, in, n);
}
inline void silu_backward(Context& ctx, const Tensor& d_in, const Tensor& d_out, const Tensor& in,
                          long n = -1) {
    activation_backward(ctx, Activation::silu, d_in, d_out, in, n);
}
inline void softplus_forward(Context& ctx, const Tensor& out, const Tensor& in, float beta = 1.f,
                             long n = -1) {
    activation_forward(ctx, Activation::softplus, out, in, n, beta);
}
inline void softplus_backward(Context& ctx, const Tensor& d_in, const Tensor& d_out,
                              const Tensor& in, float beta = 1.f, long n = -1) {
    activation_backward(ctx, Activation::softplus, d_in, d_out, in, n, beta);
}

} // namespace gcray::ops
