// Normalising a mesh into the unit sphere (DESIGN.md section 7: objects fit the unit sphere
// before the frame of section 4 is applied). The similarity is returned so that results can be
// mapped back, and composes with the other transforms of normalize.hpp.
#pragma once

#include "model/geometry/mesh.hpp"
#include "model/geometry/normalize.hpp"

namespace gcray::geom {

// The similarity x -> s (x - c) (no rotation) that puts the centre c of the bounding box of
// the vertices used by faces at the origin and the farthest of them at distance `radius`.
// The box centre is not the centre of the smallest enclosing sphere, so the object may fill
// less of the sphere than it could (its farthest vertex is at most sqrt(3) times that sphere's
// radius from the box centre); in exchange it is cheap, exact and does not depend on how
// densely each part is tessellated (a vertex centroid would). Throws InvalidArgument for a mesh
// without faces, bad indices, non-finite vertices, all vertices at one point, or a radius that
// is not finite and > 0.
SimilarityTransform unit_sphere_transform(const TriangleMesh& mesh, double radius = 1.0);

// Applies unit_sphere_transform to every vertex (unused ones too) and returns it.
SimilarityTransform normalize_to_unit_sphere(TriangleMesh& mesh, double radius = 1.0);

} // namespace gcray::geom
