// What the camera file formats share: a camera with the image it belongs to, the checks every
// reader applies before it hands a camera out, and the result type with its warnings.
// Formats: cameras_json.hpp (ours), colmap_text.hpp (COLMAP's text model), transforms_json.hpp
// (nerfstudio). All read into gcray::geom::Camera (OpenCV convention, x_cam = R x_world + t).
//
// Pixel convention: continuous pixel coordinates have (0, 0) at the top-left corner of the image
// and the top-left pixel's centre at (0.5, 0.5), the convention of Camera (patch centres at
// (col + 0.5) W / S, principal point of look_at at (W/2, H/2)). COLMAP's camera models state the
// same (src/colmap/sensor/models.h: "the upper left pixel center has coordinate (0.5, 0.5)"), and
// nerfstudio adds 0.5 to pixel indices when it generates rays; so K is written and read unchanged
// by every format here. (OpenCV's own calibration puts the top-left pixel centre at (0, 0); a K
// from cv::calibrateCamera would need cx, cy + 0.5 before it is given to these writers.)
#pragma once

#include "model/geometry/camera.hpp"

#include <string>
#include <vector>

namespace gcray::io {

// A camera and the image it sees, as a file name relative to the camera file's folder.
struct ViewCamera {
    std::string image;
    geom::Camera camera;
};

// Cameras read from a file, in file order, and what the reader had to drop or assume (for
// example lens distortion, which geom::Camera cannot hold). Empty warnings: nothing was lost.
struct CameraSet {
    std::vector<ViewCamera> views;
    std::vector<std::string> warnings;
};

// R^T R = I within this (max abs entry) and det R within this of +1, for R read from a file.
// Files we write carry 17 significant digits, so they pass with a wide margin.
constexpr double kRotationTolerance = 1e-6;

// Throws InvalidArgument "<where>: <problem>" unless the camera is usable: every entry finite,
// R a rotation (kRotationTolerance), K upper triangular with last row (0, 0, 1) and positive
// focal lengths, width and height positive. `where` names the file and the camera.
void check_camera(const geom::Camera& camera, const std::string& where);

// Throws InvalidArgument "<where>: <problem>" unless R is finite and a rotation within `tol`.
void check_rotation(const Eigen::Matrix3d& R, const std::string& where, double tol);

// The nearest rotation to M (SVD projection, det +1); for readers of float32 sources.
Eigen::Matrix3d nearest_rotation(const Eigen::Matrix3d& M);

} // namespace gcray::io
