// Launcher for kernels/adamw.cl: argument checks, bias corrections, launch geometry.
#include "runtime/ops/adamw.hpp"

#include "runtime/tunables.hpp"

#include <climits>
#include <cmath>
#include <string>

namespace gcray::ops {

AdamWParams adamw_params(const DeviceInfo& d) {
    const AdamWParams cpu{8, 64};
    const AdamWParams gpu{4, 256};
    return lookup_defaults<AdamWParams>(d,
                                        {
                                            {"pocl", "", "", cpu},
                                            {"pocl", "avx512", "", {16, 64}},
                                            {"nvidia", "", "", gpu},
                                            {"amd", "", "", gpu},
                                            {"intel", "", "", gpu},
                                        },
                                        d.is_cpu() ? cpu : gpu);
}

void adamw_step(Context& ctx, const Tensor& param, const Tensor& grad, const Tensor& m,
                const Tensor& v, const AdamWConfig& config, long n) {
    adamw_step(ctx, param, grad, m, v, config, n, adamw_params(ctx.device()));
}

void adamw_step(Context& ctx, const Tensor& param, const Tensor& grad, const Tensor& m,
                const Tensor& v, const AdamWConfig& c, long n_arg, const AdamWParams& p) {
    const char* op = "adamw_step";
    if (p.vec != 1 && p.vec != 2 && p.vec != 4 && p.vec != 8 && p.vec != 16)
        throw InvalidArgument(std::string(op) + ": vec must be 1, 2, 4, 8 or 16, got " +
                              std::to_string(p.vec));
    if (p.local < 1 || static_cast<std::size_t>(p.local) > ctx.device().max_work_group_size)
        throw InvalidArgument(std::string(op) + ": local " + std::to_string(p.local) +
                              " is outside the device's work-group limit");
    const bool finite =
        std::isfinite(c.lr) && std::isfinite(c.eps) && std::isfinite(c.weight_decay);
    if (!finite || c.lr < 0.f || c.eps <= 0.f || c.weight_decay < 0.f)
        throw InvalidArgument(std::string(op) +
                              ": needs finite lr >= 0, eps > 0 and weight_decay >= 0");
    if (!(c.beta1 >= 0.f && c.beta1 < 1.f) || !(c.beta2 >= 0.f && c.beta2 < 1.f))
        throw InvalidArgument(std::string(op) + ": beta1 and beta2 must be in [0, 1)");
    if (c.step < 1)
        throw InvalidArgument(std::string(op) + ": step is 1-based, got " + std::to_string(c.step));
    const std::size_t n = n_arg < 0 ? param.numel() : static_cast<std::size_t>(n_arg);
    if (n > static_cast<std::size_t>(INT_MAX) - 16)
        throw InvalidArgument(std::string(op) + ": " + std::to_string(n) +
                              " elements exceed the 32-bit index range of the kernel");
    require_elements(param, n, DType::f32, op, "param");
    require_elements(grad, n, DType::f32, op, "grad");
    require_elements(m, n, DType::f32, op, "m");
    require_elements(v, n, DType::f32, op, "v");
    const bool scaled = static_cast<bool>(c.grad_scale);
    if (scaled)
        require_elements(c.grad_scale, 1, DType::f32, op, "grad_scale");
    // The corrections in double: beta^step underflows gracefully and 1 - beta^step keeps its
    // digits for beta2 = 0.999 at small steps.
    const double bc1 = 1.0 - std::pow(static_cast<double>(c.beta1), c.step);
    const double bc2 = 1.0 - std::pow(static_cast<double>(c.beta2), c.step);
    const auto inv_bc1 = static_cast<float>(1.0 / bc1), inv_bc2 = static_cast<float>(1.0 / bc2);
    const std::size_t items =
        (n + static_cast<std::size_t>(p.vec) - 1) / static_cast<std::size_t>(p.vec);
    // Without a scale tensor the kernel still needs a buffer there; it is never read.
    const Tensor& scale_arg = scaled ? c.grad_scale : grad;
    ctx.launch(ctx.kernel("adamw", "adamw_step", Defines().set("AW_VEC", p.vec).list()),
               Range(items), Range(static_cast<std::size_t>(p.local)), param, m, v, grad, scale_arg,
               static_cast<int>(n), c.lr, c.beta1, c.beta2, c.eps, c.weight_decay, inv_bc1, inv_bc2,
               scaled ? 1 : 0);
}

} // namespace gcray::ops
