// Triangle meshes of simple closed shapes with outward (counter-clockwise) faces, for tests and
// for the analytic-versus-mesh comparisons of the renderer and the metrics.
#pragma once

#include "model/geometry/mesh.hpp"

#include <Eigen/Core>

namespace gcray::geom {

// Icosahedron subdivided `subdivisions` times (each step splits every triangle into 4) with the
// vertices pushed onto the sphere: 20 * 4^s faces, 10 * 4^s + 2 vertices, near-uniform triangles.
TriangleMesh icosphere(int subdivisions, double radius = 1.0,
                       const Eigen::Vector3d& centre = Eigen::Vector3d::Zero());

// Latitude-longitude sphere with poles on the z axis: `stacks` >= 2 bands, `slices` >= 3 sectors.
TriangleMesh uv_sphere(int stacks, int slices, double radius = 1.0,
                       const Eigen::Vector3d& centre = Eigen::Vector3d::Zero());

// Axis-aligned box of the given half extents, 12 triangles.
TriangleMesh box_mesh(const Eigen::Vector3d& half_extents,
                      const Eigen::Vector3d& centre = Eigen::Vector3d::Zero());

// Torus around the z axis: tube radius `minor` at distance `major` from the axis, nu >= 3 segments
// around the axis and nv >= 3 around the tube (2 nu nv triangles).
TriangleMesh torus_mesh(double major, double minor, int nu, int nv);

// x -> scale * x + translation applied to every vertex.
TriangleMesh transformed(const TriangleMesh& mesh, double scale,
                         const Eigen::Vector3d& translation = Eigen::Vector3d::Zero());

// Volume enclosed by a closed mesh, positive when its faces point outward.
double signed_volume(const TriangleMesh& mesh);

} // namespace gcray::geom
