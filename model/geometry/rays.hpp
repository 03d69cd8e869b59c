// Neural bundle rays (DESIGN.md sections 1 and 4): an S x S grid of 7-D rays r = (v, m, d) through
// the patch centres of one image. v is the unit world direction, m = c x v the Pluecker moment
// (c the camera centre), and d the signed distance along v from p_perp = v x m (the ray's point
// closest to the world origin) to the surface hit, so the endpoint e = v x m + d v needs nothing
// but the ray. Background rays (no hit) have d = 0 and mask 0.
#pragma once

#include "model/geometry/camera.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cstddef>
#include <cstdint>
#include <functional>
#include <vector>

namespace gcray::geom {

// Floats per ray in the flat model layout: v (3), m (3), d (1).
constexpr int kRayDims = 7;

// S = image_size / patch; throws InvalidArgument unless both are positive and patch divides it.
int patch_grid_size(int image_size, int patch);

// Continuous pixel coordinates of the centre of patch k = row * S + col of an S x S grid laid
// over a width x height image. Pixel (i, j) covers [i, i + 1) x [j, j + 1), the convention of
// Camera::look_at (principal point at width / 2), so patch (col, row) is centred at
// ((col + 0.5) width / S, (row + 0.5) height / S).
Eigen::Vector2d patch_centre(int k, int S, int width, int height);

// For a unit direction v: the point of the line closest to the world origin, and the endpoint.
inline Eigen::Vector3d closest_point_to_origin(const Eigen::Vector3d& v, const Eigen::Vector3d& m) {
    return v.cross(m);
}
inline Eigen::Vector3d ray_endpoint(const Eigen::Vector3d& v, const Eigen::Vector3d& m, double d) {
    return v.cross(m) + d * v;
}

struct RayBundle {
    int S = 0;                 // grid side; S * S rays, row-major over the image (k = row*S + col)
    int width = 0, height = 0; // the image the grid is laid over, in pixels
    std::vector<Eigen::Vector3d> v; // [S*S] unit world directions
    std::vector<Eigen::Vector3d> m; // [S*S] moments, orthogonal to v
    std::vector<double> d;          // [S*S] depth from closest_point(k) to the hit; 0 if no hit
    std::vector<std::uint8_t> mask; // [S*S] 1 where the ray hits the surface

    int size() const { return S * S; }
    Eigen::Vector2d pixel(int k) const { return patch_centre(k, S, width, height); }
    Eigen::Vector3d closest_point(int k) const { return closest_point_to_origin(v[k], m[k]); }
    Eigen::Vector3d endpoint(int k) const { return ray_endpoint(v[k], m[k], d[k]); }
    std::vector<Eigen::Vector3d> endpoints() const;

    // Throws InvalidArgument (naming `what`) unless S, the image size and all array sizes agree.
    void check_shape(const char* what) const;

    // The model layout: [S*S, 7] floats, row k = (v, m, d) of ray k. write_flat fills
    // out[0 .. S*S*7). The mask is not part of it; mask_flat gives it as [S*S] floats 0/1.
    std::vector<float> to_flat() const;
    void write_flat(float* out) const;
    std::vector<float> mask_flat() const;
    // Inverse of to_flat for rays predicted by the model: `count` floats (must be S*S*7), taken
    // as they are (see canonicalize). An empty mask marks every ray foreground.
    static RayBundle from_flat(const float* data, std::size_t count, int S, int width, int height,
                               const std::vector<std::uint8_t>& mask = {});
};

// Largest deviations from a valid bundle: | |v| - 1 | and |v . m| over all rays.
struct RayValidity {
    double max_unit_error = 0.0;
    double max_orthogonality_error = 0.0;
};
RayValidity ray_validity(const RayBundle& rays);

// Projects each (v, m) onto a valid Pluecker ray of the same line: v and m are divided by |v|
// (the line (s v, s m) is the same for every s > 0), then the component of m along v is removed.
// Throws InvalidArgument for non-finite values or a zero-length direction.
void canonicalize(RayBundle& rays);

// Distance along the unit direction from the camera centre to the first surface hit; +inf or NaN
// for no hit. Negative distances are rejected (the surface must be in front of the camera).
using HitDistance =
    std::function<double(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction)>;

// The rays of `camera` at the S x S patch centres of its image. Without hit distances every ray
// is background; with a callback it is asked once per ray, in ray order; with an array it holds
// S*S distances in ray order. Throws InvalidArgument for a bad camera (non-positive size,
// non-finite or singular K, R not a rotation), S < 1, a wrong count, or a negative distance.
RayBundle camera_to_rays(const Camera& camera, int S);
RayBundle camera_to_rays(const Camera& camera, int S, const HitDistance& hit_distance);
RayBundle camera_to_rays(const Camera& camera, int S, const std::vector<double>& hit_distances);

// Throws InvalidArgument (message starting with `what`) unless the camera can make rays.
void check_camera(const Camera& camera, const char* what);

} // namespace gcray::geom
