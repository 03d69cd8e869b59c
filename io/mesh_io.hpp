// Triangle meshes from and to files. PLY, OBJ and STL are read through VTK; OFF (the format of
// the real-mesh test set, DESIGN.md section 7) through a small parser of our own, because
// Assimp's OFF importer clamps out-of-range indices and drops large faces instead of failing.
// PLY and OBJ are written through VTK.
#pragma once

#include "model/geometry/mesh.hpp"

#include <cstddef>
#include <filesystem>

namespace gcray::io {

// Reads a mesh; the format comes from the extension (.ply, .obj, .stl, .off, any case).
// Polygons are triangulated by VTK's vtkTriangleFilter (ear clipping: non-convex faces are
// fine) and keep their orientation; lines and points in the file are ignored. Vertices at
// exactly the same position are merged (STL stores every triangle's corners separately, OBJ
// splits vertices at texture seams) so closed surfaces come back closed, and faces left with a
// repeated corner are dropped. Throws InvalidArgument naming the file for: a missing or
// unreadable file, an unknown extension, a file its parser rejects, a file without triangles,
// a vertex that is NaN or infinite, a face index out of range.
geom::TriangleMesh read_mesh(const std::filesystem::path& path);

// Writes the mesh as .ply (binary, little-endian; VTK stores coordinates as float32) or .obj
// (ASCII), by extension. The file is written under a temporary name in the same folder and
// renamed, so a failure leaves no partial file behind. Throws InvalidArgument for an unknown
// extension or an invalid mesh (no faces, indices out of range, non-finite vertices) and
// gcray::Error when the file cannot be written.
void write_mesh(const std::filesystem::path& path, const geom::TriangleMesh& mesh);

// Merges vertices at identical positions (exact comparison; the first occurrence keeps its
// place, later vertices move up), remaps faces and drops those that then repeat a vertex.
// Returns the number of vertices removed.
std::size_t weld_identical_vertices(geom::TriangleMesh& mesh);

} // namespace gcray::io
