// A pinhole camera in the OpenCV convention of DESIGN.md section 4: x_cam = R x_world + t,
// centre c = -R^T t, pixel intrinsics K, image y pointing down, +z looking forward.
#pragma once

#include <Eigen/Core>

namespace gcray::geom {

struct Camera {
    Eigen::Matrix3d R = Eigen::Matrix3d::Identity(); // world -> camera rotation
    Eigen::Vector3d t = Eigen::Vector3d::Zero();     // world -> camera translation
    Eigen::Matrix3d K = Eigen::Matrix3d::Identity(); // pixel intrinsics
    int width = 0, height = 0;                       // image size in pixels

    Eigen::Vector3d centre() const { return -R.transpose() * t; }
    // Unit world-space direction of the ray through pixel (u, v): normalise(R^T K^-1 [u, v, 1]).
    Eigen::Vector3d direction(double u, double v) const;
    // Pixel coordinates of a world point (assumes it is in front of the camera).
    Eigen::Vector2d project(const Eigen::Vector3d& world) const;
    // Camera-space depth (z) of a world point.
    double depth(const Eigen::Vector3d& world) const { return (R * world + t).z(); }

    // A camera at `eye` looking at `target` with image-up closest to `up` (world), vertical
    // field of view fov_y_rad, principal point at the image centre, square pixels.
    static Camera look_at(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                          const Eigen::Vector3d& up, double fov_y_rad, int width, int height);
};

// Focal length in pixels for a vertical field of view over `height` pixels.
double focal_from_fov(double fov_y_rad, int height);

} // namespace gcray::geom
