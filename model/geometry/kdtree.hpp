// Exact nearest-neighbour search over a fixed 3-D point set: a kd-tree of median splits on the
// widest axis with small leaf buckets, points stored contiguously in tree order for locality.
// Each node keeps the tight bounding box of its points and the search prunes by the distance to
// that box, not only by the splitting plane: points on a surface leave most of a cell empty, and
// plane-only pruning makes queries far from the surface (a poor prediction) visit most leaves.
#pragma once

#include <Eigen/Core>

#include <cstddef>
#include <cstdint>
#include <vector>

namespace gcray::geom {

class KdTree {
  public:
    // Throws InvalidArgument for an empty set, a non-finite point or leaf_size < 1.
    explicit KdTree(const std::vector<Eigen::Vector3d>& points, int leaf_size = 32);

    struct Nearest {
        std::size_t index = 0;         // into the points given to the constructor
        double distance_squared = 0.0; // exact (ties: any of the nearest)
    };
    // Throws InvalidArgument for a non-finite query.
    Nearest nearest(const Eigen::Vector3d& query) const;
    // Euclidean distance from each query to its nearest point.
    std::vector<double> nearest_distances(const std::vector<Eigen::Vector3d>& queries) const;

    std::size_t size() const { return original_index_.size(); }

  private:
    struct Node {
        double lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0}; // bounding box of the node's points
        bool leaf = true;
        std::uint32_t a = 0, b = 0; // leaf: point range [a, b); inner: left/right node
    };
    std::uint32_t build(std::uint32_t begin, std::uint32_t end, std::vector<std::uint32_t>& order,
                        const std::vector<Eigen::Vector3d>& points, int leaf_size);
    void search(std::uint32_t node, const double* q, Nearest& best) const;

    std::vector<double> xyz_;                 // points in tree order, 3 doubles each
    std::vector<std::size_t> original_index_; // tree order -> constructor order
    std::vector<Node> nodes_;                 // nodes_[0] is the root
};

} // namespace gcray::geom
