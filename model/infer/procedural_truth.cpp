// The analytic SDF of a procedural object on a lattice of a frame (procedural_truth.hpp).
#include "model/infer/procedural_truth.hpp"

#include "runtime/error.hpp"

#include <cmath>
#include <cstddef>
#include <string>

namespace gcray::infer {

std::vector<double> procedural_sdf_grid(const scenes::ProceduralObject& object,
                                        const geom::SimilarityTransform& world_to_frame,
                                        int resolution, double bound) {
    if (resolution < 2)
        throw InvalidArgument("procedural_sdf_grid: resolution must be >= 2, got " +
                              std::to_string(resolution));
    if (!(std::isfinite(bound) && bound > 0.0))
        throw InvalidArgument("procedural_sdf_grid: bound must be finite and > 0, got " +
                              std::to_string(bound));
    const geom::SimilarityTransform to_world = world_to_frame.inverse();
    const int G = resolution;
    const double h = 2 * bound / (G - 1);
    std::vector<double> values(static_cast<std::size_t>(G) * static_cast<std::size_t>(G) *
                               static_cast<std::size_t>(G));
    std::size_t n = 0;
    for (int z = 0; z < G; ++z)
        for (int y = 0; y < G; ++y)
            for (int x = 0; x < G; ++x) {
                const Eigen::Vector3d p(-bound + x * h, -bound + y * h, -bound + z * h);
                values[n++] = world_to_frame.scale * object.evaluate(to_world.apply(p));
            }
    return values;
}

} // namespace gcray::infer
