// Guaranteed bounds of a procedural object's surface, and its normalisation to the unit sphere.
// The bounds come from an octree over the object: a cell of half-diagonal q whose centre has
// |d| > q holds no surface point because d is Lipschitz 1, so the surviving finest cells cover
// the whole surface. Bounds over those cells are therefore conservative (never too small) and
// tight to about one cell.
#pragma once

#include "model/scenes/procedural.hpp"

#include <Eigen/Core>

namespace gcray::scenes {

struct SurfaceBounds {
    Eigen::Vector3d lo = Eigen::Vector3d::Zero(), hi = Eigen::Vector3d::Zero(); // box around it
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();                           // (lo + hi) / 2
    double radius = 0.0;    // no surface point is farther than this from centre
    double cell_size = 0.0; // edge of the finest cells, the slack of the bounds
    std::size_t cells = 0;  // finest cells that may hold surface; 0: the object is empty
};

// Bounds from an octree of `depth` levels over the union parts' bounding spheres.
SurfaceBounds bound_surface(const ProceduralObject& object, int depth = 7);

// The object moved and scaled so that its bounds' centre is the origin and the bound radius is
// 1; throws InvalidArgument when the object has no surface.
ProceduralObject normalized_to_unit_sphere(const ProceduralObject& object, int depth = 7);

// The object under x -> scale * x + translation (scale > 0); distances scale by `scale`. Only
// the geometry moves: textures stay defined in world coordinates.
ProceduralObject scaled_and_moved(const ProceduralObject& object, double scale,
                                  const Eigen::Vector3d& translation);

} // namespace gcray::scenes
