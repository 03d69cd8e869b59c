// Seeded, area-weighted point samples of a triangle mesh's surface with their face normals, as
// the surface metrics of DESIGN.md section 9 need them.
#pragma once

#include "model/geometry/mesh.hpp"

#include <Eigen/Core>

#include <cstddef>
#include <cstdint>
#include <vector>

namespace gcray::geom {

struct SurfaceSamples {
    std::vector<Eigen::Vector3d> points;
    std::vector<Eigen::Vector3d> normals; // unit normal of the face each point lies on
};

// Throws InvalidArgument naming the problem (with `what` first) when the mesh has no faces, a
// face index is out of range, a vertex is not finite, or the total area is zero.
void check_mesh(const TriangleMesh& mesh, const char* what);

double surface_area(const TriangleMesh& mesh);

// `count` points, each on a face drawn with probability proportional to its area and uniform
// within it; the same seed gives the same samples. Zero-area faces are never drawn.
SurfaceSamples sample_surface(const TriangleMesh& mesh, std::size_t count, std::uint64_t seed);

} // namespace gcray::geom
