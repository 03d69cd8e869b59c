// Surface and SDF scores in a subset's normalised frame (surface_scores.hpp).
#include "model/infer/surface_scores.hpp"

#include "runtime/error.hpp"

#include <cmath>
#include <limits>
#include <string>

namespace gcray::infer {

metrics::SurfaceScores empty_surface_scores(const std::vector<double>& thresholds) {
    metrics::SurfaceScores s;
    const double inf = std::numeric_limits<double>::infinity();
    s.accuracy = s.completeness = s.chamfer_l1 = s.hausdorff = inf;
    s.normal_consistency = 0.0;
    for (double t : thresholds)
        s.f_scores.push_back({t, 0.0, 0.0, 0.0});
    return s;
}

metrics::SurfaceScores score_surface(const geom::TriangleMesh& predicted,
                                     const geom::TriangleMesh& ground_truth,
                                     const geom::SimilarityTransform& world_to_normalized,
                                     const SurfaceScoreOptions& options) {
    geom::check_mesh(ground_truth, "score_surface: ground truth");
    if (predicted.empty())
        return empty_surface_scores(options.thresholds);
    metrics::SurfaceMetricOptions m;
    m.samples = options.samples;
    m.seed = options.seed;
    m.thresholds = options.thresholds;
    return metrics::surface_metrics(predicted,
                                    geom::transform_mesh(ground_truth, world_to_normalized), m);
}

double sdf_l1(const std::vector<float>& predicted, const std::vector<double>& truth) {
    if (predicted.empty() || predicted.size() != truth.size())
        throw InvalidArgument("sdf_l1: " + std::to_string(predicted.size()) +
                              " predicted values for " + std::to_string(truth.size()) +
                              " ground-truth ones");
    double sum = 0.0;
    for (std::size_t i = 0; i < predicted.size(); ++i)
        sum += std::abs(static_cast<double>(predicted[i]) - truth[i]);
    return sum / static_cast<double>(predicted.size());
}

} // namespace gcray::infer
