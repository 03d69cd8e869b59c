// A bounding-volume hierarchy over the triangles of a mesh: exact closest-point queries (for
// point-mesh distance) and nearest-hit ray casts (for rendering). The node array is flat and in
// depth-first order so that a GPU kernel can walk a copy of it without pointers.
#pragma once

#include "model/geometry/mesh.hpp"

#include <Eigen/Core>

#include <cstdint>
#include <limits>
#include <optional>
#include <vector>

namespace gcray::geom {

// Where on a triangle (a, b, c) its closest point to a query lies. The sign of a distance is
// decided by the normal of this feature (see mesh_distance.hpp), so it is part of the answer.
enum class TriangleFeature : std::uint8_t {
    face,
    vertex_a,
    vertex_b,
    vertex_c,
    edge_ab,
    edge_bc,
    edge_ca
};

struct TrianglePoint {
    Eigen::Vector3d point;
    TriangleFeature feature;
};

// Closest point of triangle (a, b, c) to p, by Voronoi regions (Ericson, Real-Time Collision
// Detection, 5.1.5). Degenerate (zero-area) triangles are handled as their edges.
TrianglePoint closest_point_on_triangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                        const Eigen::Vector3d& b, const Eigen::Vector3d& c);

// One node. A leaf (count > 0) holds the triangles [first, first + count) of triangle_order();
// an inner node (count == 0) has its left child at the next index and its right child at first.
struct BvhNode {
    Eigen::Vector3d lo, hi; // bounding box
    std::int32_t first = 0;
    std::int32_t count = 0;

    bool leaf() const { return count > 0; }
};

struct ClosestPoint {
    Eigen::Vector3d point;                                        // on the mesh
    double distance_sq = std::numeric_limits<double>::infinity(); // |query - point|^2
    int face = -1;                                                // index into mesh.faces
    TriangleFeature feature = TriangleFeature::face;
};

struct RayHit {
    double t = 0;        // hit point = origin + t * direction
    int face = -1;       // index into mesh.faces
    double u = 0, v = 0; // barycentrics: point = (1 - u - v) a + u b + v c
};

class Bvh {
  public:
    // Builds with a binned surface-area heuristic. Throws InvalidArgument for a mesh with no
    // faces, face indices out of range or non-finite vertices. Keeps its own copy of the
    // triangles, so the mesh need not outlive it.
    explicit Bvh(const TriangleMesh& mesh, int max_leaf_size = 4);

    // The exact closest point of the mesh to p (ties go to the triangle met first). For a
    // non-finite p: NaN distance and point, face -1.
    ClosestPoint closest_point(const Eigen::Vector3d& p) const;
    // The same, with the bound seeded by the distance to face `hint_face` (ignored when out of
    // range): the answer's distance is the same, and so is the face up to ties, which go to the
    // hint. A nearby query's answer is a tight hint, so far fewer nodes pass the bound (batches
    // in Morton order pass the previous query's face).
    ClosestPoint closest_point(const Eigen::Vector3d& p, int hint_face) const;

    // The nearest hit with t in (t_min, t_max) along origin + t * direction (direction need not
    // be unit; t is in its units). Both sides of a triangle are hit. A zero or non-finite ray
    // hits nothing.
    std::optional<RayHit> intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                                    double t_min = 0.0,
                                    double t_max = std::numeric_limits<double>::infinity()) const;

    const std::vector<BvhNode>& nodes() const { return nodes_; }
    // Leaf slot -> index into mesh.faces.
    const std::vector<int>& triangle_order() const { return order_; }
    // Corners of the triangle in leaf slot i (the same order as triangle_order()).
    const Eigen::Vector3d& corner(int slot, int k) const { return corners_[3 * slot + k]; }
    int face_count() const { return static_cast<int>(order_.size()); }
    // Number of levels (a single leaf is depth 1).
    int depth() const { return depth_; }

    // The deepest tree a build makes; traversal stacks are sized from it.
    static constexpr int max_depth = 96;

  private:
    // The layout the host traversals use: one 64-byte line per inner node holding both
    // children's boxes (float, rounded outwards, so still conservative), so a step tests two
    // boxes from one cache line. child[k] >= 0 is an inner node; else leaf triangles
    // [~child[k], ~child[k] + count[k]).
    struct alignas(64) WideNode {
        float lo[3][2], hi[3][2]; // [axis][child]
        std::int32_t child[2];
        std::int32_t count[2];
    };
    void build_wide_nodes();

    std::vector<WideNode> wide_;
    std::vector<BvhNode> nodes_;
    std::vector<int> order_;
    std::vector<Eigen::Vector3d> corners_; // 3 per leaf slot
    // Per leaf slot: unit normal and offset of the triangle's plane, (n . p - w)^2 being a lower
    // bound on the squared distance that rejects a triangle for one dot product; all zero (never
    // rejects) for slivers, whose normal is too imprecise to bound anything.
    std::vector<Eigen::Vector4d> planes_;
    std::vector<int> slot_of_face_;
    int depth_ = 0;
};

// Throws InvalidArgument naming `what` when the mesh has no faces, a face index out of range or a
// non-finite vertex; every consumer of a mesh calls this first.
void validate_mesh(const TriangleMesh& mesh, const char* what);

} // namespace gcray::geom
