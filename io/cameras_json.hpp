// Our cameras.json (DESIGN.md section 7: one per scene folder, beside images/), version 1:
//
//   { "format": "gcray.cameras", "version": 1,
//     "convention": "opencv: x_cam = R x_world + t; pixel (0,0) = top-left image corner",
//     "cameras": [ { "image": "images/000.png", "width": 64, "height": 64,
//                    "K": [[fx, s, cx], [0, fy, cy], [0, 0, 1]],
//                    "R": [[..3..], [..3..], [..3..]],   // world -> camera, rows
//                    "t": [tx, ty, tz] }, ... ] }
//
// "image" is relative to the file's folder. Numbers are written as the shortest decimal that
// reads back to the same double, so write -> read is exact. "format" and "convention" are for
// people; the reader checks "version" (and "format" when present) and every camera field.
#pragma once

#include "io/camera_io.hpp"

#include <string>
#include <vector>

namespace gcray::io {

// Reads cameras.json. Throws InvalidArgument naming the file (and the camera index and field)
// when the file is missing or malformed, a field is missing or has the wrong type, a number is
// NaN/inf, R is not a rotation, K has a non-positive focal length, or the version is unknown.
CameraSet read_cameras_json(const std::string& path);

// Writes cameras.json atomically. Throws InvalidArgument naming the file and camera index for a
// camera that check_camera rejects or an empty image name; nothing is written then.
void write_cameras_json(const std::string& path, const std::vector<ViewCamera>& views);

} // namespace gcray::io
