// nerfstudio's transforms.json (docs.nerf.studio/quickstart/data_conventions.html), perspective
// cameras only:
//
//   { "camera_model": "OPENCV", "fl_x": .., "fl_y": .., "cx": .., "cy": .., "w": .., "h": ..,
//     "frames": [ { "file_path": "images/000.png",
//                   "transform_matrix": [[..4..], [..4..], [..4..], [0, 0, 0, 1]] }, ... ] }
//
// Conventions, as nerfstudio documents them: transform_matrix is camera-to-world, and the camera
// axes are OpenGL/Blender's: +X right, +Y up, +Z back (the camera looks along -Z). OpenCV's camera
// has Y and Z flipped, so with C = diag(1, -1, -1):
//   transform_matrix = [ R^T C | c ],  c = -R^T t        (write)
//   R = (M_3x3 C)^T,  t = -R m                          (read; M_3x3, m = rotation, translation)
// The world frame is left as it is. Intrinsics may sit at the top level (shared) or in each
// frame (a frame's value wins); they are pixels in the convention of camera_io.hpp (nerfstudio
// adds 0.5 to pixel indices, the top-left pixel centre is (0.5, 0.5)), so K passes unchanged.
// The writer puts shared intrinsics at the top level and per-frame ones otherwise.
// The reader ignores other keys (applied_transform, mask_path, ...), accepts 3x4 matrices, and
// drops lens distortion (k1..k4, p1, p2) with a warning; it takes the rotation part within 1e-5
// of a rotation (Blender exports float32) and projects it onto the nearest rotation.
#pragma once

#include "io/camera_io.hpp"

#include <string>
#include <vector>

namespace gcray::io {

// Reads transforms.json. Throws InvalidArgument naming the file, the frame index and the field
// when the file is missing or malformed, a field is missing (in the frame and at the top level)
// or has the wrong type, a number is NaN/inf, the matrix is not a rigid camera-to-world
// transform, a focal length is not positive, or camera_model is not a perspective model.
CameraSet read_transforms_json(const std::string& path);

// Writes transforms.json atomically. Throws InvalidArgument naming the file and camera index for
// a camera check_camera rejects, a K with skew, or an empty image name; nothing is written then.
void write_transforms_json(const std::string& path, const std::vector<ViewCamera>& views);

} // namespace gcray::io
