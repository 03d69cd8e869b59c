// Launchers for kernels/rays.cl: size and overlap checks, one work-item per ray.
#include "runtime/ops/rays.hpp"

#include "runtime/ops/elementwise.hpp"

#include <climits>
#include <string>

namespace gcray::ops {
namespace {

// Validates n and returns it as the kernel's int (7 n must stay in the 32-bit index range).
void check_count(int n, const char* op) {
    if (n < 0 || static_cast<long long>(n) * 7 > INT_MAX)
        throw InvalidArgument(std::string(op) + ": n must be in 0.." + std::to_string(INT_MAX / 7) +
                              ", got " + std::to_string(n));
}

void require_disjoint(const Tensor& out, const Tensor& in, const char* op, const char* out_name,
                      const char* in_name) {
    if (out.overlaps(in))
        throw InvalidArgument(std::string(op) + ": '" + out_name + "' must not overlap '" +
                              in_name + "'");
}

std::size_t rows(int n, int width) {
    return static_cast<std::size_t>(n) * static_cast<std::size_t>(width);
}

} // namespace

void ray_endpoints(Context& ctx, const Tensor& endpoints, const Tensor& rays, int n) {
    const char* op = "ray_endpoints";
    check_count(n, op);
    require_elements(endpoints, rows(n, 3), DType::f32, op, "endpoints");
    require_elements(rays, rows(n, 7), DType::f32, op, "rays");
    require_disjoint(endpoints, rays, op, "endpoints", "rays");
    if (n == 0)
        return;
    ctx.launch(ctx.kernel("rays", "ray_endpoints"), Range(static_cast<std::size_t>(n)),
               Range(elementwise_local_size(ctx.device())), endpoints, rays, n);
}

void ray_endpoints_backward(Context& ctx, const Tensor& d_rays, const Tensor& d_endpoints,
                            const Tensor& rays, int n) {
    const char* op = "ray_endpoints_backward";
    check_count(n, op);
    require_elements(d_rays, rows(n, 7), DType::f32, op, "d_rays");
    require_elements(d_endpoints, rows(n, 3), DType::f32, op, "d_endpoints");
    require_elements(rays, rows(n, 7), DType::f32, op, "rays");
    require_disjoint(d_rays, d_endpoints, op, "d_rays", "d_endpoints");
    require_disjoint(d_rays, rays, op, "d_rays", "rays");
    if (n == 0)
        return;
    ctx.launch(ctx.kernel("rays", "ray_endpoints_backward"), Range(static_cast<std::size_t>(n)),
               Range(elementwise_local_size(ctx.device())), d_rays, d_endpoints, rays, n);
}

void ray_fixup(Context& ctx, const Tensor& out, const Tensor& rays, int n) {
    const char* op = "ray_fixup";
    check_count(n, op);
    require_elements(out, rows(n, 7), DType::f32, op, "out");
    require_elements(rays, rows(n, 7), DType::f32, op, "rays");
    // In place is fine (each work-item reads its ray before writing it); a shifted overlap would
    // let one ray's write land on another's unread input.
    if (out.overlaps(rays) && out.offset() != rays.offset())
        throw InvalidArgument(std::string(op) + ": 'out' must be 'rays' itself or not overlap it");
    if (n == 0)
        return;
    ctx.launch(ctx.kernel("rays", "ray_fixup"), Range(static_cast<std::size_t>(n)),
               Range(elementwise_local_size(ctx.device())), out, rays, n);
}

} // namespace gcray::ops
