// Shared by the geometry tests: random cameras as in DESIGN.md section 7 (centres at distance
// 2-3 from the origin looking at it with a small jitter, vertical fov 30-50 degrees, 64 x 64) but
// with a random roll, and ray-sphere hit distances.
#pragma once

#include "model/geometry/camera.hpp"

#include <Eigen/Core>

#include <cmath>
#include <limits>
#include <random>

namespace gcray::geom::testing {

constexpr double kPi = 3.14159265358979323846;

inline Eigen::Vector3d random_unit(std::mt19937_64& rng) {
    std::normal_distribution<double> gauss(0.0, 1.0);
    Eigen::Vector3d u;
    do {
        u = Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
    } while (u.norm() < 1e-3);
    return u.normalized();
}

inline Camera random_camera(std::mt19937_64& rng, int size = 64, double jitter = 0.05) {
    std::uniform_real_distribution<double> radius(2.0, 3.0), fov_deg(30.0, 50.0);
    std::normal_distribution<double> gauss(0.0, jitter);
    const Eigen::Vector3d eye = random_unit(rng) * radius(rng);
    const Eigen::Vector3d target(gauss(rng), gauss(rng), gauss(rng));
    Eigen::Vector3d up;
    do {
        up = random_unit(rng); // random roll
    } while (std::abs(up.dot((target - eye).normalized())) > 0.95);
    return Camera::look_at(eye, target, up, fov_deg(rng) * kPi / 180.0, size, size);
}

// Distance along the unit direction from origin to the first hit of the sphere, +inf if none.
inline double sphere_hit(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                         const Eigen::Vector3d& centre, double radius) {
    const Eigen::Vector3d oc = origin - centre;
    const double b = oc.dot(direction);
    const double disc = b * b - (oc.squaredNorm() - radius * radius);
    if (disc < 0.0)
        return std::numeric_limits<double>::infinity();
    const double near = -b - std::sqrt(disc);
    if (near >= 0.0)
        return near;
    const double far = -b + std::sqrt(disc);
    return far >= 0.0 ? far : std::numeric_limits<double>::infinity();
}

} // namespace gcray::geom::testing
