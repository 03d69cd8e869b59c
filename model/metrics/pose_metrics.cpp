// Camera-pose metrics.
#include "model/metrics/pose_metrics.hpp"

#include "model/geometry/rotation.hpp"
#include "runtime/error.hpp"

#include <Eigen/LU>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <string>

namespace gcray::metrics {
namespace {

void check_set(const std::vector<geom::Camera>& cameras, const char* which, const char* metric) {
    for (std::size_t i = 0; i < cameras.size(); ++i) {
        const geom::Camera& c = cameras[i];
        const std::string where =
            std::string(metric) + ": " + which + " camera " + std::to_string(i);
        if (!c.R.allFinite() || !c.t.allFinite())
            throw InvalidArgument(where + " has a non-finite R or t");
        if (!geom::is_rotation(c.R, 1e-6))
            throw InvalidArgument(where + ": R is not a rotation (R^T R != I or det R <= 0)");
    }
}

void check_pair(const std::vector<geom::Camera>& predicted,
                const std::vector<geom::Camera>& ground_truth, const char* metric) {
    if (predicted.size() != ground_truth.size())
        throw InvalidArgument(std::string(metric) + ": " + std::to_string(predicted.size()) +
                              " predicted cameras but " + std::to_string(ground_truth.size()) +
                              " ground-truth cameras");
    if (predicted.size() < 2)
        throw InvalidArgument(std::string(metric) + ": needs at least two cameras, got " +
                              std::to_string(predicted.size()));
    check_set(predicted, "predicted", metric);
    check_set(ground_truth, "ground-truth", metric);
}

std::vector<Eigen::Vector3d> centres(const std::vector<geom::Camera>& cameras) {
    std::vector<Eigen::Vector3d> out;
    out.reserve(cameras.size());
    for (const auto& c : cameras)
        out.push_back(c.centre());
    return out;
}

} // namespace

RotationAccuracy rotation_accuracy(const std::vector<geom::Camera>& predicted,
                                   const std::vector<geom::Camera>& ground_truth,
                                   double threshold_deg) {
    check_pair(predicted, ground_truth, "rotation_accuracy");
    const std::size_t n = predicted.size();
    RotationAccuracy out;
    out.threshold_deg = threshold_deg;
    out.angle_deg.assign(n * n, 0.0);
    std::size_t hits = 0;
    for (std::size_t i = 0; i < n; ++i) {
        for (std::size_t j = 0; j < n; ++j) {
            if (i == j)
                continue;
            const Eigen::Matrix3d rel_pred = predicted[i].R * predicted[j].R.transpose();
            const Eigen::Matrix3d rel_gt = ground_truth[i].R * ground_truth[j].R.transpose();
            const double angle = geom::rotation_angle_deg(rel_pred, rel_gt);
            out.angle_deg[i * n + j] = angle;
            hits += angle < threshold_deg ? 1 : 0;
        }
    }
    out.accuracy = static_cast<double>(hits) / static_cast<double>(n * (n - 1));
    return out;
}

TranslationAccuracy translation_accuracy(const std::vector<geom::Camera>& predicted,
                                         const std::vector<geom::Camera>& ground_truth,
                                         double threshold,
                                         const std::optional<Eigen::Vector3d>& predicted_centre,
                                         const std::optional<Eigen::Vector3d>& truth_centre) {
    check_pair(predicted, ground_truth, "translation_accuracy");
    geom::NormalizeOptions truth_options, pred_options;
    truth_options.centre = truth_centre;
    pred_options.centre = predicted_centre;
    const auto truth = geom::normalize_cameras(ground_truth, truth_options).cameras;
    TranslationAccuracy out;
    out.threshold = threshold;
    std::vector<geom::Camera> pred;
    try {
        pred = geom::normalize_cameras(predicted, pred_options).cameras;
    } catch (const InvalidArgument& e) {
        out.predicted_frame_error = e.what();
        out.centre_error.assign(predicted.size(), std::numeric_limits<double>::infinity());
        return out;
    }
    std::size_t hits = 0;
    for (std::size_t i = 0; i < pred.size(); ++i) {
        out.centre_error.push_back((pred[i].centre() - truth[i].centre()).norm());
        if (i > 0)
            hits += out.centre_error.back() < threshold ? 1 : 0;
    }
    out.accuracy = static_cast<double>(hits) / static_cast<double>(pred.size() - 1);
    return out;
}

geom::SimilarityTransform umeyama_similarity(const std::vector<Eigen::Vector3d>& from,
                                             const std::vector<Eigen::Vector3d>& to) {
    if (from.size() != to.size() || from.empty())
        throw InvalidArgument("umeyama_similarity: needs two equally long, non-empty point sets (" +
                              std::to_string(from.size()) + " and " + std::to_string(to.size()) +
                              ")");
    const double n = static_cast<double>(from.size());
    Eigen::Vector3d from_mean = Eigen::Vector3d::Zero(), to_mean = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < from.size(); ++i) {
        if (!from[i].allFinite() || !to[i].allFinite())
            throw InvalidArgument("umeyama_similarity: point " + std::to_string(i) +
                                  " is not finite");
        from_mean += from[i] / n;
        to_mean += to[i] / n;
    }
    // Cross-covariance of the centred sets and the spread of `from`.
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    double from_spread = 0.0, to_spread = 0.0;
    for (std::size_t i = 0; i < from.size(); ++i) {
        const Eigen::Vector3d a = from[i] - from_mean, b = to[i] - to_mean;
        cov += b * a.transpose() / n;
        from_spread += a.squaredNorm() / n;
        to_spread += b.squaredNorm() / n;
    }
    geom::SimilarityTransform s;
    if (from_spread <= 1e-24 * std::max(to_spread, 1e-300)) {
        s.scale = 0.0;
        s.translation = to_mean;
        return s;
    }
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
    // A reflection in U V^T is turned into the nearest rotation by flipping the weakest axis.
    Eigen::Vector3d sign(1.0, 1.0, 1.0);
    if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0.0)
        sign(2) = -1.0;
    s.rotation = svd.matrixU() * sign.asDiagonal() * svd.matrixV().transpose();
    s.scale = svd.singularValues().dot(sign) / from_spread;
    s.translation = to_mean - s.scale * (s.rotation * from_mean);
    return s;
}

