// The camera-pose metrics of DESIGN.md section 9: relative-rotation accuracy, translation
// accuracy in the normalised frame of section 4, and similarity-aligned camera-centre accuracy
// (RayDiffusion's protocol). All take the predicted and ground-truth cameras of one view set in
// the same order and throw InvalidArgument for sets of different size, fewer than two cameras,
// non-rotations or non-finite values. Angles come from geom::rotation_angle_deg and the
// normalised frame from geom::normalize_cameras, so they agree with the rest of the library.
#pragma once

#include "model/geometry/camera.hpp"
#include "model/geometry/normalize.hpp"

#include <Eigen/Core>

#include <limits>
#include <optional>
#include <string>
#include <vector>

namespace gcray::metrics {

struct RotationAccuracy {
    double accuracy = 0.0; // share of ordered pairs i != j with angle < threshold
    double threshold_deg = 15.0;
    // angle_deg[i * N + j] is the angle of (R^_i R^_j^T)(R_i R_j^T)^T; the diagonal is 0.
    std::vector<double> angle_deg;
};
RotationAccuracy rotation_accuracy(const std::vector<geom::Camera>& predicted,
                                   const std::vector<geom::Camera>& ground_truth,
                                   double threshold_deg = 15.0);

struct TranslationAccuracy {
    double accuracy = 0.0; // share of cameras i >= 1 with error < threshold
    double threshold = 0.1;
    // |c^_i - c_i| with both sets in their normalised frames (geom::normalize_cameras); [0] is
    // 0 up to rounding, since both frames put camera 0 at (0, 0, -1).
    std::vector<double> centre_error;
    // Non-empty when the predicted cameras admit no normalised frame (parallel optical axes, a
    // scene centre behind camera 0): a failed prediction, scored as accuracy 0 with infinite
    // errors rather than thrown, so an evaluation can go on. The text says why.
    std::string predicted_frame_error;
};
// Each set is normalised about its own scene centre: the given one, or by default the
// least-squares point nearest its optical axes. Ground truth without a normalised frame throws.
TranslationAccuracy translation_accuracy(
    const std::vector<geom::Camera>& predicted, const std::vector<geom::Camera>& ground_truth,
    double threshold = 0.1,
    const std::optional<Eigen::Vector3d>& predicted_scene_centre = std::nullopt,
    const std::optional<Eigen::Vector3d>& ground_truth_scene_centre = std::nullopt);

// The least-squares similarity taking `from` onto `to` (Umeyama 1991). When `from` has no
// spread the best similarity has scale 0 (so, unlike other SimilarityTransforms, it has no
// inverse) and maps everything to the centroid of `to`.
geom::SimilarityTransform umeyama_similarity(const std::vector<Eigen::Vector3d>& from,
                                             const std::vector<Eigen::Vector3d>& to);

struct CentreAccuracy {
    double accuracy = 0.0; // share of all cameras with relative error < threshold
    double threshold = 0.1;
    std::vector<double> relative_error; // |S(c^_i) - c_i| / scene_scale
    double scene_scale = 0.0; // largest distance of a ground-truth centre from their centroid
    geom::SimilarityTransform alignment; // S, predicted centres -> ground-truth centres
};
// Trivially 1 for two cameras (a similarity maps any two points onto any two). Throws when the
// ground-truth centres coincide (no scene scale).
CentreAccuracy aligned_centre_accuracy(const std::vector<geom::Camera>& predicted,
                                       const std::vector<geom::Camera>& ground_truth,
                                       double threshold = 0.1);

// All three at the paper's thresholds.
struct PoseScores {
    RotationAccuracy rotation;
    TranslationAccuracy translation;
    CentreAccuracy centre;
};
PoseScores
pose_scores(const std::vector<geom::Camera>& predicted,
            const std::vector<geom::Camera>& ground_truth,
            const std::optional<Eigen::Vector3d>& predicted_scene_centre = std::nullopt,
            const std::optional<Eigen::Vector3d>& ground_truth_scene_centre = std::nullopt);

} // namespace gcray::metrics
