// SDF grids to meshes and surface scores (sdf_mesh.hpp).
#include "io/sdf_mesh.hpp"

#include "io/marching_cubes.hpp"
#include "model/infer/procedural_truth.hpp"

namespace gcray::io {

geom::TriangleMesh sdf_mesh(Context& ctx, infer::SdfGridEvaluator& grid, net::GCRayNet& net,
                            const net::BatchSize& s, int scene_b) {
    return marching_cubes(grid.evaluate_near_surface(ctx, net, s, scene_b), grid.resolution(),
                          grid.bound());
}

geom::TriangleMesh procedural_mesh(const scenes::ProceduralObject& object, int resolution,
                                   double bound) {
    return marching_cubes(infer::procedural_sdf_grid(object, {}, resolution, bound), resolution,
                          bound);
}

metrics::SurfaceScores score_sdf_grid(const std::vector<float>& values, int resolution,
                                      double bound, const geom::TriangleMesh& ground_truth,
                                      const geom::SimilarityTransform& world_to_normalized,
                                      const infer::SurfaceScoreOptions& options) {
    return infer::score_surface(marching_cubes(values, resolution, bound), ground_truth,
                                world_to_normalized, options);
}

} // namespace gcray::io
