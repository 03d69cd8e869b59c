// Elementwise ops on flat f32 tensors: fill, copy, axpby, mul, scale.
#pragma once

#include "runtime/context.hpp"

namespace gcray::ops {

// out[0:n] = value. n defaults to out.numel().
void fill(Context& ctx, const Tensor& out, float value, long n = -1);
// out[0:n] = in[0:n].
void copy(Context& ctx, const Tensor& out, const Tensor& in, long n = -1);
// out = alpha * a + beta * b over n elements (out may alias a or b).
void axpby(Context& ctx, const Tensor& out, float alpha, const Tensor& a, float beta,
           const Tensor& b, long n = -1);
// out = a * b over n elements (out may alias a or b).
void mul(Context& ctx, const Tensor& out, const Tensor& a, const Tensor& b, long n = -1);
// out = alpha * in over n elements (out may alias in).
void scale(Context& ctx, const Tensor& out, const Tensor& in, float alpha, long n = -1);

// The work-group size used for 1-D elementwise launches on this device.
std::size_t elementwise_local_size(const DeviceInfo& d);

} // namespace gcray::ops
