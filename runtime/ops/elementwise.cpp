// Launchers for kernels/elementwise.cl.
#include "runtime/ops/elementwise.hpp"

#include <climits>

namespace gcray::ops {
namespace {

int count(const Tensor& out, long n, const char* op) {
    const std::size_t elems = n < 0 ? out.numel() : static_cast<std::size_t>(n);
    if (elems > static_cast<std::size_t>(INT_MAX))
        throw InvalidArgument(std::string(op) + ": " + std::to_string(elems) +
                              " elements exceed the 32-bit index range of the kernel");
    return static_cast<int>(elems);
}

} // namespace

std::size_t elementwise_local_size(const DeviceInfo& d) {
    return d.max_work_group_size >= 256 ? 256 : d.max_work_group_size;
}

void fill(Context& ctx, const Tensor& out, float value, long n) {
    const int elems = count(out, n, "fill");
    require_elements(out, elems, DType::f32, "fill", "out");
    const std::size_t local = elementwise_local_size(ctx.device());
    ctx.launch(ctx.kernel("elementwise", "fill_f32"), Range(elems), Range(local), out, value,
               elems);
}

void copy(Context& ctx, const Tensor& out, const Tensor& in, long n) {
    const int elems = count(out, n, "copy");
    require_elements(out, elems, DType::f32, "copy", "out");
    require_elements(in, elems, DType::f32, "copy", "in");
    const std::size_t local = elementwise_local_size(ctx.device());
    ctx.launch(ctx.kernel("elementwise", "copy_f32"), Range(elems), Range(local), out, in, elems);
}

void axpby(Context& ctx, const Tensor& out, float alpha, const Tensor& a, float beta,
           const Tensor& b, long n) {
    const int elems = count(out, n, "axpby");
    require_elements(out, elems, DType::f32, "axpby", "out");
    require_elements(a, elems, DType::f32, "axpby", "a");
    require_elements(b, elems, DType::f32, "axpby", "b");
    const std::size_t local = elementwise_local_size(ctx.device());
    ctx.launch(ctx.kernel("elementwise", "axpby_f32"), Range(elems), Range(local), out, a, b, alpha,
               beta, elems);
}

void mul(Context& ctx, const Tensor& out, const Tensor& a, const Tensor& b, long n) {
    const int elems = count(out, n, "mul");
    require_elements(out, elems, DType::f32, "mul", "out");
    require_elements(a, elems, DType::f32, "mul", "a");
    require_elements(b, elems, DType::f32, "mul", "b");
    const std::size_t local = elementwise_local_size(ctx.device());
    ctx.launch(ctx.kernel("elementwise", "mul_f32"), Range(elems), Range(local), out, a, b, elems);
}

void scale(Context& ctx, const Tensor& out, const Tensor& in, float alpha, long n) {
    const int elems = count(out, n, "scale");
    require_elements(out, elems, DType::f32, "scale", "out");
    require_elements(in, elems, DType::f32, "scale", "in");
    const std::size_t local = elementwise_local_size(ctx.device());
    ctx.launch(ctx.kernel("elementwise", "scale_f32"), Range(elems), Range(local), out, in, alpha,
               elems);
}

} // namespace gcray::ops
