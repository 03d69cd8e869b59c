// The layouts the closest-point walks use, built from the binary BVH: 4-wide nodes with float
// box and slab bounds (Bvh::QuadNode) and the per-triangle plane bounds (Bvh::TriangleBlock).
#include "model/geometry/bvh.hpp"

#include "model/geometry/bvh_bounds.hpp"
#include "model/geometry/float_bounds.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cmath>

namespace gcray::geom {

using Eigen::Vector3d;

namespace {

double squared_box_area(const BvhNode& n) {
    const Vector3d e = (n.hi - n.lo).cwiseMax(0.0);
    return e.x() * e.y() + e.y() * e.z() + e.z() * e.x();
}

} // namespace

void Bvh::set_quad_child(QuadNode& q, int k, const BvhNode* c, const SlotRanges& ranges) const {
    constexpr float inf = std::numeric_limits<float>::infinity();
    for (int a = 0; a < 3; ++a) {
        q.lo[a][k] = c ? round_down(c->lo[a]) : inf;
        q.hi[a][k] = c ? round_up(c->hi[a]) : -inf;
        q.normal[a][k] = 0.0f;
    }
    q.slab_lo[k] = -inf;
    q.slab_hi[k] = inf;
    q.child[k] = ~0;
    q.count[k] = 0;
    if (c == nullptr)
        return;
    const auto [first, end] = ranges[static_cast<std::size_t>(c - nodes_.data())];
    Vector3d sum = Vector3d::Zero();
    double area = 0.0;
    for (int s = first; s < end; ++s) {
        const Vector3d& a = corners_[3 * s];
        const Vector3d n = (corners_[3 * s + 1] - a).cross(corners_[3 * s + 2] - a);
        sum += n;
        area += n.norm();
    }
    // A slab helps only when the normals roughly agree (the mean is at least a quarter of the
    // mean length); otherwise its width is the whole box.
    if (sum.norm() > 0.25 * area && sum.norm() > 0.0) {
        const Vector3d unit = sum.normalized();
        // The slab of the float normal itself, so only the query's rounding needs allowing for
        // (the double dot products' own error, ~1e-16 of the extent, is far below that slack).
        Vector3d axis;
        for (int a = 0; a < 3; ++a) {
            q.normal[a][k] = static_cast<float>(unit[a]);
            axis[a] = static_cast<double>(q.normal[a][k]);
        }
        double lo = std::numeric_limits<double>::infinity(), hi = -lo;
        for (int s = 3 * first; s < 3 * end; ++s) {
            lo = std::min(lo, axis.dot(corners_[static_cast<std::size_t>(s)]));
            hi = std::max(hi, axis.dot(corners_[static_cast<std::size_t>(s)]));
        }
        q.slab_lo[k] = round_down(lo);
        q.slab_hi[k] = round_up(hi);
    }
    if (c->leaf()) {
        q.child[k] = ~c->first;
        q.count[k] = c->count;
    }
}

int Bvh::build_quad_node(int binary_node, const SlotRanges& ranges) {
    // Gather up to four descendants by repeatedly opening the inner child with the largest
    // surface: the children a binary walk would have had to visit anyway.
    std::array<int, 4> kids{binary_node + 1, nodes_[static_cast<std::size_t>(binary_node)].first,
                            -1, -1};
    int n = 2;
    while (n < 4) {
        int open = -1;
        double open_area = -1.0;
        for (int k = 0; k < n; ++k) {
            const BvhNode& c = nodes_[static_cast<std::size_t>(kids[k])];
            if (!c.leaf() && squared_box_area(c) > open_area) {
                open = k;
                open_area = squared_box_area(c);
            }
        }
        if (open < 0)
            break;
        const int opened = kids[open];
        kids[open] = opened + 1;
        kids[n++] = nodes_[static_cast<std::size_t>(opened)].first;
    }
    const int index = static_cast<int>(quad_.size());
    quad_.emplace_back();
    for (int k = 0; k < 4; ++k) {
        const BvhNode* c = k < n ? &nodes_[static_cast<std::size_t>(kids[k])] : nullptr;
        // Recursion may reallocate quad_: fill the node by index, after it.
        const int child = c != nullptr && !c->leaf() ? build_quad_node(kids[k], ranges) : -1;
        QuadNode& q = quad_[static_cast<std::size_t>(index)];
        set_quad_child(q, k, c, ranges);
        if (child >= 0)
            q.child[k] = child;
    }
    return index;
}

void Bvh::build_quad_nodes() {
    quad_.clear();
    const BvhNode& root = nodes_[0];
    float_walk_ok_ = root.lo.cwiseAbs().maxCoeff() <= float_walk_limit &&
                     root.hi.cwiseAbs().maxCoeff() <= float_walk_limit;
    // Leaf slot ranges per node; children follow their parent in the array.
    SlotRanges ranges(nodes_.size(), {0, 0});
    for (std::size_t i = nodes_.size(); i-- > 0;) {
        const BvhNode& n = nodes_[i];
        ranges[i] = n.leaf() ? std::make_pair(n.first, n.first + n.count)
                             : std::make_pair(ranges[i + 1].first,
                                              ranges[static_cast<std::size_t>(n.first)].second);
    }
    if (!root.leaf()) {
        build_quad_node(0, ranges);
        return;
    }
    QuadNode q{}; // a single leaf: one node with it as the only child
    set_quad_child(q, 0, &root, ranges);
    for (int k = 1; k < 4; ++k)
        set_quad_child(q, k, nullptr, ranges);
    quad_.push_back(q);
}

void Bvh::build_triangle_blocks() {
    const int n = face_count();
    blocks_.assign(static_cast<std::size_t>((n + 3) / 4), TriangleBlock{});
    corner_extent_ = 0.0;
    for (const Vector3d& c : corners_)
        corner_extent_ = std::max(corner_extent_, c.cwiseAbs().maxCoeff());
    for (int s = 0; s < n; ++s) {
        const auto rows =
            triangle_bound_rows(corners_[3 * s], corners_[3 * s + 1], corners_[3 * s + 2]);
        TriangleBlock& b = blocks_[static_cast<std::size_t>(s / 4)];
        for (int j = 0; j < triangle_rows; ++j)
            for (int c = 0; c < 4; ++c)
                b.row[j][c][s % 4] = static_cast<float>(rows[static_cast<std::size_t>(j)][c]);
    }
}

} // namespace gcray::geom
