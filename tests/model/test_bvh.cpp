// BVH tests: closest points on triangles against an independent construction, BVH closest points
// (single and in packets) and ray hits against brute force on closed meshes and triangle soup,
// queries and meshes beyond the float walks' range, tree invariants, the depth bound on
// adversarial input, and errors for bad meshes.
#include "model/geometry/bvh.hpp"
#include "model/geometry/mesh_primitives.hpp"
#include "runtime/error.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <vector>

using namespace gcray;
using namespace gcray::geom;
using Eigen::Vector3d;

namespace {

// Triangles with random corners in [-1, 1]^3, some of them slivers and zero-area.
TriangleMesh soup(int n, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    TriangleMesh m;
    for (int i = 0; i < n; ++i) {
        const Vector3d a(u(rng), u(rng), u(rng));
        const Vector3d b = a + 0.3 * Vector3d(u(rng), u(rng), u(rng));
        Vector3d c = a + 0.3 * Vector3d(u(rng), u(rng), u(rng));
        if (i % 17 == 0)
            c = a + 0.5 * (b - a); // collinear
        if (i % 23 == 0)
            c = b; // two corners coincide
        for (const Vector3d& v : {a, b, c})
            m.vertices.push_back(v);
        m.faces.push_back({3 * i, 3 * i + 1, 3 * i + 2});
    }
    return m;
}

Vector3d random_point(std::mt19937& rng, double extent) {
    std::uniform_real_distribution<double> u(-extent, extent);
    return {u(rng), u(rng), u(rng)};
}

// An independent closest point: the projection onto the plane when it falls inside (by signs of
// sub-triangle areas), else the nearest of the three edge segments.
Vector3d reference_closest(const Vector3d& p, const Vector3d& a, const Vector3d& b,
                           const Vector3d& c) {
    const auto on_segment = [&](const Vector3d& s, const Vector3d& e) {
        const Vector3d d = e - s;
        const double l = d.squaredNorm();
        const double t = l > 0 ? std::clamp((p - s).dot(d) / l, 0.0, 1.0) : 0.0;
        return Vector3d(s + t * d);
    };
    Vector3d best = on_segment(a, b);
    for (const Vector3d& q : {on_segment(b, c), on_segment(c, a)})
        if ((p - q).squaredNorm() < (p - best).squaredNorm())
            best = q;
    const Vector3d n = (b - a).cross(c - a);
    if (n.squaredNorm() > 0) {
        const Vector3d nn = n.normalized();
        const Vector3d q = p - (p - a).dot(nn) * nn;
        const bool inside = (b - a).cross(q - a).dot(n) >= 0 && (c - b).cross(q - b).dot(n) >= 0 &&
                            (a - c).cross(q - c).dot(n) >= 0;
        if (inside && (p - q).squaredNorm() < (p - best).squaredNorm())
            best = q;
    }
    return best;
}

// The exact squared distance from p to the mesh, by trying every triangle.
double brute_force_distance_sq(const TriangleMesh& m, const Vector3d& p) {
    double best = std::numeric_limits<double>::infinity();
    for (const Eigen::Vector3i& f : m.faces)
        best = std::min(best, (p - closest_point_on_triangle(p, m.vertices[f[0]], m.vertices[f[1]],
                                                             m.vertices[f[2]])
                                       .point)
                                  .squaredNorm());
    return best;
}

std::optional<RayHit> brute_force_ray(const TriangleMesh& m, const Vector3d& o, const Vector3d& d) {
    std::optional<RayHit> best;
    for (std::size_t f = 0; f < m.faces.size(); ++f) {
        const Vector3d a = m.vertices[m.faces[f][0]], b = m.vertices[m.faces[f][1]],
                       c = m.vertices[m.faces[f][2]];
        // Solve o + t d = a + u (b - a) + v (c - a) directly (Cramer through Eigen).
        Eigen::Matrix3d A;
        A << -d, b - a, c - a;
        if (std::abs(A.determinant()) < 1e-15)
            continue;
        const Vector3d x = A.partialPivLu().solve(o - a);
        if (x[0] > 0 && x[1] >= 0 && x[2] >= 0 && x[1] + x[2] <= 1 && (!best || x[0] < best->t))
            best = RayHit{x[0], static_cast<int>(f), x[1], x[2]};
    }
    return best;
}

} // namespace

