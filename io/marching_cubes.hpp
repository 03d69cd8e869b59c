// Marching cubes on an SDF grid through VTK's vtkFlyingEdges3D: the last step of reconstruction
// (DESIGN.md section 8), from the SDF kernel's grid to a triangle mesh.
#pragma once

#include "model/geometry/mesh.hpp"

#include <cstddef>
#include <vector>

namespace gcray::io {

// The iso-surface {sdf = iso} of a G x G x G grid of SDF values spanning [-bound, bound]^3 in
// the layout of ops::sdf_grid: values[x + G (y + G z)] = sdf(-B + x h, -B + y h, -B + z h),
// h = 2B / (G - 1), x fastest.
//
// Faces point outwards (towards increasing SDF, i.e. out of an object whose SDF is negative
// inside), and every crossed grid edge is one vertex shared by its faces, so the mesh is closed
// wherever the surface stays inside the grid (a surface cut by the grid's boundary is open
// there). Grid values within 1e-4 h of iso are moved out to iso +- 1e-4 h (keeping their side;
// values equal to iso count as above), so every vertex lies at least about that far inside its
// edge: the vertices of edges that meet at one grid point stay apart, also in float, and no
// triangle collapses. The surface moves by at most 1e-4 h for it. Returns an
// empty mesh when no grid edge crosses iso. Throws InvalidArgument for G < 2, a value count
// other than G^3, a bound that is not finite and > 0, a non-finite iso, or a NaN or infinite
// value (named by its grid index).
geom::TriangleMesh marching_cubes(const float* values, std::size_t count, int resolution,
                                  double bound, double iso = 0.0);
geom::TriangleMesh marching_cubes(const std::vector<float>& values, int resolution, double bound,
                                  double iso = 0.0);
geom::TriangleMesh marching_cubes(const std::vector<double>& values, int resolution, double bound,
                                  double iso = 0.0);

} // namespace gcray::io
