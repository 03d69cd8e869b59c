// COLMAP's text model (colmap.github.io/format.html): cameras.txt, images.txt, points3D.txt in
// one folder.
//
//   cameras.txt   CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]        (we write PINHOLE fx fy cx cy)
//   images.txt    IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME  then a POINTS2D line (X Y ID)*
//   points3D.txt  POINT3D_ID X Y Z R G B ERROR TRACK[]
//
// Conventions, as COLMAP documents them: the pose is world-to-camera, x_cam = R(q) x_world + t
// with a Hamilton quaternion (the same as Eigen's), camera X right, Y down, Z forward; so R, t are
// geom::Camera's R, t unchanged. Pixel coordinates put the top-left pixel's centre at
// (0.5, 0.5) (see camera_io.hpp), so K's principal point is also written unchanged.
// Lines starting with '#' are comments. Numbers are written as the shortest decimal that reads
// back to the same double (std::to_chars), so write -> read is exact up to the quaternion round
// trip (~1e-16). The writer uses one camera per image (CAMERA_ID = IMAGE_ID = index + 1).
//
// The reader also takes SIMPLE_PINHOLE, SIMPLE_RADIAL, RADIAL and OPENCV, the models COLMAP's
// mapper writes, keeping the pinhole part; non-zero distortion is dropped with a warning.
#pragma once

#include "io/camera_io.hpp"

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace gcray::io {

struct ColmapPoint {
    Eigen::Vector3d xyz = Eigen::Vector3d::Zero();
    std::array<std::uint8_t, 3> rgb{{128, 128, 128}};
    double error = 0.0; // mean reprojection error in pixels
};

struct ColmapModel {
    CameraSet cameras;          // one view per images.txt entry, in file order; NAME -> image
    std::vector<int> image_ids; // IMAGE_ID of each view
    std::vector<ColmapPoint> points;
};

struct ColmapReadOptions {
    // An image whose camera check_camera rejects (COLMAP's bundle adjustment can leave a
    // registered image with a negative focal length) is left out with a warning naming its line,
    // instead of failing the whole model: for reading COLMAP's own output, where such an image
    // is a failed registration. Files a user hands in keep the strict default.
    bool drop_invalid_cameras = false;
};

// Reads <folder>/cameras.txt, images.txt and points3D.txt. Throws InvalidArgument naming the file
// and line for a missing file, a line with too few or malformed fields, NaN/inf, an unsupported
// camera model, a duplicate id, an image referring to an unknown camera, a zero quaternion, or a
// camera that check_camera rejects (unless options.drop_invalid_cameras).
ColmapModel read_colmap_text(const std::string& folder, const ColmapReadOptions& options = {});

// Writes the three files into `folder` (which must exist), each atomically. Throws
// InvalidArgument naming the file and camera index for a camera that check_camera rejects, a K
// with skew (PINHOLE cannot hold it), or an image name that is empty or contains whitespace.
void write_colmap_text(const std::string& folder, const std::vector<ViewCamera>& views,
                       const std::vector<ColmapPoint>& points = {});

} // namespace gcray::io