TEST(ClosestPointOnTriangle, MatchesIndependentConstructionOnRandomTriangles) {
    std::mt19937 rng(7);
    double max_err = 0;
    for (int trial = 0; trial < 20000; ++trial) {
        const Vector3d a = random_point(rng, 1), b = random_point(rng, 1), c = random_point(rng, 1);
        const Vector3d p = random_point(rng, 2);
        const TrianglePoint tp = closest_point_on_triangle(p, a, b, c);
        const Vector3d ref = reference_closest(p, a, b, c);
        const double err = std::abs((p - tp.point).norm() - (p - ref).norm());
        max_err = std::max(max_err, err);
        ASSERT_LE(err, 1e-12) << "trial " << trial;
        // The feature says where the point is.
        switch (tp.feature) {
        case TriangleFeature::vertex_a:
            EXPECT_EQ(tp.point, a);
            break;
        case TriangleFeature::vertex_b:
            EXPECT_EQ(tp.point, b);
            break;
        case TriangleFeature::vertex_c:
            EXPECT_EQ(tp.point, c);
            break;
        case TriangleFeature::face: {
            const Vector3d n = (b - a).cross(c - a).normalized();
            EXPECT_NEAR((p - tp.point).cross(n).norm(), 0.0, 1e-12); // along the normal
            break;
        }
        default: { // on an edge: p - point is perpendicular to that edge
            const Vector3d s = tp.feature == TriangleFeature::edge_ab   ? b - a
                               : tp.feature == TriangleFeature::edge_bc ? c - b
                                                                        : a - c;
            EXPECT_NEAR((p - tp.point).dot(s.normalized()), 0.0, 1e-12);
        }
        }
    }
    std::printf("max |distance - reference| over 20000 random cases: %.3g\n", max_err);
}

TEST(ClosestPointOnTriangle, DegenerateTrianglesAreTheirEdges) {
    const Vector3d a(0, 0, 0), b(1, 0, 0), mid(0.5, 0, 0);
    const Vector3d p(0.25, 2, 0);
    // Collinear corners: the segment [a, b].
    const TrianglePoint t1 = closest_point_on_triangle(p, a, b, mid);
    EXPECT_NEAR((t1.point - Vector3d(0.25, 0, 0)).norm(), 0.0, 1e-15);
    // All corners at one point.
    const TrianglePoint t2 = closest_point_on_triangle(p, a, a, a);
    EXPECT_EQ(t2.point, a);
    EXPECT_TRUE(t2.point.allFinite());
}

class BvhOnMeshes : public ::testing::TestWithParam<int> {
  protected:
    static TriangleMesh mesh(int which) {
        switch (which) {
        case 0:
            return icosphere(3, 0.8);
        case 1:
            return torus_mesh(0.7, 0.25, 40, 17);
        default:
            return soup(3000, 11);
        }
    }
};

TEST_P(BvhOnMeshes, ClosestPointEqualsBruteForce) {
    const TriangleMesh m = mesh(GetParam());
    for (const int leaf : {1, 4, 9}) {
        const Bvh bvh(m, leaf);
        std::mt19937 rng(100 + leaf);
        for (int i = 0; i < 500; ++i) {
            // Half the points near the mesh, where many triangles are almost as close.
            Vector3d p = random_point(rng, 1.5);
            if (i % 2 == 0)
                p = m.vertices[rng() % m.vertices.size()] + random_point(rng, 0.02);
            const ClosestPoint got = bvh.closest_point(p);
            double best = std::numeric_limits<double>::infinity();
            for (const Eigen::Vector3i& f : m.faces)
                best =
                    std::min(best, (p - closest_point_on_triangle(
                                            p, m.vertices[f[0]], m.vertices[f[1]], m.vertices[f[2]])
                                            .point)
                                       .squaredNorm());
            ASSERT_NEAR(std::sqrt(got.distance_sq), std::sqrt(best), 1e-9) << "point " << i;
            // The reported face and point are consistent with the distance.
            ASSERT_GE(got.face, 0);
            ASSERT_NEAR((got.point - p).squaredNorm(), got.distance_sq, 1e-12);
            const Eigen::Vector3i& f = m.faces[got.face];
            const Vector3d q =
                closest_point_on_triangle(p, m.vertices[f[0]], m.vertices[f[1]], m.vertices[f[2]])
                    .point;
            ASSERT_NEAR((q - got.point).norm(), 0.0, 1e-12);
        }
    }
}

