// Launchers for kernels/render.cl: argument checks, then one 1-D launch over N * H * W pixels.
#include "runtime/ops/render.hpp"

#include "runtime/tunables.hpp"

#include <climits>
#include <cmath>
#include <string>

namespace gcray::ops {
namespace {

// Checks the size and targets; returns the pixel count N * H * W.
std::size_t check_targets(const RenderTargets& out, const Tensor& cameras, const RenderSize& s,
                          const char* op) {
    if (s.width < 1 || s.height < 1 || s.views < 1)
        throw InvalidArgument(std::string(op) + ": width, height and views must be >= 1, got " +
                              std::to_string(s.width) + ", " + std::to_string(s.height) + ", " +
                              std::to_string(s.views));
    const long long n = static_cast<long long>(s.width) * s.height * s.views;
    if (3 * n > INT_MAX)
        throw InvalidArgument(std::string(op) + ": " + std::to_string(n) +
                              " pixels exceed the 32-bit index range of the kernel");
    const auto pixels = static_cast<std::size_t>(n);
    require_elements(out.rgb, 3 * pixels, DType::f32, op, "rgb");
    require_elements(out.mask, pixels, DType::f32, op, "mask");
    require_elements(out.depth, pixels, DType::f32, op, "depth");
    require_elements(out.normal, 3 * pixels, DType::f32, op, "normal");
    require_elements(
        cameras, static_cast<std::size_t>(render_camera_floats) * static_cast<std::size_t>(s.views),
        DType::f32, op, "cameras");
    return pixels;
}

void check_shading(const RenderShading& sh, const char* op) {
    const float values[] = {sh.light[0], sh.light[1],      sh.light[2],      sh.ambient,
                            sh.diffuse,  sh.background[0], sh.background[1], sh.background[2]};
    for (float v : values)
        if (!std::isfinite(v))
            throw InvalidArgument(std::string(op) + ": shading parameters must be finite");
    const float len2 =
        sh.light[0] * sh.light[0] + sh.light[1] * sh.light[1] + sh.light[2] * sh.light[2];
    if (std::fabs(len2 - 1.f) > 1e-3f)
        throw InvalidArgument(std::string(op) + ": the light direction must be a unit vector");
}

// One work-item per pixel, 64 per group: on the 2-core PoCL CPU 64 beat 16 and 256 (noisy, shared
// machine); on GPUs 64 is two warps / one wavefront. Not tuned on a GPU yet.
std::size_t render_local(const DeviceInfo& d) {
    const std::size_t want = 64;
    return want <= d.max_work_group_size ? want : d.max_work_group_size;
}

} // namespace

void render_sdf(Context& ctx, const RenderTargets& out, const Tensor& cameras, const Tensor& scene,
                int parts, const RenderSize& size, const SphereTraceSettings& trace,
                const RenderShading& shading) {
    const char* op = "render_sdf";
    const std::size_t pixels = check_targets(out, cameras, size, op);
    check_shading(shading, op);
    if (trace.max_steps < 1 || !(trace.hit_epsilon > 0.f) || !(trace.normal_epsilon > 0.f) ||
        !(trace.bound_radius > 0.f) || !std::isfinite(trace.bound_radius) ||
        !std::isfinite(trace.hit_epsilon) || !std::isfinite(trace.normal_epsilon))
        throw InvalidArgument(std::string(op) +
                              ": max_steps must be >= 1 and hit_epsilon, normal_epsilon and "
                              "bound_radius finite and positive");
    // The scene is __constant memory, which OpenCL guarantees only 64 KiB of: 256 parts fit.
    if (parts < 1 || parts > 256)
        throw InvalidArgument(std::string(op) + ": part count " + std::to_string(parts) +
                              " is outside [1, 256]");
    require_elements(scene, 16 + 28 * static_cast<std::size_t>(parts) + render_texture_floats,
                     DType::f32, op, "scene");
    ctx.launch(ctx.kernel("render", "render_sdf"), Range(pixels), Range(render_local(ctx.device())),
               out.rgb, out.mask, out.depth, out.normal, cameras, scene, parts, size.width,
               size.height, size.views, trace.max_steps, trace.hit_epsilon, trace.normal_epsilon,
               trace.bound_radius, shading.light[0], shading.light[1], shading.light[2],
               shading.ambient, shading.diffuse, shading.background[0], shading.background[1],
               shading.background[2]);
}

void render_mesh(Context& ctx, const RenderTargets& out, const Tensor& cameras,
                 const MeshBuffers& mesh, const Tensor& texture, const RenderSize& size,
                 bool smooth, const RenderShading& shading) {
    const char* op = "render_mesh";
    const std::size_t pixels = check_targets(out, cameras, size, op);
    check_shading(shading, op);
    if (mesh.nodes < 1 || mesh.slots < 1)
        throw InvalidArgument(std::string(op) + ": the mesh has no BVH nodes or no triangles");
    if (mesh.depth < 1 || mesh.depth > render_max_bvh_depth)
        throw InvalidArgument(std::string(op) + ": BVH depth " + std::to_string(mesh.depth) +
                              " is outside [1, " + std::to_string(render_max_bvh_depth) +
                              "] (the kernel's traversal stack)");
    const auto nodes = static_cast<std::size_t>(mesh.nodes);
    const auto slots = static_cast<std::size_t>(mesh.slots);
    require_elements(mesh.boxes, 8 * nodes, DType::f32, op, "boxes");
    require_elements(mesh.refs, 2 * nodes, DType::i32, op, "refs");
    require_elements(mesh.tris, 12 * slots, DType::f32, op, "tris");
    require_elements(mesh.vnormals, 12 * slots, DType::f32, op, "vnormals");
    require_elements(texture, render_texture_floats, DType::f32, op, "texture");
    ctx.launch(ctx.kernel("render", "render_mesh",
                          Defines().set("RENDER_STACK", render_max_bvh_depth).list()),
               Range(pixels), Range(render_local(ctx.device())), out.rgb, out.mask, out.depth,
               out.normal, cameras, mesh.boxes, mesh.refs, mesh.tris, mesh.vnormals, texture,
               size.width, size.height, size.views, smooth ? 1 : 0, shading.light[0],
               shading.light[1], shading.light[2], shading.ambient, shading.diffuse,
               shading.background[0], shading.background[1], shading.background[2]);
}

} // namespace gcray::ops
