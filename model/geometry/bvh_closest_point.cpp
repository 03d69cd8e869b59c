// Single closest-point queries on the BVH. The fast walk runs over the 4-wide nodes and bounds
// the distance to four children, or four triangles, at once in float lanes (bvh_bounds.hpp),
// conservatively, so it prunes only what an exact test would prune; survivors get the exact
// double test. Queries (or meshes) too far from the origin for float squares fall back to the
// exact 2-wide double walk.
#include "model/geometry/bvh.hpp"

#include "model/geometry/bvh_bounds.hpp"
#include "model/geometry/bvh_walk.hpp"
#include "model/geometry/float_bounds.hpp"

#include <algorithm>
#include <array>
#include <cmath>

namespace gcray::geom {

using Eigen::Vector3d;

namespace {

// The bounds of the four triangles of block b for one query.
F4 block_bound(const float (&row)[triangle_rows][4][4], const F4 (&q)[3], F4 slack) {
    F4 lanes[triangle_rows][4];
    for (int j = 0; j < triangle_rows; ++j)
        for (int c = 0; c < 4; ++c)
            lanes[j][c] = F4::load(row[j][c]);
    return triangle_bound(lanes, q, slack);
}

} // namespace

Bvh::FloatQuery Bvh::float_query(const Vector3d& p) const {
    FloatQuery fq{};
    for (int a = 0; a < 3; ++a)
        fq.p[a] = static_cast<float>(p[a]);
    // See triangle_bound: 2^-20 (|p|_inf + corner extent) covers the rounding of a row value.
    fq.slack = round_up(std::ldexp(p.cwiseAbs().maxCoeff() + corner_extent_, -20));
    return fq;
}

GCRAY_LANES_AVX2_CLONE
void Bvh::closest_in_leaf(const Vector3d& p, const FloatQuery* fq, int first, int count,
                          ClosestPoint& best, int& best_slot) const {
    const int end = first + count;
    if (fq == nullptr) {
        for (int s = first; s < end; ++s)
            test_slot(p, s, best, best_slot);
        return;
    }
    // Four triangles per float pass; the lanes in the leaf whose bound beats the current one
    // get the exact test. A lane outside [first, end) belongs to a neighbouring leaf.
    const F4 q[3] = {F4::broadcast(fq->p[0]), F4::broadcast(fq->p[1]), F4::broadcast(fq->p[2])};
    const F4 slack = F4::broadcast(fq->slack);
    for (int b = first / 4; b <= (end - 1) / 4; ++b) {
        const int lo = std::max(first - 4 * b, 0), hi = std::min(end - 4 * b, 4);
        const int in_leaf = ((1 << hi) - 1) & ~((1 << lo) - 1);
        int bits =
            in_leaf & less_mask(block_bound(blocks_[static_cast<std::size_t>(b)].row, q, slack),
                                F4::broadcast(round_up(best.distance_sq)));
        for (; bits != 0; bits &= bits - 1)
            test_slot(p, 4 * b + __builtin_ctz(static_cast<unsigned>(bits)), best, best_slot);
    }
}

ClosestPoint Bvh::closest_point(const Vector3d& p) const {
    return closest_point(p, -1);
}

GCRAY_LANES_AVX2_CLONE
ClosestPoint Bvh::closest_point(const Vector3d& p, int hint_face) const {
    ClosestPoint best;
    if (!p.allFinite()) { // no box comparison would hold; nothing is closest
        best.point = Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
        best.distance_sq = std::numeric_limits<double>::quiet_NaN();
        return best;
    }
    int best_slot = -1;
    const bool float_ok = float_walk_ok_ && p.cwiseAbs().maxCoeff() <= float_walk_limit;
    const FloatQuery fq = float_ok ? float_query(p) : FloatQuery{};
    if (hint_face >= 0 && hint_face < face_count())
        closest_in_leaf(p, nullptr, slot_of_face_[static_cast<std::size_t>(hint_face)], 1, best,
                        best_slot);
    if (!float_ok) {
        closest_point_double(p, best, best_slot);
        best.face = order_[static_cast<std::size_t>(best_slot)];
        return best;
    }

    F4 q_lo[3], q_hi[3], q[3];
    for (int a = 0; a < 3; ++a) {
        q_lo[a] = F4::broadcast(round_down(p[a]));
        q_hi[a] = F4::broadcast(round_up(p[a]));
        q[a] = F4::broadcast(fq.p[a]);
    }
    const F4 slack = F4::broadcast(fq.slack);
    // The bound as a float no smaller than it: a lane passes when its (under-)estimate is below.
    float bound = round_up(best.distance_sq);
    struct Entry {
        int node;
        float d_sq;
    };
    // Each level pushes at most three entries more than it pops.
    std::array<Entry, 3 * max_depth + 1> stack;
    int top = 0;
    int node = 0;
    while (true) {
        const QuadNode& w = quad_[static_cast<std::size_t>(node)];
        float d[4];
        {
            F4 lo[3], hi[3], normal[3];
            for (int a = 0; a < 3; ++a) {
                lo[a] = F4::load(w.lo[a]);
                hi[a] = F4::load(w.hi[a]);
                normal[a] = F4::load(w.normal[a]);
            }
            node_bound(lo, hi, normal, F4::load(w.slab_lo), F4::load(w.slab_hi), q_lo, q_hi, q,
                       slack)
                .store(d);
        }
        // The children inside the bound, nearest first.
        int order[4];
        const int n = nearest_first(d, bound, order);
        // Leaves first: their triangles tighten the bound before any subtree is entered.
        for (int i = 0; i < n; ++i) {
            const int k = order[i];
            if (w.child[k] < 0 && d[k] < bound) {
                closest_in_leaf(p, &fq, ~w.child[k], w.count[k], best, best_slot);
                bound = round_up(best.distance_sq);
            }
        }
        // Inner children far to near, so the nearest is popped next.
        for (int i = n - 1; i >= 0; --i) {
            const int k = order[i];
            if (w.child[k] >= 0 && d[k] < bound)
                stack[static_cast<std::size_t>(top++)] = {w.child[k], d[k]};
        }
        node = -1;
        while (top > 0) {
            const Entry e = stack[static_cast<std::size_t>(--top)];
            if (e.d_sq < bound) {
                node = e.node;
                break;
            }
        }
        if (node < 0)
            break;
    }
    best.face = order_[static_cast<std::size_t>(best_slot)];
    return best;
}

void Bvh::closest_point_double(const Vector3d& p, ClosestPoint& best, int& best_slot) const {
    const auto box_distance = [&p](const WideNode& w, int k) {
        double sum = 0.0;
        for (int a = 0; a < 3; ++a) {
            const double below = static_cast<double>(w.lo[a][k]) - p[a];
            const double above = p[a] - static_cast<double>(w.hi[a][k]);
            const double e = below > above ? below : above;
            sum += e > 0.0 ? e * e : 0.0;
        }
        return sum;
    };
    walk_two_wide<max_depth>(
        wide_.data(), box_distance, [&] { return best.distance_sq; },
        [&](int first, int count) { closest_in_leaf(p, nullptr, first, count, best, best_slot); });
}

} // namespace gcray::geom
