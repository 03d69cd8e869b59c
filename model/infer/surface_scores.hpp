// Surface and SDF scores of a prediction in the normalised frame of a view subset (DESIGN.md
// section 9, "Surface"): the predicted mesh against the GT mesh moved into that frame, through
// metrics::surface_metrics (both scaled by the factor that fits the GT into [-0.5, 0.5]^3), with
// the F-scores at 0.05 and 0.01 and CD-L1. Validation and `gcray eval` share this; they differ
// only in the sample count.
#pragma once

#include "model/geometry/mesh.hpp"
#include "model/geometry/normalize.hpp"
#include "model/metrics/surface_metrics.hpp"

#include <cstddef>
#include <cstdint>
#include <vector>

namespace gcray::infer {

struct SurfaceScoreOptions {
    std::size_t samples = 100000; // per mesh: the protocol's; validation uses ~20000 to be fast
    std::uint64_t seed = 0;
    std::vector<double> thresholds{0.05, 0.01};
};

// predicted: in the subset's normalised frame (the model's output frame); ground_truth: in the
// world frame, moved by world_to_normalized. An empty prediction (a network whose SDF does not
// cross zero in the grid) scores as empty_surface_scores, not as an error: it is a miss that
// validation and evaluation must count. Throws InvalidArgument for an empty or malformed GT.
metrics::SurfaceScores score_surface(const geom::TriangleMesh& predicted,
                                     const geom::TriangleMesh& ground_truth,
                                     const geom::SimilarityTransform& world_to_normalized,
                                     const SurfaceScoreOptions& options = {});

// The scores of no surface: precision, recall and every F-score 0, distances +inf, normal
// consistency 0, scale 1.
metrics::SurfaceScores empty_surface_scores(const std::vector<double>& thresholds);

// mean |predicted - truth| over the grid (e.g. SdfGridEvaluator's values against
// procedural_sdf_grid's on the same lattice). Throws InvalidArgument for different or zero sizes.
double sdf_l1(const std::vector<float>& predicted, const std::vector<double>& truth);

} // namespace gcray::infer
