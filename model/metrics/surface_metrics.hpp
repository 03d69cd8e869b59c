// The surface metrics of DESIGN.md section 9 between a predicted and a ground-truth mesh: both
// are scaled (about the origin of the normalised frame) by the factor that fits the ground
// truth into [-0.5, 0.5]^3, sampled (area-weighted, seeded, with face normals) and compared
// through nearest neighbours among the samples.
#pragma once

#include "model/geometry/mesh.hpp"
#include "model/geometry/mesh_sampling.hpp"

#include <cstddef>
#include <cstdint>
#include <vector>

namespace gcray::metrics {

struct FScore {
    double threshold = 0.0;
    double precision = 0.0; // share of predicted samples within threshold of a ground-truth one
    double recall = 0.0;    // share of ground-truth samples within threshold of a predicted one
    double f = 0.0;         // 2 P R / (P + R), 0 when both are 0
};

struct SurfaceScores {
    double accuracy = 0.0;           // mean distance predicted -> nearest ground-truth sample
    double completeness = 0.0;       // mean distance ground truth -> nearest predicted sample
    double chamfer_l1 = 0.0;         // (accuracy + completeness) / 2
    double hausdorff = 0.0;          // max of the two directed Hausdorff distances
    double normal_consistency = 0.0; // mean |n . n_nearest| over both directions, halved
    std::vector<FScore> f_scores;    // one per threshold, in the order asked
    double scale = 1.0;              // the factor applied to both meshes before sampling
};

struct SurfaceMetricOptions {
    std::size_t samples = 100000; // per mesh
    std::uint64_t seed = 0;       // the two meshes get distinct sub-streams of it
    std::vector<double> thresholds{0.05, 0.01};
    bool fit_ground_truth_to_cube = true; // false: compare the meshes as given (scale 1)
};

// Throws InvalidArgument (naming which mesh) for an empty or malformed mesh.
SurfaceScores surface_metrics(const geom::TriangleMesh& predicted,
                              const geom::TriangleMesh& ground_truth,
                              const SurfaceMetricOptions& options = {});

// The same scores from given samples (no scaling).
SurfaceScores compare_samples(const geom::SurfaceSamples& predicted,
                              const geom::SurfaceSamples& ground_truth,
                              const std::vector<double>& thresholds = {0.05, 0.01});

// 0.5 / max |coordinate| over the vertices the faces use: scaling about the origin by it fits
// the mesh into [-0.5, 0.5]^3 and touches the cube.
double unit_cube_scale(const geom::TriangleMesh& mesh);

} // namespace gcray::metrics
