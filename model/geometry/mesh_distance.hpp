// Exact point-mesh distance through a BVH, and its sign (negative inside) for closed meshes:
// the ground-truth SDF of a mesh scene and the reference for mesh metrics.
//
// Two ways to decide the sign, because they fail differently:
// * pseudonormal: the sign of (p - c) . n at the closest point c, with n the angle-weighted
//   pseudonormal of the feature c lies on (face, edge or vertex; Baerentzen & Aanaes 2005).
//   Provably right for a closed, oriented 2-manifold and free once c is known, so it is the
//   default for such meshes; undefined otherwise (holes, non-manifold edges, flipped faces).
// * winding_number: inside where the generalized winding number w(p) > 1/2 (Jacobson et al.
//   2013), evaluated hierarchically over the BVH (Barill et al. 2018): clusters far from p
//   (distance > beta * radius) are a dipole expansion to second order, near triangles are exact
//   solid angles. Degrades gracefully on meshes with holes or self-intersections; costs a
//   second traversal.
#pragma once

#include "model/geometry/bvh.hpp"
#include "model/geometry/mesh.hpp"

#include <Eigen/Core>

#include <cstddef>
#include <vector>

namespace gcray::geom {

enum class SignMethod {
    automatic,     // pseudonormal when the mesh is a closed oriented manifold with no
                   // zero-area faces, else winding_number
    pseudonormal,  // throws InvalidArgument when the mesh is not a closed oriented manifold
    winding_number // any mesh
};

// True when every edge is shared by exactly two faces that traverse it in opposite directions
// and the faces around every vertex form one fan (a closed, consistently oriented 2-manifold).
bool is_closed_oriented_manifold(const TriangleMesh& mesh);

class MeshDistance {
  public:
    // Throws InvalidArgument for an empty mesh, indices out of range or non-finite vertices.
    explicit MeshDistance(const TriangleMesh& mesh, SignMethod sign = SignMethod::automatic);

    // NaN for a non-finite p, here and below.
    double unsigned_distance(const Eigen::Vector3d& p) const;
    // Negative inside. Exactly the unsigned distance in magnitude.
    double signed_distance(const Eigen::Vector3d& p) const;
    // Fast generalized winding number: ~1 inside a closed outward-oriented mesh, ~0 outside.
    double winding_number(const Eigen::Vector3d& p) const;

    // Signed distances of points[0..count) into out[0..count), split over `threads` threads
    // (0: std::thread::hardware_concurrency()). Large batches (>= 4096) are sorted along a
    // Morton curve and walked in packets of Bvh::packet_size neighbours (Bvh::closest_points),
    // each packet's bounds seeded by the previous packet's faces; threads take runs of the
    // curve as they finish. Dense batches gain the most: the packets' walks overlap more.
    // Results are the same as one signed_distance call per point (a tie between equidistant
    // faces may pick another face, whose pseudonormal gives the same sign).
    void signed_distances(const Eigen::Vector3d* points, std::size_t count, double* out,
                          int threads = 0) const;
    std::vector<double> signed_distances(const std::vector<Eigen::Vector3d>& points,
                                         int threads = 0) const;
    void unsigned_distances(const Eigen::Vector3d* points, std::size_t count, double* out,
                            int threads = 0) const;

    // The method in use (never automatic).
    SignMethod sign_method() const { return sign_; }
    const Bvh& bvh() const { return bvh_; }

    // Far-field acceptance: a cluster is expanded when |p - centre| > beta * radius.
    static constexpr double beta = 2.0;

  private:
    // Closest points of a batch (Morton-ordered packets when large), each turned into the
    // output by finish(p, closest point).
    template <typename Finish>
    void batch(const Eigen::Vector3d* points, std::size_t count, double* out, int threads,
               const char* what, const Finish& finish) const;
    double pseudonormal_sign(const Eigen::Vector3d& p, const ClosestPoint& c) const;
    // The signed distance of p given its closest point c.
    double signed_from(const Eigen::Vector3d& p, const ClosestPoint& c) const;

    // Per BVH node: the dipole expansion of its triangles (Barill et al. 2018, order 2).
    struct Cluster {
        Eigen::Vector3d centre; // area-weighted centroid
        Eigen::Vector3d normal; // sum of area-weighted normals
        Eigen::Matrix3d moment; // sum of area * (centroid - centre) normal^T
        double radius_sq = 0;   // (beta * farthest corner from centre)^2
    };

    Bvh bvh_;
    SignMethod sign_;
    std::vector<Cluster> clusters_;
    // Pseudonormals, indexed by mesh face and vertex (empty unless sign_ == pseudonormal).
    std::vector<Eigen::Vector3d> face_normals_;
    std::vector<Eigen::Vector3d> edge_normals_; // 3 per face: edges ab, bc, ca
    std::vector<Eigen::Vector3d> vertex_normals_;
    std::vector<Eigen::Vector3i> faces_;
};

// Brute-force references (O(faces) per query) for tests and benchmarks.
ClosestPoint closest_point_brute_force(const TriangleMesh& mesh, const Eigen::Vector3d& p);
// Exact generalized winding number: the sum of the triangles' solid angles over 4 pi.
double winding_number_exact(const TriangleMesh& mesh, const Eigen::Vector3d& p);

} // namespace gcray::geom
