// The float lower bounds that the BVH's closest-point walks prune with, written once for four
// lanes: the single-query walk puts four children (or triangles) in the lanes, the packet walk
// four queries. Every step is rounded so the bound never exceeds the exact double value, so the
// float walks prune only what an exact test would prune. Internal to model/geometry.
#pragma once

#include "model/geometry/float4.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <array>
#include <limits>

namespace gcray::geom {

// Coordinates (of queries and of the mesh's box) up to this size keep every float square below
// the float range: per-axis gaps stay under 2e18, their squares' sum under 1.2e37 < 3.4e38.
constexpr double float_walk_limit = 1e18;

// The rounding growth of a sum of three squared gaps, (1 + 2^-24)^6, or of a squared slab gap
// against a float normal of length up to 1 + 2^-24, (1 + 2^-24)^5, undone by this factor
// (< 1 / (1 + 8 * 2^-24)), leaves a value below the exact squared distance. (Results in the
// float subnormal range, below 1e-38, may exceed it by ~1e-45 absolute.)
constexpr float lane_shrink = 1.0f - 1.0f / (1 << 20);

// Squared distance to a box and its slab (see Bvh::QuadNode), at most the exact distance to
// either. The box gaps are taken from the far end of the query's float interval [q_lo, q_hi]
// (a subtraction rounds a positive result up by at most 1 + 2^-24); the slab gap uses the
// rounded query q less `slack`, which covers the dot product's rounding. An empty box
// (lo = +inf, hi = -inf) gives +inf; a slab (-inf, inf) gives 0.
inline F4 node_bound(const F4 (&lo)[3], const F4 (&hi)[3], const F4 (&normal)[3], F4 slab_lo,
                     F4 slab_hi, const F4 (&q_lo)[3], const F4 (&q_hi)[3], const F4 (&q)[3],
                     F4 slack) {
    const F4 zero = F4::zero();
    F4 sum = zero, t = zero;
    for (int a = 0; a < 3; ++a) {
        const F4 gap = max(max(lo[a] - q_hi[a], q_lo[a] - hi[a]), zero);
        sum = sum + gap * gap;
        t = t + normal[a] * q[a];
    }
    const F4 gap = max(max(slab_lo - t, t - slab_hi) - slack, zero);
    return max(sum, gap * gap) * F4::broadcast(lane_shrink);
}

// Rows of a triangle's bound: the face plane, then per edge (ab, bc, ca) the outward plane
// through it perpendicular to the face, then per edge the coordinate along it from its start,
// each as (x, y, z, w) with unit (x, y, z) so that the value at p is x p.x + y p.y + z p.z - w;
// the last row holds the three edge lengths.
constexpr int triangle_rows = 8;

// The rows for triangle (a, b, c), in double; all zero (a bound of 0: never rejects) for a
// sliver, whose normal is too imprecise to bound anything (sin^2 of the angle at a below 1e-6:
// above it, the normal's direction error of ~1e-16 / sin moves a bound by under 1e-13 of the
// triangle's size).
inline std::array<Eigen::Vector4d, triangle_rows>
triangle_bound_rows(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
    std::array<Eigen::Vector4d, triangle_rows> rows;
    rows.fill(Eigen::Vector4d::Zero());
    const Eigen::Vector3d cross = (b - a).cross(c - a);
    if (!(cross.squaredNorm() > 1e-6 * (b - a).squaredNorm() * (c - a).squaredNorm()) ||
        !(cross.squaredNorm() > 1e-300))
        return rows;
    const Eigen::Vector3d unit = cross.normalized();
    rows[0] << unit, unit.dot(a);
    const Eigen::Vector3d* corner[3] = {&a, &b, &c};
    for (int e = 0; e < 3; ++e) {
        const Eigen::Vector3d& from = *corner[e];
        const Eigen::Vector3d edge = *corner[(e + 1) % 3] - from;
        const Eigen::Vector3d out = edge.cross(unit).normalized(); // away from the third corner
        const Eigen::Vector3d along = edge.normalized();
        rows[static_cast<std::size_t>(1 + e)] << out, out.dot(from);
        rows[static_cast<std::size_t>(4 + e)] << along, along.dot(from);
        rows[7][e] = edge.norm();
    }
    return rows;
}

// Squared distance to a triangle, from below, from its rows (float lanes). With h the value of
// the face plane and e_i, s_i of edge i's outward and along rows (L_i its length), the exact
// squared distance is h^2 where all e_i <= 0 (the foot of p is on the face) and otherwise
// h^2 + min_i (e_i^2 + t_i^2), t_i = max(0, -s_i, s_i - L_i) being how far the foot lies beyond
// edge i's ends: the foot's distance to the nearest edge segment. Every gap is shrunk by `slack`
// before squaring, and "outside" needs max e_i > slack, so rounding never lifts the bound above
// the exact value. `slack` covers the rounding of a row value: with unit rows, the float
// coefficients, the float query and the 4-term dot product are within ~10.4 * 2^-24 *
// (|p|_inf + corner extent) of the double value, and a float edge length within 3.5 * 2^-24 *
// corner extent; callers pass 2^-20 times that sum (Bvh::float_query).
inline F4 triangle_bound(const F4 (&row)[triangle_rows][4], const F4 (&q)[3], F4 slack) {
    F4 v[triangle_rows - 1];
    for (int j = 0; j < triangle_rows - 1; ++j)
        v[j] = row[j][0] * q[0] + row[j][1] * q[1] + row[j][2] * q[2] - row[j][3];
    const F4 zero = F4::zero();
    const F4 h = max(abs(v[0]) - slack, zero);
    const F4 e_max = max(max(v[1], v[2]), v[3]);
    const F4 m = max(e_max - slack, zero);
    F4 nearest_edge = F4::broadcast(std::numeric_limits<float>::infinity());
    for (int e = 0; e < 3; ++e) {
        const F4 across = max(abs(v[1 + e]) - slack, zero);
        const F4 beyond = max(max(zero - v[4 + e], v[4 + e] - row[7][e]) - slack, zero);
        nearest_edge = min(nearest_edge, across * across + beyond * beyond);
    }
    const F4 in_plane = max(m * m, where_less(slack, e_max, nearest_edge));
    return (h * h + in_plane) * F4::broadcast(lane_shrink);
}

} // namespace gcray::geom
