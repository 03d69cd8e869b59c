// Seeded camera rigs around an object at the origin (DESIGN.md section 7): azimuth, elevation,
// distance and vertical field of view drawn uniformly, looking at the centre with a small
// jitter, up = +z.
#pragma once

#include "model/geometry/camera.hpp"

#include <cstdint>
#include <vector>

namespace gcray::scenes {

struct CameraRanges {
    double azimuth_min_deg = 0.0, azimuth_max_deg = 360.0;
    double elevation_min_deg = -10.0, elevation_max_deg = 60.0; // must stay inside (-90, 90)
    double distance_min = 2.0, distance_max = 3.0;              // of the eye from the origin
    double fov_min_deg = 30.0, fov_max_deg = 50.0;              // vertical field of view
    double target_jitter = 0.05; // the look-at point is uniform in a ball of this radius
};

// Camera `index` of the rig of `seed`. Each camera has its own sub-stream, so camera i is the
// same whatever the rig size. Reproducible across machines up to the last bits of the libm
// sin/cos of the angles.
geom::Camera sample_camera(std::uint64_t seed, int index, int width, int height,
                           const CameraRanges& ranges = {});

// Cameras 0 .. count-1 of the rig of `seed`. Throws InvalidArgument for count < 1, a
// non-positive image size or unusable ranges.
std::vector<geom::Camera> sample_cameras(std::uint64_t seed, int count, int width, int height,
                                         const CameraRanges& ranges = {});

} // namespace gcray::scenes
