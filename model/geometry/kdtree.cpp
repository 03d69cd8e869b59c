// kd-tree construction and exact nearest-neighbour queries.
#include "model/geometry/kdtree.hpp"

#include "runtime/error.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace gcray::geom {

KdTree::KdTree(const std::vector<Eigen::Vector3d>& points, int leaf_size) {
    if (points.empty())
        throw InvalidArgument("KdTree: no points");
    if (points.size() >= std::numeric_limits<std::uint32_t>::max())
        throw InvalidArgument("KdTree: more than 2^32 - 1 points");
    if (leaf_size < 1)
        throw InvalidArgument("KdTree: leaf size " + std::to_string(leaf_size) + " is below 1");
    for (std::size_t i = 0; i < points.size(); ++i) {
        if (!points[i].allFinite())
            throw InvalidArgument("KdTree: point " + std::to_string(i) + " is not finite");
    }
    const auto n = static_cast<std::uint32_t>(points.size());
    std::vector<std::uint32_t> order(n);
    for (std::uint32_t i = 0; i < n; ++i)
        order[i] = i;
    nodes_.reserve(2 * (points.size() / static_cast<std::size_t>(leaf_size)) + 1);
    build(0, n, order, points, leaf_size);
    xyz_.resize(3 * points.size());
    original_index_.resize(points.size());
    for (std::uint32_t i = 0; i < n; ++i) {
        original_index_[i] = order[i];
        for (int k = 0; k < 3; ++k)
            xyz_[3 * i + k] = points[order[i]][k];
    }
}

std::uint32_t KdTree::build(std::uint32_t begin, std::uint32_t end,
                            std::vector<std::uint32_t>& order,
                            const std::vector<Eigen::Vector3d>& points, int leaf_size) {
    const auto id = static_cast<std::uint32_t>(nodes_.size());
    nodes_.emplace_back();
    Eigen::Vector3d lo = points[order[begin]], hi = lo;
    for (std::uint32_t i = begin + 1; i < end; ++i) {
        lo = lo.cwiseMin(points[order[i]]);
        hi = hi.cwiseMax(points[order[i]]);
    }
    for (int k = 0; k < 3; ++k) {
        nodes_[id].lo[k] = lo[k];
        nodes_[id].hi[k] = hi[k];
    }
    if (end - begin <= static_cast<std::uint32_t>(leaf_size)) {
        nodes_[id].a = begin;
        nodes_[id].b = end;
        return id;
    }
    int axis = 0;
    (hi - lo).maxCoeff(&axis);
    // Median split on the widest axis keeps the tree balanced whatever the distribution.
    const std::uint32_t mid = begin + (end - begin) / 2;
    std::nth_element(
        order.begin() + begin, order.begin() + mid, order.begin() + end,
        [&](std::uint32_t x, std::uint32_t y) { return points[x][axis] < points[y][axis]; });
    const std::uint32_t left = build(begin, mid, order, points, leaf_size);
    const std::uint32_t right = build(mid, end, order, points, leaf_size);
    nodes_[id].leaf = false;
    nodes_[id].a = left;
    nodes_[id].b = right;
    return id;
}

namespace {

// Squared distance from q to an axis-aligned box (0 inside it).
inline double box_distance_squared(const double* lo, const double* hi, const double* q) {
    double d2 = 0.0;
    for (int k = 0; k < 3; ++k) {
        const double below = lo[k] - q[k], above = q[k] - hi[k];
        const double d = below > 0.0 ? below : (above > 0.0 ? above : 0.0);
        d2 += d * d;
    }
    return d2;
}

} // namespace

void KdTree::search(std::uint32_t node, const double* q, Nearest& best) const {
    const Node& n = nodes_[node];
    if (n.leaf) {
        for (std::uint32_t i = n.a; i < n.b; ++i) {
            const double* p = &xyz_[3 * i];
            const double dx = p[0] - q[0], dy = p[1] - q[1], dz = p[2] - q[2];
            const double d2 = dx * dx + dy * dy + dz * dz;
            if (d2 < best.distance_squared) {
                best.distance_squared = d2;
                best.index = i;
            }
        }
        return;
    }
    // Nearer box first, so the farther one is usually pruned.
    const Node &left = nodes_[n.a], &right = nodes_[n.b];
    const double dl = box_distance_squared(left.lo, left.hi, q);
    const double dr = box_distance_squared(right.lo, right.hi, q);
    const std::uint32_t first = dl <= dr ? n.a : n.b, second = dl <= dr ? n.b : n.a;
    const double d_first = dl <= dr ? dl : dr, d_second = dl <= dr ? dr : dl;
    if (d_first < best.distance_squared)
        search(first, q, best);
    if (d_second < best.distance_squared)
        search(second, q, best);
}

KdTree::Nearest KdTree::nearest(const Eigen::Vector3d& query) const {
    if (!query.allFinite())
        throw InvalidArgument("KdTree::nearest: the query point is not finite");
    Nearest best;
    best.distance_squared = std::numeric_limits<double>::infinity();
    const double q[3] = {query.x(), query.y(), query.z()};
    search(0, q, best);
    best.index = original_index_[best.index]; // search() works in tree order
    return best;
}

std::vector<double> KdTree::nearest_distances(const std::vector<Eigen::Vector3d>& queries) const {
    std::vector<double> distances(queries.size());
    for (std::size_t i = 0; i < queries.size(); ++i)
        distances[i] = std::sqrt(nearest(queries[i]).distance_squared);
    return distances;
}

} // namespace gcray::geom
