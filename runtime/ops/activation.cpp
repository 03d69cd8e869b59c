// Launchers for kernels/activation.cl: argument checks, per-device tunables, launch geometry.
#include "runtime/ops/activation.hpp"

#include "runtime/tunables.hpp"

#include <climits>
#include <cmath>
#include <string>

namespace gcray::ops {
namespace {

std::size_t checked_count(const Tensor& out, long n, float beta, const ActivationParams& p,
                          const DeviceInfo& d, const std::string& op) {
    if (p.vec != 1 && p.vec != 2 && p.vec != 4 && p.vec != 8 && p.vec != 16)
        throw InvalidArgument(op + ": vec must be 1, 2, 4, 8 or 16, got " + std::to_string(p.vec));
    if (p.local < 1 || static_cast<std::size_t>(p.local) > d.max_work_group_size)
        throw InvalidArgument(op + ": local " + std::to_string(p.local) +
                              " is outside the device's work-group limit");
    if (!(beta > 0.f) || !std::isfinite(beta))
        throw InvalidArgument(op + ": beta must be finite and > 0, got " + std::to_string(beta));
    const std::size_t elems = n < 0 ? out.numel() : static_cast<std::size_t>(n);
    if (elems > static_cast<std::size_t>(INT_MAX) - 16)
        throw InvalidArgument(op + ": " + std::to_string(elems) +
                              " elements exceed the 32-bit index range of the kernel");
    return elems;
}

const Kernel& kernel(Context& ctx, Activation a, const char* pass, const ActivationParams& p) {
    return ctx.kernel("activation", std::string(activation_name(a)) + pass,
                      Defines().set("ACT_VEC", p.vec).list());
}

Range items(std::size_t n, const ActivationParams& p) {
    return Range((n + static_cast<std::size_t>(p.vec) - 1) / static_cast<std::size_t>(p.vec));
}

} // namespace

ActivationParams activation_params(const DeviceInfo& d) {
    const ActivationParams cpu{8, 64};
    const ActivationParams gpu{4, 256};
    return lookup_defaults<ActivationParams>(d,
                                             {
                                                 {"pocl", "", "", cpu},
                                                 {"pocl", "avx512", "", {16, 64}},
                                                 {"nvidia", "", "", gpu},
                                                 {"amd", "", "", gpu},
                                                 {"intel", "", "", gpu},
                                             },
                                             d.is_cpu() ? cpu : gpu);
}

const char* activation_name(Activation a) {
    switch (a) {
    case Activation::gelu:
        return "gelu";
    case Activation::silu:
        return "silu";
    case Activation::softplus:
        return "softplus";
    }
    throw InvalidArgument("activation: unknown activation kind");
}

void activation_forward(Context& ctx, Activation a, const Tensor& out, const Tensor& in, long n,
                        float beta) {
    activation_forward(ctx, a, out, in, n, beta, activation_params(ctx.device()));
}

void activation_backward(Context& ctx, Activation a, const Tensor& d_in, const Tensor& d_out,
                         const Tensor& in, long n, float beta) {
    activation_backward(ctx, a, d_in, d_out, in, n, beta, activation_params(ctx.device()));
}

void activation_forward(Context& ctx, Activation a, const Tensor& out, const Tensor& in, long n,
                        float beta, const ActivationParams& p) {
    const std::string op = std::string(activation_name(a)) + "_forward";
    const std::size_t elems = checked_count(out, n, beta, p, ctx.device(), op);
    require_elements(out, elems, DType::f32, op.c_str(), "out");
    require_elements(in, elems, DType::f32, op.c_str(), "in");
    ctx.launch(kernel(ctx, a, "_forward", p), items(elems, p),
               Range(static_cast<std::size_t>(p.local)), out, in, static_cast<int>(elems), beta);
}

void activation_backward(Context& ctx, Activation a, const Tensor& d_in, const Tensor& d_out,
                         const Tensor& in, long n, float beta, const ActivationParams& p) {
    const std::string op = std::string(activation_name(a)) + "_backward";
    const std::size_t elems = checked_count(d_in, n, beta, p, ctx.device(), op);
    require_elements(d_in, elems, DType::f32, op.c_str(), "d_in");
    require_elements(d_out, elems, DType::f32, op.c_str(), "d_out");
    require_elements(in, elems, DType::f32, op.c_str(), "in");
    ctx.launch(kernel(ctx, a, "_backward", p), items(elems, p),
               Range(static_cast<std::size_t>(p.local)), d_in, d_out, in, static_cast<int>(elems),
               beta);
}

} // namespace gcray::ops
