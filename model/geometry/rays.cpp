// Cameras to neural bundle rays, the flat model layout, and ray validity.
#include "model/geometry/rays.hpp"

#include "model/geometry/rotation.hpp"
#include "runtime/error.hpp"

#include <Eigen/LU>
#include <cmath>
#include <limits>
#include <string>

namespace gcray::geom {

namespace {

std::string str(double x) {
    return std::to_string(x);
}

// Turns a hit distance along the unit direction v from centre c into the depth d from
// p_perp = c - (c . v) v; returns false for "no hit".
bool depth_from_hit(double hit, const Eigen::Vector3d& c, const Eigen::Vector3d& v, int k,
                    double& d) {
    if (std::isnan(hit) || hit == std::numeric_limits<double>::infinity())
        return false;
    if (!(hit >= 0.0)) // negative or -inf
        throw InvalidArgument("camera_to_rays: hit distance " + str(hit) + " of ray " +
                              std::to_string(k) +
                              " is negative; use +inf or NaN for a ray that hits nothing");
    d = hit + c.dot(v);
    return true;
}

RayBundle background_rays(const Camera& camera, int S) {
    check_camera(camera, "camera_to_rays");
    if (S < 1)
        throw InvalidArgument("camera_to_rays: grid size S must be >= 1, got " + std::to_string(S));
    RayBundle rays;
    rays.S = S;
    rays.width = camera.width;
    rays.height = camera.height;
    const int n = S * S;
    rays.v.resize(n);
    rays.m.resize(n);
    rays.d.assign(n, 0.0);
    rays.mask.assign(n, 0);
    const Eigen::Vector3d c = camera.centre();
    const Eigen::Matrix3d back = camera.R.transpose() * camera.K.inverse();
    for (int k = 0; k < n; ++k) {
        const Eigen::Vector2d px = rays.pixel(k);
        rays.v[k] = (back * Eigen::Vector3d(px.x(), px.y(), 1.0)).normalized();
        rays.m[k] = c.cross(rays.v[k]);
    }
    return rays;
}

} // namespace

int patch_grid_size(int image_size, int patch) {
    if (image_size <= 0 || patch <= 0 || image_size % patch != 0)
        throw InvalidArgument("patch_grid_size: image size " + std::to_string(image_size) +
                              " is not a positive multiple of the patch size " +
                              std::to_string(patch));
    return image_size / patch;
}

Eigen::Vector2d patch_centre(int k, int S, int width, int height) {
    const int col = k % S, row = k / S;
    return {(col + 0.5) * width / S, (row + 0.5) * height / S};
}

std::vector<Eigen::Vector3d> RayBundle::endpoints() const {
    std::vector<Eigen::Vector3d> out(v.size());
    for (int k = 0; k < size(); ++k)
        out[k] = endpoint(k);
    return out;
}

void RayBundle::check_shape(const char* what) const {
    const std::string w = what;
    if (S < 1 || width < 1 || height < 1)
        throw InvalidArgument(w + ": ray bundle has grid size " + std::to_string(S) + " over a " +
                              std::to_string(width) + "x" + std::to_string(height) +
                              " image; all must be positive");
    const std::size_t n = static_cast<std::size_t>(S) * static_cast<std::size_t>(S);
    if (v.size() != n || m.size() != n || d.size() != n || mask.size() != n)
        throw InvalidArgument(w + ": ray bundle with S = " + std::to_string(S) + " needs " +
                              std::to_string(n) + " rays, has v " + std::to_string(v.size()) +
                              ", m " + std::to_string(m.size()) + ", d " +
                              std::to_string(d.size()) + ", mask " + std::to_string(mask.size()));
}

void RayBundle::write_flat(float* out) const {
    for (int k = 0; k < size(); ++k) {
        float* row = out + static_cast<std::size_t>(k) * kRayDims;
        for (int i = 0; i < 3; ++i) {
            row[i] = static_cast<float>(v[k](i));
            row[3 + i] = static_cast<float>(m[k](i));
        }
        row[6] = static_cast<float>(d[k]);
    }
}

std::vector<float> RayBundle::to_flat() const {
    check_shape("RayBundle::to_flat");
    std::vector<float> out(static_cast<std::size_t>(size()) * kRayDims);
    write_flat(out.data());
    return out;
}

std::vector<float> RayBundle::mask_flat() const {
    check_shape("RayBundle::mask_flat");
    return std::vector<float>(mask.begin(), mask.end());
}

RayBundle RayBundle::from_flat(const float* data, std::size_t count, int S, int width, int height,
                               const std::vector<std::uint8_t>& mask) {
    RayBundle rays;
    rays.S = S;
    rays.width = width;
    rays.height = height;
    const std::size_t n = S > 0 ? static_cast<std::size_t>(S) * static_cast<std::size_t>(S) : 0;
    if (S < 1 || count != n * kRayDims)
        throw InvalidArgument(
            "RayBundle::from_flat: " + std::to_string(count) +
            " floats do not make an S x S x 7 bundle with S = " + std::to_string(S));
    if (!mask.empty() && mask.size() != n)
        throw InvalidArgument("RayBundle::from_flat: mask has " + std::to_string(mask.size()) +
                              " entries for " + std::to_string(n) + " rays");
    rays.v.resize(n);
    rays.m.resize(n);
    rays.d.resize(n);
    rays.mask = mask.empty() ? std::vector<std::uint8_t>(n, 1) : mask;
    for (std::size_t k = 0; k < n; ++k) {
        const float* row = data + k * kRayDims;
        rays.v[k] = Eigen::Vector3d(row[0], row[1], row[2]);
        rays.m[k] = Eigen::Vector3d(row[3], row[4], row[5]);
        rays.d[k] = row[6];
    }
    rays.check_shape("RayBundle::from_flat");
    return rays;
}

RayValidity ray_validity(const RayBundle& rays) {
    RayValidity out;
    for (std::size_t k = 0; k < rays.v.size() && k < rays.m.size(); ++k) {
        out.max_unit_error = std::max(out.max_unit_error, std::abs(rays.v[k].norm() - 1.0));
        out.max_orthogonality_error =
            std::max(out.max_orthogonality_error, std::abs(rays.v[k].dot(rays.m[k])));
    }
    return out;
}

void canonicalize(RayBundle& rays) {
    rays.check_shape("canonicalize");
    for (int k = 0; k < rays.size(); ++k) {
        if (!rays.v[k].allFinite() || !rays.m[k].allFinite())
            throw InvalidArgument("canonicalize: ray " + std::to_string(k) +
                                  " has a non-finite direction or moment");
        const double len = rays.v[k].norm();
        if (!(len > 1e-12))
            throw InvalidArgument("canonicalize: ray " + std::to_string(k) +
                                  " has a zero-length direction");
        rays.v[k] /= len;
        rays.m[k] /= len;
        rays.m[k] -= rays.m[k].dot(rays.v[k]) * rays.v[k];
    }
}

void check_camera(const Camera& camera, const char* what) {
    const std::string w = what;
    if (camera.width < 1 || camera.height < 1)
        throw InvalidArgument(w + ": camera image size " + std::to_string(camera.width) + "x" +
                              std::to_string(camera.height) + " is not positive");
    if (!camera.K.allFinite() || !camera.t.allFinite())
        throw InvalidArgument(w + ": camera K or t is not finite");
    if (!is_rotation(camera.R, 1e-6))
        throw InvalidArgument(w + ": camera R is not a rotation (R^T R != I or det R <= 0)");
    // K is upper triangular with K(2, 2) = 1 in practice; a relative test catches singular ones.
    const double scale = camera.K.cwiseAbs().maxCoeff();
    if (!(std::abs(camera.K.determinant()) > 1e-12 * scale * scale * scale))
        throw InvalidArgument(w + ": camera K is singular");
}

RayBundle camera_to_rays(const Camera& camera, int S) {
    return background_rays(camera, S);
}

RayBundle camera_to_rays(const Camera& camera, int S, const HitDistance& hit_distance) {
    RayBundle rays = background_rays(camera, S);
    const Eigen::Vector3d c = camera.centre();
    for (int k = 0; k < rays.size(); ++k)
        if (depth_from_hit(hit_distance(c, rays.v[k]), c, rays.v[k], k, rays.d[k]))
            rays.mask[k] = 1;
    return rays;
}

RayBundle camera_to_rays(const Camera& camera, int S, const std::vector<double>& hit_distances) {
    if (S >= 1 && hit_distances.size() != static_cast<std::size_t>(S) * S)
        throw InvalidArgument("camera_to_rays: " + std::to_string(hit_distances.size()) +
                              " hit distances for " + std::to_string(S * S) + " rays");
    RayBundle rays = background_rays(camera, S);
    const Eigen::Vector3d c = camera.centre();
    for (int k = 0; k < rays.size(); ++k)
        if (depth_from_hit(hit_distances[k], c, rays.v[k], k, rays.d[k]))
            rays.mask[k] = 1;
    return rays;
}

} // namespace gcray::geom