// Packets as the batch path forms them (nearby queries, the previous packet's faces as hints),
// of every size up to packet_size, against brute force and against single queries.
TEST_P(BvhOnMeshes, PacketsEqualBruteForceAndSingleQueries) {
    const TriangleMesh m = mesh(GetParam());
    for (const int leaf : {1, 4, 9}) {
        const Bvh bvh(m, leaf);
        std::mt19937 rng(200 + leaf);
        std::vector<int> hints;
        for (int packet = 0; packet < 60; ++packet) {
            const int n = 1 + packet % Bvh::packet_size;
            // A cluster around a random point (or a vertex), or scattered points.
            const Vector3d centre =
                packet % 3 == 0 ? m.vertices[rng() % m.vertices.size()] : random_point(rng, 1.5);
            const double spread = packet % 4 == 3 ? 1.5 : 0.05;
            std::vector<Vector3d> p(static_cast<std::size_t>(n));
            for (Vector3d& q : p)
                q = centre + random_point(rng, spread);
            std::vector<ClosestPoint> got(static_cast<std::size_t>(n));
            bvh.closest_points(p.data(), n, hints.data(), static_cast<int>(hints.size()),
                               got.data());
            hints.clear();
            for (int i = 0; i < n; ++i) {
                const ClosestPoint& c = got[static_cast<std::size_t>(i)];
                const Vector3d& q = p[static_cast<std::size_t>(i)];
                ASSERT_NEAR(std::sqrt(c.distance_sq), std::sqrt(brute_force_distance_sq(m, q)),
                            1e-9)
                    << "leaf " << leaf << " packet " << packet << " query " << i;
                ASSERT_NEAR(c.distance_sq, bvh.closest_point(q).distance_sq, 1e-15);
                ASSERT_GE(c.face, 0);
                const Eigen::Vector3i& f = m.faces[static_cast<std::size_t>(c.face)];
                const TrianglePoint tp = closest_point_on_triangle(
                    q, m.vertices[f[0]], m.vertices[f[1]], m.vertices[f[2]]);
                ASSERT_EQ(tp.point, c.point);
                ASSERT_EQ(tp.feature, c.feature);
                hints.push_back(c.face);
            }
            if (packet % 5 == 4) // stale, repeated and out-of-range hints are harmless
                hints = {-1, static_cast<int>(m.faces.size()), hints.front(), hints.front()};
        }
    }
}

TEST_P(BvhOnMeshes, RayHitsEqualBruteForce) {
    const TriangleMesh m = mesh(GetParam());
    const Bvh bvh(m);
    std::mt19937 rng(5);
    int hits = 0;
    for (int i = 0; i < 400; ++i) {
        const Vector3d o = random_point(rng, 2.0);
        const Vector3d target = random_point(rng, 0.5);
        const Vector3d d = (target - o) * 0.7; // not unit: t is in units of d
        const std::optional<RayHit> got = bvh.intersect(o, d);
        const std::optional<RayHit> ref = brute_force_ray(m, o, d);
        ASSERT_EQ(got.has_value(), ref.has_value()) << "ray " << i;
        if (!got)
            continue;
        ++hits;
        ASSERT_NEAR(got->t, ref->t, 1e-9) << "ray " << i;
        const Eigen::Vector3i& f = m.faces[got->face];
        const Vector3d on = (1 - got->u - got->v) * m.vertices[f[0]] + got->u * m.vertices[f[1]] +
                            got->v * m.vertices[f[2]];
        ASSERT_NEAR((on - (o + got->t * d)).norm(), 0.0, 1e-9);
        // The range limits are honoured.
        EXPECT_FALSE(bvh.intersect(o, d, 0.0, got->t * 0.999).has_value());
        const std::optional<RayHit> beyond = bvh.intersect(o, d, got->t * 1.0000001);
        if (beyond) {
            EXPECT_GT(beyond->t, got->t);
        }
    }
    EXPECT_GT(hits, 50); // the rays aim at the middle, so most must hit
}

TEST_P(BvhOnMeshes, TreeInvariants) {
    const TriangleMesh m = mesh(GetParam());
    const Bvh bvh(m, 4);
    const auto& nodes = bvh.nodes();
    std::vector<int> seen(m.faces.size(), 0);
    for (const int f : bvh.triangle_order())
        ++seen[f];
    EXPECT_TRUE(std::all_of(seen.begin(), seen.end(), [](int c) { return c == 1; }));
    EXPECT_LE(bvh.depth(), Bvh::max_depth);
    for (std::size_t i = 0; i < nodes.size(); ++i) {
        const BvhNode& n = nodes[i];
        if (n.leaf()) {
            EXPECT_LE(n.count, 4);
            for (int s = n.first; s < n.first + n.count; ++s)
                for (int k = 0; k < 3; ++k) {
                    const Vector3d& v = bvh.corner(s, k);
                    EXPECT_TRUE((v.array() >= n.lo.array()).all() &&
                                (v.array() <= n.hi.array()).all());
                }
        } else {
            ASSERT_GT(n.first, static_cast<int>(i) + 1);
            for (const std::size_t c : {i + 1, static_cast<std::size_t>(n.first)})
                EXPECT_TRUE((nodes[c].lo.array() >= n.lo.array()).all() &&
                            (nodes[c].hi.array() <= n.hi.array()).all());
        }
    }
}

