// Ground truth with noise and the mean-pose floor (see pose_sources.hpp).
#include "model/eval/pose_sources.hpp"

#include "model/geometry/normalize.hpp"
#include "model/geometry/rotation.hpp"
#include "model/scenes/camera_sampling.hpp"
#include "model/scenes/random.hpp"
#include "runtime/error.hpp"

#include <Eigen/SVD>

#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace gcray::eval {

namespace {

constexpr double kPi = 3.14159265358979323846;

// Standard normal by Box-Muller on SplitMix64, so the noise is the same with any standard library.
double gaussian(scenes::SplitMix64& rng) {
    const double u1 = 1.0 - rng.uniform(); // (0, 1]: log is finite
    const double u2 = rng.uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
}

Eigen::Vector3d gaussian3(scenes::SplitMix64& rng) {
    const double x = gaussian(rng), y = gaussian(rng), z = gaussian(rng);
    return {x, y, z};
}

double parse_number(const std::string& text, const std::string& spec) {
    char* end = nullptr;
    const double v = std::strtod(text.c_str(), &end);
    if (text.empty() || end != text.c_str() + text.size() || !std::isfinite(v) || v < 0.0)
        throw InvalidArgument("gt-noise:" + spec +
                              ": SIGMA must be a number >= 0 or ROT_DEG,CENTRE_SIGMA");
    return v;
}

std::string format_number(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%g", v);
    return buf;
}

} // namespace

GtNoise parse_gt_noise(const std::string& spec) {
    GtNoise noise;
    if (spec.empty())
        return noise;
    const size_t comma = spec.find(',');
    if (comma == std::string::npos) {
        noise.rotation_deg = parse_number(spec, spec);
        noise.centre_sigma = noise.rotation_deg * kPi / 180.0;
    } else {
        noise.rotation_deg = parse_number(spec.substr(0, comma), spec);
        noise.centre_sigma = parse_number(spec.substr(comma + 1), spec);
    }
    return noise;
}

GtNoisePoseSource::GtNoisePoseSource(GtNoise noise, std::string label)
    : noise_(noise), label_(std::move(label)) {
    if (label_.empty())
        label_ = "gt-noise:" + format_number(noise_.rotation_deg) + "," +
                 format_number(noise_.centre_sigma);
}

Prediction GtNoisePoseSource::predict(const EvalScene& scene, const std::vector<int>& views,
                                      std::uint64_t seed, bool /*want_mesh*/) {
    std::vector<geom::Camera> subset;
    for (int v : views)
        subset.push_back(scene.cameras.at(static_cast<size_t>(v)));
    geom::NormalizeOptions frame;
    frame.centre = scene.centre;
    const std::vector<geom::Camera> normalised = geom::normalize_cameras(subset, frame).cameras;

    scenes::SplitMix64 rng(seed);
    Prediction p;
    for (const geom::Camera& gt : normalised) {
        geom::Camera c = gt;
        // Axis and offset are drawn even for zero noise, so camera i's noise does not depend on
        // the noise size.
        const Eigen::Vector3d axis = gaussian3(rng);
        const Eigen::Vector3d offset = gaussian3(rng);
        if (noise_.rotation_deg > 0.0 && axis.norm() > 0.0)
            c.R = geom::axis_angle(axis, noise_.rotation_deg * kPi / 180.0) * gt.R;
        const Eigen::Vector3d centre = gt.centre() + noise_.centre_sigma * offset;
        c.t = -c.R * centre;
        p.cameras.emplace_back(c);
    }
    return p;
}

FloorPoseSource::FloorPoseSource(int rigs) {
    if (rigs < 1)
        throw InvalidArgument("floor: the mean pose needs at least one rig");
    Eigen::Matrix3d rotation_sum = Eigen::Matrix3d::Zero();
    Eigen::Vector3d centre_sum = Eigen::Vector3d::Zero();
    geom::NormalizeOptions frame;
    frame.centre = Eigen::Vector3d::Zero();
    for (int r = 0; r < rigs; ++r) {
        const std::vector<geom::Camera> rig =
            scenes::sample_cameras(static_cast<std::uint64_t>(r), 2, 64, 64);
        const geom::Camera second = geom::normalize_cameras(rig, frame).cameras[1];
        rotation_sum += second.R;
        centre_sum += second.centre();
    }
    // Chordal mean: the rotation nearest (Frobenius) the mean matrix.
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(rotation_sum, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
    D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0.0 ? -1.0 : 1.0;
    mean_.R = svd.matrixU() * D * svd.matrixV().transpose();
    mean_.t = -mean_.R * (centre_sum / static_cast<double>(rigs));
}

Prediction FloorPoseSource::predict(const EvalScene& scene, const std::vector<int>& views,
                                    std::uint64_t /*seed*/, bool /*want_mesh*/) {
    Prediction p;
    for (size_t i = 0; i < views.size(); ++i) {
        geom::Camera c = i == 0 ? geom::Camera{} : mean_;
        if (i == 0)
            c.t = Eigen::Vector3d(0.0, 0.0, 1.0);
        const geom::Camera& gt = scene.cameras.at(static_cast<size_t>(views[i]));
        c.K = gt.K;
        c.width = gt.width;
        c.height = gt.height;
        p.cameras.emplace_back(c);
    }
    return p;
}

} // namespace gcray::eval
