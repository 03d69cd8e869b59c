// Packets of up to Bvh::packet_size closest-point queries walked through the 4-wide nodes
// together: a node that several of the walks need is fetched once and bounded for each of them
// (four children per float pass, bvh_bounds.hpp), and its branches are taken once for all; a
// leaf triangle is bounded for four queries per pass. Exact double tests decide, per query,
// every triangle that survives its bound.
#include "model/geometry/bvh.hpp"

#include "model/geometry/bvh_bounds.hpp"
#include "model/geometry/bvh_walk.hpp"
#include "model/geometry/float_bounds.hpp"
#include "runtime/error.hpp"

#include <array>
#include <cmath>
#include <limits>
#include <string>

namespace gcray::geom {

using Eigen::Vector3d;

namespace {

constexpr float inf = std::numeric_limits<float>::infinity();
// Queries per packet and the groups of four lanes that hold them.
constexpr int width = Bvh::packet_size;
constexpr int groups = width / 4;
static_assert(width % 4 == 0 && width <= 16, "whole groups of four lanes, bits of an int");

// Bit i set where query i's value v[i / 4] lane i % 4 is below bound[i].
int less_mask(const F4 (&v)[groups], const float* bound) {
    int bits = 0;
    for (int g = 0; g < groups; ++g)
        bits |= less_mask(v[g], F4::load(bound + 4 * g)) << (4 * g);
    return bits;
}

} // namespace

GCRAY_LANES_AVX2_CLONE
void Bvh::closest_points(const Vector3d* p, int count, const int* hint_faces, int hint_count,
                         ClosestPoint* out) const {
    if (count < 1 || count > width)
        throw InvalidArgument("Bvh::closest_points: count must be in [1, " + std::to_string(width) +
                              "], got " + std::to_string(count));
    if (hint_count < 0 || (hint_count > 0 && hint_faces == nullptr))
        throw InvalidArgument("Bvh::closest_points: bad hints (count " +
                              std::to_string(hint_count) + ")");
    // Lanes of the walk: finite queries the float bounds can take. The others (none, in any
    // sane use) go one at a time.
    int lanes = 0;
    ClosestPoint best[width];
    int best_slot[width];
    FloatQuery fq[width] = {};
    float q_f[3][width] = {}, slack_f[width] = {}, bound[width];
    struct Lane { // one query broadcast: node bounds put four children in the lanes
        F4 lo[3], hi[3], q[3], slack;
    };
    Lane lane[width];
    for (int i = 0; i < width; ++i) {
        best_slot[i] = -1;
        bound[i] = -inf; // an unused lane: no bound is below it
        const bool walk = i < count && float_walk_ok_ && p[i].allFinite() &&
                          p[i].cwiseAbs().maxCoeff() <= float_walk_limit;
        if (i < count && !walk)
            out[i] = closest_point(p[i], hint_count > 0 ? hint_faces[0] : -1);
        if (!walk) {
            lane[i] = Lane{};
            continue;
        }
        lanes |= 1 << i;
        bound[i] = inf;
        fq[i] = float_query(p[i]);
        for (int a = 0; a < 3; ++a) {
            lane[i].lo[a] = F4::broadcast(round_down(p[i][a]));
            lane[i].hi[a] = F4::broadcast(round_up(p[i][a]));
            lane[i].q[a] = F4::broadcast(fq[i].p[a]);
            q_f[a][i] = fq[i].p[a];
        }
        lane[i].slack = F4::broadcast(fq[i].slack);
        slack_f[i] = fq[i].slack;
    }
    if (lanes == 0)
        return;
    // The queries across lanes: triangle bounds put one triangle against four queries.
    F4 q[groups][3], slack[groups];
    for (int g = 0; g < groups; ++g) {
        for (int a = 0; a < 3; ++a)
            q[g][a] = F4::load(q_f[a] + 4 * g);
        slack[g] = F4::load(slack_f + 4 * g);
    }

    // Triangle slot s against the queries of `mask` whose bound it may beat.
    const auto test_triangle = [&](int s, int mask) {
        const TriangleBlock& b = blocks_[static_cast<std::size_t>(s / 4)];
        F4 row[triangle_rows][4];
        for (int j = 0; j < triangle_rows; ++j)
            for (int c = 0; c < 4; ++c)
                row[j][c] = F4::broadcast(b.row[j][c][s % 4]);
        int below = 0;
        for (int g = 0; g < groups; ++g)
            if ((mask >> (4 * g) & 15) != 0)
                below |= less_mask(triangle_bound(row, q[g], slack[g]), F4::load(bound + 4 * g))
                         << (4 * g);
        mask &= below;
        for (; mask != 0; mask &= mask - 1) {
            const int i = __builtin_ctz(static_cast<unsigned>(mask));
            if (test_slot(p[i], s, best[i], best_slot[i]))
                bound[i] = round_up(best[i].distance_sq);
        }
    };
    for (int h = 0; h < hint_count; ++h)
        if (hint_faces[h] >= 0 && hint_faces[h] < face_count())
            test_triangle(slot_of_face_[static_cast<std::size_t>(hint_faces[h])], lanes);

    struct alignas(16) Entry {
        float d_sq[width];
        int node;
    };
    // Each level pushes at most three entries more than it pops.
    std::array<Entry, 3 * max_depth + 1> stack;
    int top = 0;
    int node = 0;
    int active = lanes; // the queries whose bound the current node's box may beat
    while (true) {
        const QuadNode& w = quad_[static_cast<std::size_t>(node)];
        // Per query, the four children in the lanes (the node's own layout, so no broadcasts of
        // node data); then transposed by groups so that d[k][g] holds child k for the queries
        // of group g.
        F4 lo[3], hi[3], normal[3];
        for (int a = 0; a < 3; ++a) {
            lo[a] = F4::load(w.lo[a]);
            hi[a] = F4::load(w.hi[a]);
            normal[a] = F4::load(w.normal[a]);
        }
        const F4 slab_lo = F4::load(w.slab_lo), slab_hi = F4::load(w.slab_hi);
        F4 d[4][groups];
        F4 key = F4::broadcast(inf); // per child: its bound for the nearest query that needs it
        for (int g = 0; g < groups; ++g) {
            F4 by_query[4];
            for (int j = 0; j < 4; ++j) {
                const int i = 4 * g + j;
                if (!(active >> i & 1)) {
                    by_query[j] = F4::broadcast(inf);
                    continue;
                }
                const Lane& l = lane[i];
                by_query[j] =
                    node_bound(lo, hi, normal, slab_lo, slab_hi, l.lo, l.hi, l.q, l.slack);
                key = min(key, select_less(by_query[j], F4::broadcast(bound[i]), by_query[j],
                                           F4::broadcast(inf)));
            }
            transpose(by_query);
            for (int k = 0; k < 4; ++k)
                d[k][g] = by_query[k];
        }
        float keys[4];
        key.store(keys);
        // The children some query needs, nearest first.
        int order[4];
        const int n = nearest_first(keys, inf, order);
        // Leaves first: their triangles tighten the bounds before any subtree is entered.
        for (int i = 0; i < n; ++i) {
            const int k = order[i];
            if (w.child[k] >= 0)
                continue;
            const int first = ~w.child[k];
            const int need = less_mask(d[k], bound);
            if ((need & (need - 1)) == 0) { // at most one query: four triangles per float pass
                if (need != 0) {
                    const int j = __builtin_ctz(static_cast<unsigned>(need));
                    closest_in_leaf(p[j], &fq[j], first, w.count[k], best[j], best_slot[j]);
                    bound[j] = round_up(best[j].distance_sq);
                }
                continue;
            }
            for (int s = first; s < first + w.count[k]; ++s) {
                const int mask = less_mask(d[k], bound);
                if (mask == 0)
                    break;
                test_triangle(s, mask);
            }
        }
        // Inner children far to near, so the nearest is popped next.
        for (int i = n - 1; i >= 0; --i) {
            const int k = order[i];
            if (w.child[k] >= 0 && less_mask(d[k], bound) != 0) {
                Entry& e = stack[static_cast<std::size_t>(top++)];
                for (int g = 0; g < groups; ++g)
                    d[k][g].store(e.d_sq + 4 * g);
                e.node = w.child[k];
            }
        }
        node = -1;
        while (top > 0) {
            const Entry& e = stack[static_cast<std::size_t>(--top)];
            F4 pushed[groups];
            for (int g = 0; g < groups; ++g)
                pushed[g] = F4::load(e.d_sq + 4 * g);
            active = less_mask(pushed, bound);
            if (active != 0) {
                node = e.node;
                break;
            }
        }
        if (node < 0)
            break;
    }
    for (int i = 0; i < count; ++i)
        if (lanes >> i & 1) {
            best[i].face = order_[static_cast<std::size_t>(best_slot[i])];
            out[i] = best[i];
        }
}

} // namespace gcray::geom