CentreAccuracy aligned_centre_accuracy(const std::vector<geom::Camera>& predicted,
                                       const std::vector<geom::Camera>& ground_truth,
                                       double threshold) {
    check_pair(predicted, ground_truth, "aligned_centre_accuracy");
    const auto pred = centres(predicted), truth = centres(ground_truth);
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (const auto& c : truth)
        centroid += c;
    centroid /= static_cast<double>(truth.size());
    CentreAccuracy out;
    out.threshold = threshold;
    double magnitude = 0.0;
    for (const auto& c : truth) {
        out.scene_scale = std::max(out.scene_scale, (c - centroid).norm());
        magnitude = std::max(magnitude, c.norm());
    }
    // Relative test: coincident centres leave a rounding-sized spread, not exactly 0.
    if (!(out.scene_scale > 1e-12 * magnitude) || !(out.scene_scale > 0.0))
        throw InvalidArgument("aligned_centre_accuracy: the ground-truth camera centres coincide, "
                              "so there is no scene scale");
    out.alignment = umeyama_similarity(pred, truth);
    std::size_t hits = 0;
    for (std::size_t i = 0; i < pred.size(); ++i) {
        out.relative_error.push_back((out.alignment.apply(pred[i]) - truth[i]).norm() /
                                     out.scene_scale);
        hits += out.relative_error.back() < threshold ? 1 : 0;
    }
    out.accuracy = static_cast<double>(hits) / static_cast<double>(pred.size());
    return out;
}

PoseScores pose_scores(const std::vector<geom::Camera>& predicted,
                       const std::vector<geom::Camera>& ground_truth,
                       const std::optional<Eigen::Vector3d>& predicted_scene_centre,
                       const std::optional<Eigen::Vector3d>& ground_truth_scene_centre) {
    return {rotation_accuracy(predicted, ground_truth),
            translation_accuracy(predicted, ground_truth, 0.1, predicted_scene_centre,
                                 ground_truth_scene_centre),
            aligned_centre_accuracy(predicted, ground_truth)};
}

} // namespace gcray::metrics