std::string mesh_name(const ::testing::TestParamInfo<int>& param) {
    const char* names[] = {"icosphere", "torus", "soup"};
    return names[param.param];
}
INSTANTIATE_TEST_SUITE_P(Meshes, BvhOnMeshes, ::testing::Values(0, 1, 2), mesh_name);

TEST(Bvh, RayFromInsideSphereHitsAtTheRadius) {
    const double r = 0.9;
    const TriangleMesh m = icosphere(4, r);
    const Bvh bvh(m);
    // An inscribed polyhedron: hits lie between the nearest face plane and the radius.
    double nearest_plane = r;
    for (const Eigen::Vector3i& f : m.faces) {
        const Vector3d n =
            (m.vertices[f[1]] - m.vertices[f[0]]).cross(m.vertices[f[2]] - m.vertices[f[0]]);
        nearest_plane = std::min(nearest_plane, n.normalized().dot(m.vertices[f[0]]));
    }
    std::mt19937 rng(3);
    for (int i = 0; i < 200; ++i) {
        const Vector3d d = random_point(rng, 1).normalized();
        const std::optional<RayHit> hit = bvh.intersect(Vector3d::Zero(), d);
        ASSERT_TRUE(hit.has_value());
        EXPECT_LE(hit->t, r + 1e-12);
        EXPECT_GE(hit->t, nearest_plane - 1e-12);
    }
}

TEST(Bvh, DepthStaysBoundedOnAdversarialInput) {
    // Triangles at exponentially growing distances make SAH peel one triangle at a time; the
    // median fallback must still bound the depth.
    TriangleMesh m;
    for (int i = 0; i < 3000; ++i) {
        const double x = std::pow(1.01, i);
        m.vertices.emplace_back(x, 0, 0);
        m.vertices.emplace_back(x, 1, 0);
        m.vertices.emplace_back(x, 0, 1);
        m.faces.push_back({3 * i, 3 * i + 1, 3 * i + 2});
    }
    // And many copies of one triangle (identical centroids).
    for (int i = 0; i < 2000; ++i)
        m.faces.push_back({0, 1, 2});
    const Bvh bvh(m, 1);
    EXPECT_LE(bvh.depth(), Bvh::max_depth);
    // (1.5, 0.2, 0.2) projects into every triangle, so the nearest plane x = 1.01^i decides.
    double expected = std::numeric_limits<double>::infinity();
    for (int i = 0; i < 3000; ++i)
        expected = std::min(expected, std::abs(1.5 - std::pow(1.01, i)));
    const ClosestPoint c = bvh.closest_point(Vector3d(1.5, 0.2, 0.2));
    EXPECT_NEAR(std::sqrt(c.distance_sq), expected, 1e-12);
}

TEST(Bvh, RejectsBadMeshes) {
    TriangleMesh empty;
    EXPECT_THROW(Bvh{empty}, InvalidArgument);
    TriangleMesh m = icosphere(0, 1);
    m.faces[3][1] = 12; // one past the last vertex
    try {
        Bvh bvh(m);
        FAIL() << "no error for an index out of range";
    } catch (const InvalidArgument& e) {
        EXPECT_NE(std::string(e.what()).find("face 3 refers to vertex 12"), std::string::npos)
            << e.what();
    }
    m = icosphere(0, 1);
    m.faces[0][0] = -1;
    EXPECT_THROW(Bvh{m}, InvalidArgument);
    m = icosphere(0, 1);
    m.vertices[5].y() = std::nan("");
    try {
        Bvh bvh(m);
        FAIL() << "no error for a NaN vertex";
    } catch (const InvalidArgument& e) {
        EXPECT_NE(std::string(e.what()).find("vertex 5 is not finite"), std::string::npos)
            << e.what();
    }
    EXPECT_THROW(Bvh(icosphere(0, 1), 0), InvalidArgument);
}

