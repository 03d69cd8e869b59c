// The mesh-format code of our own behind read_mesh: the OFF parser, and structure checks that
// keep broken PLY and STL files away from VTK's readers (VTK 9.1's PLY reader frees invalid
// pointers on a truncated file, and its STL reader silently returns part of a truncated one).
// Every function throws InvalidArgument naming the file.
#pragma once

#include <Eigen/Core>

#include <filesystem>
#include <vector>

namespace gcray::io::detail {

// Vertices and polygons as read, before triangulation: polygon k has the vertex indices
// indices[offsets[k] .. offsets[k + 1]), each checked to be in range.
struct PolygonMesh {
    std::vector<Eigen::Vector3d> vertices;
    std::vector<long long> indices;
    std::vector<std::size_t> offsets{0};
};

// Geomview OFF, ASCII: optional ST/C/N prefixes (texture coordinates, colours and normals after
// the coordinates are ignored), counts, one vertex per line, one polygon per line, # comments.
PolygonMesh read_off(const std::filesystem::path& path);

// Walks the header and every element of a PLY file (ASCII or binary, either byte order) and
// throws unless the file holds all the data its header declares, with list lengths in range.
void check_ply_structure(const std::filesystem::path& path);

// For a binary STL (one not starting with "solid", or exactly the binary size), throws unless
// the file is as long as its triangle count says.
void check_stl_size(const std::filesystem::path& path);

} // namespace gcray::io::detail
