// Launchers for kernels/render.cl: sphere tracing of a flat procedural CSG scene and BVH ray
// casting of triangles, for N views of W x H pixels in one launch. Only device tensors and
// scalars cross this interface; model/render/ builds the layouts from cameras, scenes and meshes.
#pragma once

#include "runtime/context.hpp"

namespace gcray::ops {

// Floats per camera in the cameras tensor: [0..2] centre, [3..11] R^T K^-1 row-major (the ray of
// pixel (u, v) is normalise(M (u, v, 1))), [12..14] the third row of R, [15] 0.
constexpr int render_camera_floats = 16;
// Floats of a solid texture (the layout of model/scenes/solid_texture.hpp): the block after the
// parts of a procedural scene, and render_mesh's texture.
constexpr int render_texture_floats = 40;
// Traversal stack of render_mesh: BVHs deeper than this are rejected.
constexpr int render_max_bvh_depth = 64;

// The four outputs; each holds at least N * H * W (mask, depth) or 3 * N * H * W (rgb, normal)
// floats, pixel (i, j) of view n at n * H * W + j * W + i (times 3 for rgb and normal).
// depth is the camera-space z of the hit, 0 for background; normal is the unit world normal,
// 0 for background; mask is 1 for a hit, 0 otherwise.
struct RenderTargets {
    Tensor rgb, mask, depth, normal;
};

struct RenderSize {
    int width = 64, height = 64, views = 1;
};

// Lambertian + ambient: rgb = albedo * (ambient + diffuse * max(0, n . light)); background
// pixels get `background`. light is the unit direction towards the light.
struct RenderShading {
    float light[3] = {0.f, 0.f, 1.f};
    float ambient = 0.3f, diffuse = 0.7f;
    float background[3] = {0.f, 0.f, 0.f};
};

struct SphereTraceSettings {
    int max_steps = 128;          // the march gives up (a miss) after this many steps
    float hit_epsilon = 1e-4f;    // a hit once the distance falls below this
    float normal_epsilon = 1e-3f; // step of the tetrahedral differences for the normal
    float bound_radius = 1.05f;   // the march runs only inside |x| <= this (the scene lies within)
};

// Sphere tracing of the flat layout of model/scenes/procedural.hpp (scene: 16 + 28 * parts +
// render_texture_floats floats, read as __constant memory; 1 <= parts <= 256, equal to its
// header's count) for size.views cameras.
void render_sdf(Context& ctx, const RenderTargets& out, const Tensor& cameras, const Tensor& scene,
                int parts, const RenderSize& size, const SphereTraceSettings& trace,
                const RenderShading& shading);

// The device layout of a BVH over triangles (built by model/render/device_mesh.hpp).
struct MeshBuffers {
    Tensor boxes;    // f32 [nodes, 8]: lo xyz, 0, hi xyz, 0
    Tensor refs;     // i32 [nodes, 2]: first, count (leaf: count > 0 triangle slots; inner:
                     // left child = index + 1, right child = first)
    Tensor tris;     // f32 [slots, 12]: a, b - a, c - a as float4 (w = 0)
    Tensor vnormals; // f32 [slots, 12]: unit normals at a, b, c (float4, w = 0)
    int nodes = 0, slots = 0;
    int depth = 0; // levels of the tree (<= render_max_bvh_depth)
};

// Nearest-hit ray casting; smooth: interpolate the vertex normals by barycentrics (else face
// normals). The albedo is the solid texture (render_texture_floats floats, __constant memory) at
// the hit point; a uniform albedo is a texture of kind Uniform.
void render_mesh(Context& ctx, const RenderTargets& out, const Tensor& cameras,
                 const MeshBuffers& mesh, const Tensor& texture, const RenderSize& size,
                 bool smooth, const RenderShading& shading);

} // namespace gcray::ops