// Queries the float walks cannot take (non-finite, or beyond 1e18 where float squares
// overflow) mixed into a packet: NaN answers for the former, exact ones for the latter, and the
// other lanes unaffected.
TEST(Bvh, PacketLanesBeyondFloatRangeFallBack) {
    const TriangleMesh m = icosphere(3, 0.8);
    const Bvh bvh(m);
    const double nan = std::numeric_limits<double>::quiet_NaN();
    const std::vector<Vector3d> p = {Vector3d(0.1, 0.2, 0.3), Vector3d(nan, 0, 0),
                                     Vector3d(3e18, -1e19, 0.5), Vector3d(0.9, 0.0, 0.1),
                                     Vector3d(0, std::numeric_limits<double>::infinity(), 0)};
    std::vector<ClosestPoint> got(p.size());
    const int hint = 7;
    bvh.closest_points(p.data(), static_cast<int>(p.size()), &hint, 1, got.data());
    for (std::size_t i = 0; i < p.size(); ++i) {
        if (!p[i].allFinite()) {
            EXPECT_TRUE(std::isnan(got[i].distance_sq)) << i;
            EXPECT_EQ(got[i].face, -1) << i;
            continue;
        }
        const double exact = brute_force_distance_sq(m, p[i]);
        EXPECT_NEAR(std::sqrt(got[i].distance_sq), std::sqrt(exact), 1e-9 * (1 + std::sqrt(exact)))
            << i;
    }
}

// A mesh beyond 1e18 takes the exact double walk, single and in packets.
TEST(Bvh, MeshBeyondFloatRangeUsesTheDoubleWalk) {
    TriangleMesh m = torus_mesh(0.7, 0.25, 20, 9);
    for (Vector3d& v : m.vertices)
        v = 4e18 * v + Vector3d(1e19, 0, 0);
    const Bvh bvh(m);
    std::mt19937 rng(12);
    std::vector<Vector3d> p;
    for (int i = 0; i < 40; ++i)
        p.push_back(Vector3d(1e19, 0, 0) + 6e18 * random_point(rng, 1.0));
    for (std::size_t i = 0; i < p.size(); i += 4) {
        ClosestPoint got[4];
        bvh.closest_points(&p[i], 4, nullptr, 0, got);
        for (std::size_t k = 0; k < 4; ++k) {
            const double exact = std::sqrt(brute_force_distance_sq(m, p[i + k]));
            EXPECT_NEAR(std::sqrt(got[k].distance_sq), exact, 1e-12 * 1e19) << i + k;
            EXPECT_NEAR(std::sqrt(bvh.closest_point(p[i + k]).distance_sq), exact, 1e-12 * 1e19);
        }
    }
}

TEST(Bvh, ClosestPointsRejectsBadArguments) {
    const Bvh bvh(icosphere(1, 1));
    const Vector3d p[Bvh::packet_size + 1] = {};
    ClosestPoint out[Bvh::packet_size + 1];
    EXPECT_THROW(bvh.closest_points(p, 0, nullptr, 0, out), InvalidArgument);
    EXPECT_THROW(bvh.closest_points(p, Bvh::packet_size + 1, nullptr, 0, out), InvalidArgument);
    EXPECT_THROW(bvh.closest_points(p, 1, nullptr, -1, out), InvalidArgument);
    EXPECT_THROW(bvh.closest_points(p, 1, nullptr, 2, out), InvalidArgument);
}

// A hint face (any face, near or far, or out of range) seeds the bound but never changes the
// distance: compared with the unhinted query to 1e-12.
TEST(Bvh, HintedClosestPointMatchesUnhinted) {
    const TriangleMesh m = torus_mesh(0.6, 0.25, 40, 30);
    const Bvh bvh(m);
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(-1.2, 1.2);
    std::uniform_int_distribution<int> face(0, static_cast<int>(m.faces.size()) - 1);
    for (int i = 0; i < 500; ++i) {
        const Vector3d p(u(rng), u(rng), 0.5 * u(rng));
        const ClosestPoint ref = bvh.closest_point(p);
        for (const int hint : {face(rng), ref.face, -5, static_cast<int>(m.faces.size())}) {
            const ClosestPoint got = bvh.closest_point(p, hint);
            EXPECT_NEAR(got.distance_sq, ref.distance_sq, 1e-12);
            ASSERT_GE(got.face, 0);
            EXPECT_NEAR((got.point - p).squaredNorm(), ref.distance_sq, 1e-12);
        }
    }
}
