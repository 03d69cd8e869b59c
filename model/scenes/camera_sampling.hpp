// Seeded camera rigs around an object at the origin (DESIGN.md section 7): azimuth, elevation,
// vertical field of view and the share of the image height the object's bounding sphere spans
// drawn uniformly, the distance following from the last two, looking at the centre with a small
// jitter, up = +z.
#pragma once

#include "model/geometry/camera.hpp"

#include <cstdint>
#include <vector>

namespace gcray::scenes {

struct CameraRanges {
    double azimuth_min_deg = 0.0, azimuth_max_deg = 360.0;
    double elevation_min_deg = -10.0, elevation_max_deg = 60.0; // must stay inside (-90, 90)
    double fov_min_deg = 30.0, fov_max_deg = 50.0;              // vertical field of view
    // The bounding sphere (radius bounding_radius about the origin) spans this share of the
    // image height when seen on the optical axis: its silhouette's half-angle is
    // atan(span tan(fov / 2)), so the eye is at distance
    // bounding_radius / sin(atan(span tan(fov / 2))) (2.47 to 6.3 for the defaults).
    double span_min = 0.60, span_max = 0.95; // inside (0, 1]
    double bounding_radius = 1.0;            // objects are normalised to the unit sphere
    // The look-at point is uniform in a ball of this radius (a shift of the object in the image
    // of about jitter / distance / tan(fov / 2) of the half height, under 3% here).
    double target_jitter = 0.02;
    // Dense captures (e.g. 30 views for COLMAP): camera i's azimuth and elevation are point i of
    // a Kronecker sequence (steps of the golden ratio and sqrt 2 in the two unit ranges, from a
    // start drawn from the seed) instead of independent draws, so every prefix of the rig covers
    // the band evenly; 30 independent azimuths leave gaps of ~50 degrees, too wide for feature
    // matching to bridge. Training rigs keep independent draws: with this, the relative pose of
    // cameras i and j would depend on i - j.
    bool low_discrepancy = false;
};

// The eye distance at which a sphere of `radius` about the look-at point spans `span` of the
// image height of a camera with vertical field of view `fov_rad`.
double framing_distance(double span, double fov_rad, double radius = 1.0);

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
