// The float lane bounds of the BVH's closest-point walks (model/geometry/bvh_bounds.hpp) against
// double-precision references: a bound must never exceed the exact squared distance (else a
// walk could prune the true answer), and must stay close to it (else it prunes nothing). Random
// boxes, slabs and triangles (obtuse, needle, sliver, zero-area) at scales from 1e-3 to 1e6,
// with queries on and near faces, edges and corners as well as far away.
#include "model/geometry/bvh.hpp"
#include "model/geometry/bvh_bounds.hpp"
#include "model/geometry/float_bounds.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <random>

using namespace gcray::geom;
using Eigen::Vector3d;

namespace {

float lane(F4 v, int k) {
    float x[4];
    v.store(x);
    return x[k];
}

// The rounding allowance the walks use (Bvh::float_query).
float slack_for(const Vector3d& p, double extent) {
    return round_up(std::ldexp(p.cwiseAbs().maxCoeff() + extent, -20));
}

// Exact squared distance to a box [lo, hi] (double), and to the slab lo <= n.x <= hi.
double box_distance_sq(const Vector3d& p, const Vector3d& lo, const Vector3d& hi) {
    const Vector3d gap = (lo - p).cwiseMax(p - hi).cwiseMax(0.0);
    return gap.squaredNorm();
}
double slab_distance_sq(const Vector3d& p, const Vector3d& n, double lo, double hi) {
    const double t = n.dot(p);
    const double gap = std::max({lo - t, t - hi, 0.0}) / n.norm();
    return gap * gap;
}

// A query placed against a box: inside, on a face, just outside an edge or a corner, or far.
Vector3d query_near_box(std::mt19937& rng, const Vector3d& lo, const Vector3d& hi, double scale) {
    std::uniform_real_distribution<double> u(0.0, 1.0);
    Vector3d p;
    for (int a = 0; a < 3; ++a) {
        switch (rng() % 5) {
        case 0:
            p[a] = lo[a];
            break;
        case 1:
            p[a] = hi[a] + 1e-7 * scale * u(rng);
            break;
        case 2:
            p[a] = lo[a] - scale * u(rng);
            break;
        default:
            p[a] = lo[a] + (hi[a] - lo[a]) * u(rng);
        }
    }
    return p;
}

TEST(BvhBounds, NodeBoundNeverExceedsTheExactDistanceAndStaysClose) {
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    int tight = 0, total = 0;
    for (const double scale : {1e-3, 1.0, 37.0, 1e6}) {
        for (int trial = 0; trial < 4000; ++trial) {
            // Four children with float boxes and slabs, as the build stores them.
            float lo[3][4], hi[3][4], normal[3][4], slab_lo[4], slab_hi[4];
            Vector3d blo[4], bhi[4], bn[4];
            const Vector3d centre = scale * Vector3d(u(rng), u(rng), u(rng));
            for (int k = 0; k < 4; ++k) {
                const Vector3d a = centre + 0.3 * scale * Vector3d(u(rng), u(rng), u(rng));
                const Vector3d b = a + 0.2 * scale * Vector3d(u(rng), u(rng), u(rng));
                const Vector3d n = Vector3d(u(rng), u(rng), u(rng)).normalized();
                for (int ax = 0; ax < 3; ++ax) {
                    lo[ax][k] = round_down(std::min(a[ax], b[ax]));
                    hi[ax][k] = round_up(std::max(a[ax], b[ax]));
                    normal[ax][k] = static_cast<float>(n[ax]);
                    blo[k][ax] = lo[ax][k];
                    bhi[k][ax] = hi[ax][k];
                    bn[k][ax] = normal[ax][k];
                }
                // The slab of the box's corners along the float normal.
                double s0 = 1e300, s1 = -1e300;
                for (int c = 0; c < 8; ++c) {
                    const Vector3d corner(c & 1 ? bhi[k].x() : blo[k].x(),
                                          c & 2 ? bhi[k].y() : blo[k].y(),
                                          c & 4 ? bhi[k].z() : blo[k].z());
                    s0 = std::min(s0, bn[k].dot(corner));
                    s1 = std::max(s1, bn[k].dot(corner));
                }
                slab_lo[k] = round_down(s0);
                slab_hi[k] = round_up(s1);
            }
            const int target = static_cast<int>(rng() % 4);
            const Vector3d p = query_near_box(rng, blo[target], bhi[target], scale);
            F4 l[3], h[3], nn[3], q_lo[3], q_hi[3], q[3];
            for (int ax = 0; ax < 3; ++ax) {
                l[ax] = F4::load(lo[ax]);
                h[ax] = F4::load(hi[ax]);
                nn[ax] = F4::load(normal[ax]);
                q_lo[ax] = F4::broadcast(round_down(p[ax]));
                q_hi[ax] = F4::broadcast(round_up(p[ax]));
                q[ax] = F4::broadcast(static_cast<float>(p[ax]));
            }
            const float slack = slack_for(p, 2.0 * scale);
            const F4 got = node_bound(l, h, nn, F4::load(slab_lo), F4::load(slab_hi), q_lo, q_hi, q,
                                      F4::broadcast(slack));
            for (int k = 0; k < 4; ++k) {
                const double exact = std::max(box_distance_sq(p, blo[k], bhi[k]),
                                              slab_distance_sq(p, bn[k], slab_lo[k], slab_hi[k]));
                const double bound = lane(got, k);
                ASSERT_LE(bound, exact)
                    << "scale " << scale << " trial " << trial << " child " << k;
                ++total;
                // Close: within the float rounding of the query and the slack.
                const double gap = std::sqrt(exact) - std::sqrt(bound);
                if (gap <= 4.0 * slack + 1e-6 * std::sqrt(exact))
                    ++tight;
            }
        }
    }
    EXPECT_EQ(tight, total);
}

// Triangles of every shape at a given scale, some degenerate.
void random_triangle(std::mt19937& rng, double scale, Vector3d& a, Vector3d& b, Vector3d& c) {
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    a = scale * Vector3d(u(rng), u(rng), u(rng));
    b = a + 0.2 * scale * Vector3d(u(rng), u(rng), u(rng));
    c = a + 0.2 * scale * Vector3d(u(rng), u(rng), u(rng));
    switch (rng() % 8) {
    case 0: // needle: c almost on ab
        c = a + 0.37 * (b - a) + 1e-4 * scale * Vector3d(u(rng), u(rng), u(rng));
        break;
    case 1: // sliver below the build's threshold
        c = a + 0.5 * (b - a) + 1e-9 * scale * Vector3d(u(rng), u(rng), u(rng));
        break;
    case 2: // zero area
        c = b;
        break;
    case 3: // obtuse
        c = 0.5 * (a + b) +
            0.05 * (b - a).norm() * (b - a).cross(Vector3d(u(rng), u(rng), u(rng))).normalized();
        break;
    default:
        break;
    }
}

TEST(BvhBounds, TriangleBoundNeverExceedsTheExactDistanceAndIsNearlyExact) {
    std::mt19937 rng(9);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    int checked = 0, tight = 0, proper = 0;
    for (const double scale : {1e-3, 1.0, 53.0, 1e6}) {
        for (int trial = 0; trial < 3000; ++trial) {
            Vector3d corner[4][3];
            float rows[triangle_rows][4][4];
            bool sliver[4];
            for (int k = 0; k < 4; ++k) {
                random_triangle(rng, scale, corner[k][0], corner[k][1], corner[k][2]);
                const auto r = triangle_bound_rows(corner[k][0], corner[k][1], corner[k][2]);
                sliver[k] = r[0].isZero();
                for (int j = 0; j < triangle_rows; ++j)
                    for (int c = 0; c < 4; ++c)
                        rows[j][c][k] = static_cast<float>(r[static_cast<std::size_t>(j)][c]);
            }
            // A query near one triangle's face, edge or corner, or far from all.
            const int target = static_cast<int>(rng() % 4);
            const Vector3d* t = corner[target];
            Vector3d p;
            std::uniform_real_distribution<double> w(0.0, 1.0);
            double s = w(rng), v = w(rng);
            if (s + v > 1) {
                s = 1 - s;
                v = 1 - v;
            }
            const Vector3d on = t[0] + s * (t[1] - t[0]) + v * (t[2] - t[0]);
            switch (rng() % 4) {
            case 0:
                p = on;
                break;
            case 1:
                p = on + 1e-6 * scale * Vector3d(u(rng), u(rng), u(rng));
                break;
            case 2:
                p = t[rng() % 3] + 0.05 * scale * Vector3d(u(rng), u(rng), u(rng));
                break;
            default:
                p = 2.0 * scale * Vector3d(u(rng), u(rng), u(rng));
            }
            F4 lanes[triangle_rows][4], q[3];
            for (int j = 0; j < triangle_rows; ++j)
                for (int c = 0; c < 4; ++c)
                    lanes[j][c] = F4::load(rows[j][c]);
            for (int ax = 0; ax < 3; ++ax)
                q[ax] = F4::broadcast(static_cast<float>(p[ax]));
            const float slack = slack_for(p, 1.5 * scale);
            const F4 got = triangle_bound(lanes, q, F4::broadcast(slack));
            for (int k = 0; k < 4; ++k) {
                const Vector3d cp =
                    closest_point_on_triangle(p, corner[k][0], corner[k][1], corner[k][2]).point;
                const double exact = (p - cp).squaredNorm();
                const double bound = lane(got, k);
                ASSERT_LE(bound, exact)
                    << "scale " << scale << " trial " << trial << " triangle " << k;
                ++checked;
                if (sliver[k]) {
                    EXPECT_EQ(bound, 0.0); // slivers are never rejected
                    continue;
                }
                ++proper;
                const double gap = std::sqrt(exact) - std::sqrt(bound);
                if (gap <= 8.0 * slack + 1e-5 * std::sqrt(exact))
                    ++tight;
            }
        }
    }
    EXPECT_GT(proper, checked / 2);
    EXPECT_EQ(tight, proper); // the bound is the exact distance up to rounding, in every region
}

} // namespace
