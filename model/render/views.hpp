// Rendered views on the host and the settings shared by the device renderer and its
// double-precision host reference (model/render/reference.hpp).
#pragma once

#include "model/geometry/camera.hpp"
#include "model/scenes/solid_texture.hpp"

#include <Eigen/Core>

#include <cstddef>
#include <optional>
#include <vector>

namespace gcray::render {

// A fixed directional light: rgb = albedo * (ambient + diffuse * max(0, n . to_light)).
struct Lighting {
    Eigen::Vector3d to_light{0.3, 0.4, 0.866}; // towards the light, world; normalised on use
    double ambient = 0.3, diffuse = 0.7;
    Eigen::Vector3d background{0.0, 0.0, 0.0}; // rgb of pixels that see nothing
};

struct RenderSettings {
    Lighting lighting;
    // Sphere tracing (procedural scenes).
    int max_steps = 128;          // the march gives up (a miss) after this many steps
    double hit_epsilon = 1e-4;    // a hit once the distance falls below this
    double normal_epsilon = 1e-3; // step of the tetrahedral differences for the normal
    double bound_radius = 1.05;   // march only inside |x| <= this (objects are in the unit sphere)
    // Meshes (which carry no colours): a solid texture in the mesh's frame (the world of the
    // render) when given, else the uniform albedo.
    Eigen::Vector3d mesh_albedo{0.8, 0.8, 0.8};
    std::optional<scenes::SolidTexture> mesh_texture;
    bool smooth_normals = true; // barycentric interpolation of vertex normals, else face normals

    // Throws InvalidArgument naming the field for non-finite or out-of-range values.
    void validate() const;
    // mesh_texture, or mesh_albedo as a Uniform texture.
    scenes::SolidTexture mesh_surface() const;
};

// N views of W x H pixels. Pixel (i, j) of view n (centre at (i + 0.5, j + 0.5), as
// geom::patch_centre) is element n * H * W + j * W + i of mask and depth, and three floats from
// 3 times that in rgb and normal. depth is the camera-space z of the hit (0 for background),
// normal the unit world normal (0 for background), mask 1 for a hit and 0 otherwise.
struct Views {
    int count = 0, width = 0, height = 0;
    std::vector<float> rgb, mask, depth, normal;

    std::size_t index(int view, int i, int j) const {
        return (static_cast<std::size_t>(view) * static_cast<std::size_t>(height) +
                static_cast<std::size_t>(j)) *
                   static_cast<std::size_t>(width) +
               static_cast<std::size_t>(i);
    }
    std::size_t pixels() const {
        return static_cast<std::size_t>(count) * static_cast<std::size_t>(width) *
               static_cast<std::size_t>(height);
    }
    void resize(int views, int w, int h);
};

// The per-camera float layout of ops::render_camera_floats (runtime/ops/render.hpp) for every
// camera. Throws InvalidArgument for no cameras, cameras of different or non-positive sizes,
// non-finite values, a non-rotation R or a singular K.
std::vector<float> pack_cameras(const std::vector<geom::Camera>& cameras);

// The ray of pixel centre (u, v) computed as the kernels do: origin = centre,
// direction = normalise(R^T K^-1 (u, v, 1)).
struct PixelRay {
    Eigen::Vector3d origin, direction;
    double z_per_t; // camera-space depth per unit of t
};
PixelRay pixel_ray(const geom::Camera& camera, double u, double v);

// Lambertian + ambient shading of one hit, as the kernels do it.
Eigen::Vector3d shade(const Eigen::Vector3d& albedo, const Eigen::Vector3d& normal,
                      const Lighting& lighting);

} // namespace gcray::render
