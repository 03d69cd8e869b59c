// Bounding-box centring and farthest-vertex scaling of a mesh.
#include "model/geometry/mesh_normalize.hpp"

#include "model/geometry/bvh.hpp"
#include "runtime/error.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace gcray::geom {

SimilarityTransform unit_sphere_transform(const TriangleMesh& mesh, double radius) {
    if (!(radius > 0.0) || !std::isfinite(radius))
        throw InvalidArgument("unit_sphere_transform: radius must be finite and > 0, got " +
                              std::to_string(radius));
    validate_mesh(mesh, "unit_sphere_transform");
    // Only vertices that faces use: files often carry stray points far from the object.
    std::vector<char> used(mesh.vertices.size(), 0);
    for (const Eigen::Vector3i& f : mesh.faces)
        used[f[0]] = used[f[1]] = used[f[2]] = 1;
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector3d hi = -lo;
    for (std::size_t i = 0; i < mesh.vertices.size(); ++i)
        if (used[i]) {
            lo = lo.cwiseMin(mesh.vertices[i]);
            hi = hi.cwiseMax(mesh.vertices[i]);
        }
    const Eigen::Vector3d centre = 0.5 * (lo + hi);
    double far_sq = 0.0;
    for (std::size_t i = 0; i < mesh.vertices.size(); ++i)
        if (used[i])
            far_sq = std::max(far_sq, (mesh.vertices[i] - centre).squaredNorm());
    const double far = std::sqrt(far_sq);
    // Relative to the position: a mesh collapsed to one point has no size to normalise.
    if (!(far > 1e-12 * std::max(1.0, centre.norm())))
        throw InvalidArgument("unit_sphere_transform: all vertices are at one point");
    SimilarityTransform T;
    T.scale = radius / far;
    T.translation = -T.scale * centre;
    return T;
}

SimilarityTransform normalize_to_unit_sphere(TriangleMesh& mesh, double radius) {
    const SimilarityTransform T = unit_sphere_transform(mesh, radius);
    for (Eigen::Vector3d& v : mesh.vertices)
        v = T.apply(v);
    return T;
}

} // namespace gcray::geom
