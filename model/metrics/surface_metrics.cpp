// Surface metrics through kd-tree nearest neighbours between surface samples.
#include "model/metrics/surface_metrics.hpp"

#include "model/geometry/kdtree.hpp"
#include "model/scenes/random.hpp"
#include "runtime/error.hpp"

#include <algorithm>
#include <cmath>
#include <string>

namespace gcray::metrics {
namespace {

// Nearest-neighbour distances from `from` into `into`, and |n . n_nearest| for each.
struct Directed {
    std::vector<double> distance;
    std::vector<double> normal_agreement;
};

Directed directed(const geom::SurfaceSamples& from, const geom::SurfaceSamples& into,
                  const geom::KdTree& tree) {
    Directed d;
    d.distance.resize(from.points.size());
    d.normal_agreement.resize(from.points.size());
    for (std::size_t i = 0; i < from.points.size(); ++i) {
        const auto nn = tree.nearest(from.points[i]);
        d.distance[i] = std::sqrt(nn.distance_squared);
        d.normal_agreement[i] = std::abs(from.normals[i].dot(into.normals[nn.index]));
    }
    return d;
}

double mean(const std::vector<double>& v) {
    double sum = 0.0;
    for (double x : v)
        sum += x;
    return sum / static_cast<double>(v.size());
}

double share_below(const std::vector<double>& v, double threshold) {
    const auto n = std::count_if(v.begin(), v.end(), [&](double x) { return x < threshold; });
    return static_cast<double>(n) / static_cast<double>(v.size());
}

void check_samples(const geom::SurfaceSamples& s, const char* which) {
    if (s.points.empty())
        throw InvalidArgument(std::string("compare_samples: the ") + which + " samples are empty");
    if (s.points.size() != s.normals.size())
        throw InvalidArgument(std::string("compare_samples: the ") + which + " samples have " +
                              std::to_string(s.points.size()) + " points but " +
                              std::to_string(s.normals.size()) + " normals");
}

} // namespace

double unit_cube_scale(const geom::TriangleMesh& mesh) {
    geom::check_mesh(mesh, "unit_cube_scale");
    double extent = 0.0;
    for (const auto& f : mesh.faces) {
        for (int k = 0; k < 3; ++k)
            extent = std::max(extent, mesh.vertices[f[k]].cwiseAbs().maxCoeff());
    }
    return 0.5 / extent; // extent > 0: check_mesh rejects zero area
}

SurfaceScores compare_samples(const geom::SurfaceSamples& predicted,
                              const geom::SurfaceSamples& ground_truth,
                              const std::vector<double>& thresholds) {
    check_samples(predicted, "predicted");
    check_samples(ground_truth, "ground-truth");
    const geom::KdTree pred_tree(predicted.points), truth_tree(ground_truth.points);
    const Directed to_truth = directed(predicted, ground_truth, truth_tree);
    const Directed to_pred = directed(ground_truth, predicted, pred_tree);

    SurfaceScores s;
    s.accuracy = mean(to_truth.distance);
    s.completeness = mean(to_pred.distance);
    s.chamfer_l1 = 0.5 * (s.accuracy + s.completeness);
    s.hausdorff = std::max(*std::max_element(to_truth.distance.begin(), to_truth.distance.end()),
                           *std::max_element(to_pred.distance.begin(), to_pred.distance.end()));
    s.normal_consistency = 0.5 * (mean(to_truth.normal_agreement) + mean(to_pred.normal_agreement));
    for (double tau : thresholds) {
        FScore f;
        f.threshold = tau;
        f.precision = share_below(to_truth.distance, tau);
        f.recall = share_below(to_pred.distance, tau);
        f.f = f.precision + f.recall > 0.0 ? 2.0 * f.precision * f.recall / (f.precision + f.recall)
                                           : 0.0;
        s.f_scores.push_back(f);
    }
    return s;
}

SurfaceScores surface_metrics(const geom::TriangleMesh& predicted,
                              const geom::TriangleMesh& ground_truth,
                              const SurfaceMetricOptions& options) {
    geom::check_mesh(predicted, "surface_metrics (predicted mesh)");
    geom::check_mesh(ground_truth, "surface_metrics (ground-truth mesh)");
    if (options.samples == 0)
        throw InvalidArgument("surface_metrics: the sample count is 0");
    const double scale = options.fit_ground_truth_to_cube ? unit_cube_scale(ground_truth) : 1.0;
    auto scaled = [&](const geom::TriangleMesh& mesh) {
        geom::TriangleMesh out = mesh;
        for (auto& v : out.vertices)
            v *= scale;
        return out;
    };
    const auto pred_samples = geom::sample_surface(scaled(predicted), options.samples,
                                                   scenes::derive_seed(options.seed, 0));
    const auto truth_samples = geom::sample_surface(scaled(ground_truth), options.samples,
                                                    scenes::derive_seed(options.seed, 1));
    SurfaceScores s = compare_samples(pred_samples, truth_samples, options.thresholds);
    s.scale = scale;
    return s;
}

} // namespace gcray::metrics
