// Pinhole camera helpers.
#include "model/geometry/camera.hpp"

#include "runtime/error.hpp"

#include <Eigen/Geometry>
#include <cmath>

namespace gcray::geom {

Eigen::Vector3d Camera::direction(double u, double v) const {
    const Eigen::Vector3d cam = K.inverse() * Eigen::Vector3d(u, v, 1.0);
    return (R.transpose() * cam).normalized();
}

Eigen::Vector2d Camera::project(const Eigen::Vector3d& world) const {
    const Eigen::Vector3d p = K * (R * world + t);
    return p.head<2>() / p.z();
}

double focal_from_fov(double fov_y_rad, int height) {
    return 0.5 * height / std::tan(0.5 * fov_y_rad);
}

Camera Camera::look_at(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                       const Eigen::Vector3d& up, double fov_y_rad, int width, int height) {
    const Eigen::Vector3d forward = (target - eye).normalized(); // camera +z
    Eigen::Vector3d right = forward.cross(up);                   // camera +x
    if (right.norm() < 1e-9)
        throw InvalidArgument("Camera::look_at: view direction is parallel to up");
    right.normalize();
    const Eigen::Vector3d down = forward.cross(right); // camera +y (image y down)
    Camera c;
    c.R.row(0) = right.transpose();
    c.R.row(1) = down.transpose();
    c.R.row(2) = forward.transpose();
    c.t = -c.R * eye;
    const double f = focal_from_fov(fov_y_rad, height);
    c.K << f, 0, 0.5 * width, 0, f, 0.5 * height, 0, 0, 1;
    c.width = width;
    c.height = height;
    return c;
}

} // namespace gcray::geom
