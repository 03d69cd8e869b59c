// A bounding-volume hierarchy over the triangles of a mesh: exact closest-point queries (for
// point-mesh distance) and nearest-hit ray casts (for rendering). The node array is flat and in
// depth-first order so that a GPU kernel can walk a copy of it without pointers.
#pragma once

#include "model/geometry/mesh.hpp"

#include <Eigen/Core>

#include <cstdint>
#include <limits>
#include <optional>
#include <utility>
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

    // Up to packet_size queries walked through the tree together, for batches of nearby queries
    // (e.g. neighbours along a space-filling curve): each node's bounds are tested for all of
    // them in one SIMD pass, so a node shared by their walks is fetched and decided once.
    // out[i] is closest_point(p[i]) (distance exact; ties may go to another face). Every query's
    // bound is first seeded by the faces hint_faces[0..hint_count) (out-of-range ones ignored):
    // the previous packet's answers are good hints. Throws InvalidArgument for a count outside
    // [1, packet_size] or a negative hint_count.
    static constexpr int packet_size = 16;
    void closest_points(const Eigen::Vector3d* p, int count, const int* hint_faces, int hint_count,
                        ClosestPoint* out) const;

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

    // The layout closest-point queries use: four children per node, their bounds as float lanes
    // ([axis][child], rounded outwards) so one SIMD pass bounds the distance to all four. A
    // distance query's cost is the nodes whose bound is nearer than the answer; halving the
    // depth halves the node visits and their unpredictable branches. Besides its box, each child
    // has a slab: the range [slab_lo, slab_hi] of normal . x over its corners, normal being the
    // (float) mean direction of its triangles' normals. A patch of a curved surface is thin
    // along its normal but its axis-aligned box is not, and a query inside a closed surface sees
    // whole patches at nearly its own distance: the slab prunes them where the box cannot.
    // Children are encoded as in WideNode; an absent child has an empty box (lo = +inf,
    // hi = -inf) and count 0; a child without a useful normal has normal 0, slab (-inf, inf).
    struct alignas(64) QuadNode {
        float lo[3][4], hi[3][4];
        float normal[3][4], slab_lo[4], slab_hi[4];
        std::int32_t child[4];
        std::int32_t count[4];
    };
    // Leaf slot range [first, end) of every binary node, which the quad build needs.
    using SlotRanges = std::vector<std::pair<int, int>>;
    // Child bounds of quad node `q`, lane k, from binary node `c` (null: an absent child).
    void set_quad_child(QuadNode& q, int k, const BvhNode* c, const SlotRanges& ranges) const;
    int build_quad_node(int binary_node, const SlotRanges& ranges);
    void build_quad_nodes();
    // The float copy of a query that the bounds of TriangleBlock take, with their rounding
    // allowance.
    struct FloatQuery {
        float p[3];
        float slack;
    };
    FloatQuery float_query(const Eigen::Vector3d& p) const;
    // The exact test of leaf slot s: true (and best, best_slot updated) when it is nearer.
    bool test_slot(const Eigen::Vector3d& p, int s, ClosestPoint& best, int& best_slot) const {
        const TrianglePoint tp =
            closest_point_on_triangle(p, corners_[3 * s], corners_[3 * s + 1], corners_[3 * s + 2]);
        const double d_sq = (p - tp.point).squaredNorm();
        if (!(d_sq < best.distance_sq))
            return false;
        best.distance_sq = d_sq;
        best.point = tp.point;
        best.feature = tp.feature;
        best_slot = s;
        return true;
    }
    // Tests the triangles in leaf slots [first, first + count) against `best`, skipping those
    // whose block bound is already beyond it (no bounds at all when fq is null).
    void closest_in_leaf(const Eigen::Vector3d& p, const FloatQuery* fq, int first, int count,
                         ClosestPoint& best, int& best_slot) const;
    // The walk over the 2-wide nodes with double box distances: exact for any finite query; serves
    // queries or meshes too far from the origin for the float lanes of QuadNode.
    void closest_point_double(const Eigen::Vector3d& p, ClosestPoint& best, int& best_slot) const;

    std::vector<QuadNode> quad_;
    // Whether the mesh's box lies within float_walk_limit of the origin (see closest_point).
    bool float_walk_ok_ = false;
    std::vector<WideNode> wide_;
    std::vector<BvhNode> nodes_;
    std::vector<int> order_;
    std::vector<Eigen::Vector3d> corners_; // 3 per leaf slot
    // Lower bounds on the distances to the triangles of leaf slots, four slots (lanes) per
    // block: the rows of triangle_bound (bvh_bounds.hpp), [row][x, y, z, w][lane]. Nearly the
    // exact distance for a few float dot products, so the exact double test runs for few
    // triangles besides the closest.
    struct alignas(64) TriangleBlock {
        float row[8][4][4]; // 8 = triangle_rows
    };
    void build_triangle_blocks();
    std::vector<TriangleBlock> blocks_;
    // The largest coordinate magnitude of any corner: scales the float rounding allowance.
    double corner_extent_ = 0;
    std::vector<int> slot_of_face_;
    int depth_ = 0;
};

// Throws InvalidArgument naming `what` when the mesh has no faces, a face index out of range or a
// non-finite vertex; every consumer of a mesh calls this first.
void validate_mesh(const TriangleMesh& mesh, const char* what);

} // namespace gcray::geom
