// Octree bounds of a procedural object's surface and its normalisation to the unit sphere.
#include "model/scenes/object_bounds.hpp"

#include "runtime/error.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace gcray::scenes {

SurfaceBounds bound_surface(const ProceduralObject& object, int depth) {
    object.validate();
    if (depth < 0 || depth > 12)
        throw InvalidArgument("bound_surface: depth " + std::to_string(depth) +
                              " is outside [0, 12]");
    // The solid lies inside the union parts (subtractions only remove material).
    const double inf = std::numeric_limits<double>::infinity();
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(inf), hi = Eigen::Vector3d::Constant(-inf);
    for (const Part& part : object.parts) {
        if (part.op != CsgOp::Union)
            continue;
        const double r = part.primitive.bounding_radius();
        lo = lo.cwiseMin(part.centre - Eigen::Vector3d::Constant(r));
        hi = hi.cwiseMax(part.centre + Eigen::Vector3d::Constant(r));
    }
    const Eigen::Vector3d root = 0.5 * (lo + hi);
    double half = 0.5 * (hi - lo).maxCoeff() * (1.0 + 1e-9);

    // Keep a cell while it may hold surface: |d(centre)| <= half-diagonal (plus rounding slack).
    std::vector<Eigen::Vector3d> level{root},
        next; // cell centres; all cells of a level share `half`
    for (int l = 0;; ++l) {
        const double reach = half * std::sqrt(3.0) * (1.0 + 1e-9) + 1e-12;
        next.clear();
        for (const Eigen::Vector3d& centre : level) {
            if (std::abs(object.evaluate(centre)) <= reach)
                next.push_back(centre);
        }
        level.swap(next);
        if (l == depth || level.empty())
            break;
        // Split every survivor into its 8 children.
        next.clear();
        next.reserve(level.size() * 8);
        const double quarter = 0.5 * half;
        for (const Eigen::Vector3d& centre : level) {
            for (int k = 0; k < 8; ++k) {
                const Eigen::Vector3d offset((k & 1) ? quarter : -quarter,
                                             (k & 2) ? quarter : -quarter,
                                             (k & 4) ? quarter : -quarter);
                next.push_back(centre + offset);
            }
        }
        level.swap(next);
        half = quarter;
    }

    SurfaceBounds bounds;
    bounds.cells = level.size();
    bounds.cell_size = 2.0 * half;
    if (level.empty())
        return bounds;
    lo = Eigen::Vector3d::Constant(inf);
    hi = Eigen::Vector3d::Constant(-inf);
    for (const Eigen::Vector3d& centre : level) {
        lo = lo.cwiseMin(centre - Eigen::Vector3d::Constant(half));
        hi = hi.cwiseMax(centre + Eigen::Vector3d::Constant(half));
    }
    bounds.lo = lo;
    bounds.hi = hi;
    bounds.centre = 0.5 * (lo + hi);
    for (const Eigen::Vector3d& centre : level) {
        // The cell's corner farthest from the centre.
        const Eigen::Vector3d far =
            (centre - bounds.centre).cwiseAbs() + Eigen::Vector3d::Constant(half);
        bounds.radius = std::max(bounds.radius, far.norm());
    }
    return bounds;
}

ProceduralObject scaled_and_moved(const ProceduralObject& object, double scale,
                                  const Eigen::Vector3d& translation) {
    if (!std::isfinite(scale) || scale <= 0.0 || !translation.allFinite())
        throw InvalidArgument("scaled_and_moved: scale must be positive and finite, got " +
                              std::to_string(scale));
    ProceduralObject out = object;
    for (Part& part : out.parts) {
        part.primitive = part.primitive.scaled(scale);
        part.centre = scale * part.centre + translation;
    }
    return out;
}

ProceduralObject normalized_to_unit_sphere(const ProceduralObject& object, int depth) {
    const SurfaceBounds bounds = bound_surface(object, depth);
    if (bounds.cells == 0 || !(bounds.radius > 0.0))
        throw InvalidArgument("normalized_to_unit_sphere: the object has no surface (its "
                              "subtractions remove all of it)");
    // A hair below 1 so that rounding in the scaled parameters cannot push it past the sphere.
    const double scale = (1.0 - 1e-9) / bounds.radius;
    return scaled_and_moved(object, scale, -scale * bounds.centre);
}

} // namespace gcray::scenes
