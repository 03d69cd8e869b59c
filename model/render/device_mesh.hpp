// A triangle mesh and its BVH (model/geometry/bvh.hpp) flattened into the device layout that
// kernels/render.cl walks (ops::MeshBuffers), plus the vertex normals used for smooth shading.
#pragma once

#include "model/geometry/bvh.hpp"
#include "model/geometry/mesh.hpp"
#include "runtime/ops/render.hpp"

#include <Eigen/Core>

#include <array>
#include <vector>

namespace gcray::render {

// Area-weighted vertex normals (the sum of the adjacent faces' cross products, normalised);
// a vertex whose faces cancel or are all degenerate gets 0.
std::vector<Eigen::Vector3d> vertex_normals(const geom::TriangleMesh& mesh);

// The normals the renderer uses at the three corners of `face`: the vertex normals, or the
// face normal where a vertex normal is 0 (so the interpolation is never of zeros alone).
std::array<Eigen::Vector3d, 3> corner_normals(const geom::TriangleMesh& mesh,
                                              const std::vector<Eigen::Vector3d>& vnormals,
                                              int face);

// Host-side flat arrays of ops::MeshBuffers (for upload, and for inspection in tests).
struct FlatMesh {
    std::vector<float> boxes, tris, vnormals;
    std::vector<int> refs;
    int nodes = 0, slots = 0, depth = 0;
};
// Throws InvalidArgument when bvh was not built over mesh (face counts differ) or the tree is
// deeper than ops::render_max_bvh_depth.
FlatMesh flatten(const geom::TriangleMesh& mesh, const geom::Bvh& bvh);

// The flat layout uploaded to one context's device.
class DeviceMesh {
  public:
    DeviceMesh(Context& ctx, const geom::TriangleMesh& mesh, const geom::Bvh& bvh);
    // Builds the BVH itself.
    DeviceMesh(Context& ctx, const geom::TriangleMesh& mesh);

    const ops::MeshBuffers& buffers() const { return buffers_; }
    int triangles() const { return buffers_.slots; }

  private:
    void upload(Context& ctx, const FlatMesh& flat);
    ops::MeshBuffers buffers_;
};

} // namespace gcray::render
