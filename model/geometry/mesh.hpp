// A triangle mesh on the host: vertex positions and triangles as vertex-index triples.
#pragma once

#include <Eigen/Core>

#include <vector>

namespace gcray::geom {

struct TriangleMesh {
    std::vector<Eigen::Vector3d> vertices;
    std::vector<Eigen::Vector3i> faces; // counter-clockwise seen from outside (outward normals)

    bool empty() const { return faces.empty(); }
};

} // namespace gcray::geom
