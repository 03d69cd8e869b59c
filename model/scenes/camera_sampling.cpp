// Seeded camera rigs around the origin.
#include "model/scenes/camera_sampling.hpp"

#include "model/scenes/random.hpp"
#include "runtime/error.hpp"

#include <cmath>
#include <string>

namespace gcray::scenes {
namespace {

constexpr double deg = 3.14159265358979323846 / 180.0;

void check_range(double lo, double hi, const char* name) {
    if (!std::isfinite(lo) || !std::isfinite(hi) || lo > hi)
        throw InvalidArgument(std::string("camera sampling: ") + name + " range [" +
                              std::to_string(lo) + ", " + std::to_string(hi) + "] is not valid");
}

void check(const CameraRanges& r, int width, int height) {
    if (width <= 0 || height <= 0)
        throw InvalidArgument("camera sampling: image size " + std::to_string(width) + "x" +
                              std::to_string(height) + " is not positive");
    check_range(r.azimuth_min_deg, r.azimuth_max_deg, "azimuth");
    check_range(r.elevation_min_deg, r.elevation_max_deg, "elevation");
    check_range(r.span_min, r.span_max, "span");
    check_range(r.fov_min_deg, r.fov_max_deg, "field of view");
    if (r.span_min <= 0.0 || r.span_max > 1.0)
        throw InvalidArgument("camera sampling: the span must lie in (0, 1] (a sphere that "
                              "fills more than the image height is cut off)");
    if (!(r.bounding_radius > 0.0) || !std::isfinite(r.bounding_radius))
        throw InvalidArgument("camera sampling: bounding radius must be positive");
    if (r.elevation_min_deg <= -89.0 || r.elevation_max_deg >= 89.0)
        throw InvalidArgument("camera sampling: elevation must stay inside (-89, 89) degrees, "
                              "or the view direction meets the +z up vector");
    if (r.fov_min_deg <= 0.0 || r.fov_max_deg >= 180.0)
        throw InvalidArgument("camera sampling: field of view must be inside (0, 180) degrees");
    // The nearest eye is the one of the largest span and field of view.
    const double nearest = framing_distance(r.span_max, deg * r.fov_max_deg, r.bounding_radius);
    if (!(r.target_jitter >= 0.0) || nearest <= r.bounding_radius + 2.0 * r.target_jitter)
        throw InvalidArgument("camera sampling: target jitter " + std::to_string(r.target_jitter) +
                              " must be non-negative and well below the gap between the nearest "
                              "eye and the bounding sphere");
}

} // namespace

double framing_distance(double span, double fov_rad, double radius) {
    return radius / std::sin(std::atan(span * std::tan(0.5 * fov_rad)));
}

geom::Camera sample_camera(std::uint64_t seed, int index, int width, int height,
                           const CameraRanges& ranges) {
    check(ranges, width, height);
    if (index < 0)
        throw InvalidArgument("camera sampling: negative camera index " + std::to_string(index));
    SplitMix64 rng(derive_seed(seed, static_cast<std::uint64_t>(index)));
    double u_azimuth = rng.uniform(), u_elevation = rng.uniform();
    if (ranges.low_discrepancy) {
        SplitMix64 start(derive_seed(seed, 0x6b726f6eull)); // "kron": shared by the whole rig
        const double golden = 0.6180339887498949, root2 = 0.4142135623730950;
        u_azimuth = std::fmod(start.uniform() + golden * index, 1.0);
        u_elevation = std::fmod(start.uniform() + root2 * index, 1.0);
    }
    const double azimuth = deg * (ranges.azimuth_min_deg +
                                  (ranges.azimuth_max_deg - ranges.azimuth_min_deg) * u_azimuth);
    const double elevation =
        deg * (ranges.elevation_min_deg +
               (ranges.elevation_max_deg - ranges.elevation_min_deg) * u_elevation);
    const double span = rng.uniform(ranges.span_min, ranges.span_max);
    const double fov = deg * rng.uniform(ranges.fov_min_deg, ranges.fov_max_deg);
    const double distance = framing_distance(span, fov, ranges.bounding_radius);
    Eigen::Vector3d jitter;
    do {
        jitter = Eigen::Vector3d(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
    } while (jitter.squaredNorm() > 1.0);
    const Eigen::Vector3d eye =
        distance * Eigen::Vector3d(std::cos(elevation) * std::cos(azimuth),
                                   std::cos(elevation) * std::sin(azimuth), std::sin(elevation));
    return geom::Camera::look_at(eye, ranges.target_jitter * jitter, Eigen::Vector3d::UnitZ(), fov,
                                 width, height);
}

std::vector<geom::Camera> sample_cameras(std::uint64_t seed, int count, int width, int height,
                                         const CameraRanges& ranges) {
    if (count < 1)
        throw InvalidArgument("camera sampling: camera count " + std::to_string(count) +
                              " is below 1");
    std::vector<geom::Camera> cameras;
    cameras.reserve(static_cast<std::size_t>(count));
    for (int i = 0; i < count; ++i)
        cameras.push_back(sample_camera(seed, i, width, height, ranges));
    return cameras;
}

} // namespace gcray::scenes
