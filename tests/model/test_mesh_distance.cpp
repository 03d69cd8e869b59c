// Point-mesh signed distance tests: distances against brute force and signs against the exact
// winding number on random closed meshes (perturbed sphere, rotated box, perturbed torus); known
// answers (a box's analytic SDF, a fine sphere against |p| - r within its tessellation error);
// the fast winding number against the exact one; manifold detection; threads; errors.
#include "model/geometry/mesh_distance.hpp"
#include "model/geometry/mesh_normalize.hpp"
#include "model/geometry/mesh_primitives.hpp"
#include "runtime/error.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <vector>

using namespace gcray;
using namespace gcray::geom;
using Eigen::Vector3d;

namespace {

// Axis-aligned box with half extents h, 12 outward triangles.
TriangleMesh box(const Vector3d& h) {
    TriangleMesh m;
    for (int i = 0; i < 8; ++i)
        m.vertices.emplace_back(i & 1 ? h.x() : -h.x(), i & 2 ? h.y() : -h.y(),
                                i & 4 ? h.z() : -h.z());
    m.faces = {{0, 2, 3}, {0, 3, 1}, {4, 5, 7}, {4, 7, 6}, {0, 1, 5}, {0, 5, 4},
               {2, 6, 7}, {2, 7, 3}, {0, 4, 6}, {0, 6, 2}, {1, 3, 7}, {1, 7, 5}};
    return m;
}

double box_sdf(const Vector3d& p, const Vector3d& h) {
    const Vector3d q = p.cwiseAbs() - h;
    return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0);
}

Vector3d random_point(std::mt19937& rng, double extent) {
    std::uniform_real_distribution<double> u(-extent, extent);
    return {u(rng), u(rng), u(rng)};
}

// A uniformly chosen face and a uniform point on it.
Vector3d surface_point(const TriangleMesh& m, std::mt19937& rng) {
    std::uniform_real_distribution<double> u(0.0, 1.0);
    const Eigen::Vector3i& f = m.faces[rng() % m.faces.size()];
    double a = u(rng), b = u(rng);
    if (a + b > 1) {
        a = 1 - a;
        b = 1 - b;
    }
    return m.vertices[f[0]] + a * (m.vertices[f[1]] - m.vertices[f[0]]) +
           b * (m.vertices[f[2]] - m.vertices[f[0]]);
}

// Random closed meshes: a star-shaped bumpy sphere, a rotated non-cubic box, a bumpy torus.
TriangleMesh random_closed_mesh(int which, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0.8, 1.2);
    if (which == 0) {
        TriangleMesh m = icosphere(3, 0.7);
        for (Vector3d& v : m.vertices)
            v *= u(rng);
        return m;
    }
    if (which == 1) {
        TriangleMesh m = box(Vector3d(0.6, 0.35, 0.2) * u(rng));
        const Eigen::Matrix3d R =
            Eigen::Quaterniond(Eigen::Vector4d(random_point(rng, 1).homogeneous()).normalized())
                .toRotationMatrix();
        for (Vector3d& v : m.vertices)
            v = R * v;
        return m;
    }
    const int nu = 48, nv = 20;
    TriangleMesh m = torus_mesh(0.6, 0.25, nu, nv);
    // Scale each tube cross-section about its own centre so the mesh stays embedded.
    for (int i = 0; i < nu; ++i)
        for (int j = 0; j < nv; ++j) {
            Vector3d& v = m.vertices[i * nv + j];
            const double ang = 2 * M_PI * i / nu;
            const Vector3d centre(0.6 * std::cos(ang), 0.6 * std::sin(ang), 0);
            v = centre + (v - centre) * u(rng);
        }
    return m;
}

const char* closed_mesh_names[] = {"bumpy_sphere", "rotated_box", "bumpy_torus"};

} // namespace

TEST(MeshFixtures, AreClosedAndOutward) {
    for (int which = 0; which < 3; ++which) {
        const TriangleMesh m = random_closed_mesh(which, 1);
        EXPECT_TRUE(is_closed_oriented_manifold(m)) << closed_mesh_names[which];
        EXPECT_GT(signed_volume(m), 0.0) << closed_mesh_names[which];
    }
}

class ClosedMeshes : public ::testing::TestWithParam<std::tuple<int, SignMethod>> {};

TEST_P(ClosedMeshes, DistanceEqualsBruteForceAndSignEqualsExactWindingNumber) {
    const auto [which, method] = GetParam();
    for (const unsigned seed : {1u, 2u}) {
        const TriangleMesh m = random_closed_mesh(which, seed);
        const MeshDistance md(m, method);
        std::mt19937 rng(seed + 40);
        int inside = 0;
        double max_w_err = 0;
        for (int i = 0; i < 600; ++i) {
            Vector3d p = random_point(rng, 1.2);
            if (i % 2 == 0) // close to the surface, where signs are hardest
                p = surface_point(m, rng) + random_point(rng, 0.01);
            const double s = md.signed_distance(p);
            const double ref = std::sqrt(closest_point_brute_force(m, p).distance_sq);
            ASSERT_NEAR(std::abs(s), ref, 1e-9) << "point " << i;
            const double w = winding_number_exact(m, p);
            // A closed mesh has winding number 0 or 1 everywhere off the surface.
            ASSERT_NEAR(w, std::round(w), 1e-9);
            if (ref > 1e-9) {
                ASSERT_EQ(s<0, w> 0.5) << "point " << i << " w " << w << " s " << s;
            }
            inside += s < 0;
            max_w_err = std::max(max_w_err, std::abs(md.winding_number(p) - w));
        }
        EXPECT_GT(inside, 100); // both sides were tested
        // The far field is a second-order expansion at beta = 2: measured 0.024 at most here,
        // 0.046 inside icospheres; a sign needs only < 0.5.
        EXPECT_LT(max_w_err, 0.06);
    }
}

std::string closed_name(const ::testing::TestParamInfo<std::tuple<int, SignMethod>>& param) {
    const SignMethod m = std::get<1>(param.param);
    return std::string(closed_mesh_names[std::get<0>(param.param)]) +
           (m == SignMethod::pseudonormal     ? "_pseudonormal"
            : m == SignMethod::winding_number ? "_winding"
                                              : "_automatic");
}

INSTANTIATE_TEST_SUITE_P(Signs, ClosedMeshes,
                         ::testing::Combine(::testing::Values(0, 1, 2),
                                            ::testing::Values(SignMethod::automatic,
                                                              SignMethod::pseudonormal,
                                                              SignMethod::winding_number)),
                         closed_name);

TEST(MeshDistance, BoxMatchesItsAnalyticSdf) {
    // A box mesh is the box exactly, so its SDF is the analytic one to rounding.
    const Vector3d h(0.5, 0.3, 0.8);
    const TriangleMesh m = box(h);
    for (const SignMethod method : {SignMethod::pseudonormal, SignMethod::winding_number}) {
        const MeshDistance md(m, method);
        std::mt19937 rng(9);
        double max_err = 0;
        for (int i = 0; i < 5000; ++i) {
            const Vector3d p = random_point(rng, 1.5);
            max_err = std::max(max_err, std::abs(md.signed_distance(p) - box_sdf(p, h)));
        }
        EXPECT_LE(max_err, 1e-12);
    }
    // Points exactly at the corners, edges and faces' centres are at distance 0.
    const MeshDistance md(m);
    EXPECT_EQ(md.signed_distance(h), 0.0);
    EXPECT_EQ(md.signed_distance(Vector3d(h.x(), 0, h.z())), 0.0);
    EXPECT_NEAR(md.signed_distance(Vector3d(0, 0, h.z())), 0.0, 1e-15);
}

TEST(MeshDistance, FineSphereMatchesAnalyticSdfWithinTessellationError) {
    const double r = 0.75;
    const TriangleMesh m = icosphere(5, r); // 20480 faces
    // Vertices lie on the sphere; faces sag inwards by at most r - (nearest face plane).
    double sag = 0;
    for (const Eigen::Vector3i& f : m.faces) {
        const Vector3d n =
            (m.vertices[f[1]] - m.vertices[f[0]]).cross(m.vertices[f[2]] - m.vertices[f[0]]);
        sag = std::max(sag, r - n.normalized().dot(m.vertices[f[0]]));
    }
    const MeshDistance md(m);
    EXPECT_EQ(md.sign_method(), SignMethod::pseudonormal);
    std::mt19937 rng(4);
    std::vector<Vector3d> points;
    for (int i = 0; i < 20000; ++i)
        points.push_back(random_point(rng, 1.3));
    const std::vector<double> s = md.signed_distances(points);
    double max_err = 0;
    int wrong_sign = 0;
    for (std::size_t i = 0; i < points.size(); ++i) {
        const double analytic = points[i].norm() - r;
        max_err = std::max(max_err, std::abs(s[i] - analytic));
        wrong_sign += std::abs(analytic) > sag && (s[i] < 0) != (analytic < 0);
    }
    std::printf("sphere r %.2f, 20480 faces: sag %.3g, max |s_mesh - s_analytic| %.3g\n", r, sag,
                max_err);
    EXPECT_LE(max_err, sag + 1e-12);
    EXPECT_EQ(wrong_sign, 0);
}

TEST(MeshDistance, ThreadedBatchEqualsSerial) {
    const TriangleMesh m = random_closed_mesh(2, 3);
    const MeshDistance md(m);
    std::mt19937 rng(8);
    std::vector<Vector3d> points;
    for (int i = 0; i < 20001; ++i) // odd, so chunks differ in size
        points.push_back(random_point(rng, 1));
    const std::vector<double> two = md.signed_distances(points, 2);
    const std::vector<double> one = md.signed_distances(points, 1);
    const std::vector<double> three = md.signed_distances(points, 3);
    ASSERT_EQ(two.size(), points.size());
    for (std::size_t i = 0; i < points.size(); ++i) {
        ASSERT_EQ(one[i], md.signed_distance(points[i]));
        ASSERT_EQ(two[i], one[i]);
        ASSERT_EQ(three[i], one[i]);
    }
    std::vector<double> unsigned_two(points.size());
    md.unsigned_distances(points.data(), points.size(), unsigned_two.data(), 2);
    for (std::size_t i = 0; i < points.size(); ++i)
        ASSERT_EQ(unsigned_two[i], std::abs(one[i]));
    EXPECT_THROW(md.signed_distances(points, -1), InvalidArgument);
    EXPECT_THROW(md.unsigned_distances(points.data(), 3, nullptr), InvalidArgument);
}

TEST(MeshManifold, DetectsOpenFlippedAndPinchedMeshes) {
    EXPECT_TRUE(is_closed_oriented_manifold(icosphere(2, 1)));
    EXPECT_TRUE(is_closed_oriented_manifold(torus_mesh(1, 0.3, 12, 7)));
    TriangleMesh open = icosphere(2, 1);
    open.faces.pop_back();
    EXPECT_FALSE(is_closed_oriented_manifold(open));
    TriangleMesh flipped = icosphere(2, 1);
    std::swap(flipped.faces[7][0], flipped.faces[7][1]);
    EXPECT_FALSE(is_closed_oriented_manifold(flipped));
    TriangleMesh collapsed = icosphere(1, 1);
    collapsed.faces[0][1] = collapsed.faces[0][0];
    EXPECT_FALSE(is_closed_oriented_manifold(collapsed));
    // Two tetrahedra sharing one vertex: every edge has two faces, the shared vertex two fans.
    TriangleMesh pinched;
    pinched.vertices = {{0, 0, 0},  {1, 0, 0},  {0, 1, 0}, {0, 0, 1},
                        {-1, 0, 0}, {0, -1, 0}, {0, 0, -1}};
    pinched.faces = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3},
                     {0, 5, 4}, {0, 4, 6}, {0, 6, 5}, {4, 5, 6}};
    EXPECT_FALSE(is_closed_oriented_manifold(pinched));
    TriangleMesh one_tet = pinched;
    one_tet.faces.resize(4);
    EXPECT_TRUE(is_closed_oriented_manifold(one_tet));
}

TEST(MeshDistance, OpenMeshesFallBackToTheWindingNumber) {
    TriangleMesh open = icosphere(3, 1);
    open.faces.erase(open.faces.begin() + 10);
    EXPECT_THROW(MeshDistance(open, SignMethod::pseudonormal), InvalidArgument);
    const MeshDistance md(open);
    EXPECT_EQ(md.sign_method(), SignMethod::winding_number);
    // One missing face out of 1280 barely changes the winding number away from the hole.
    EXPECT_LT(md.signed_distance(Vector3d(0.1, -0.2, 0.3)), 0.0);
    EXPECT_GT(md.signed_distance(Vector3d(1.5, 0.2, 0.0)), 0.0);
    // The far-field error (< 0.06, see above) dominates the missing face's ~0.003.
    EXPECT_NEAR(md.winding_number(Vector3d(0.1, -0.2, 0.3)), 1.0, 0.06);
    EXPECT_NEAR(winding_number_exact(open, Vector3d(0.1, -0.2, 0.3)), 1.0, 0.01);
}

TEST(MeshDistance, NonFiniteQueriesGiveNaN) {
    const MeshDistance md(icosphere(2, 1));
    for (const Vector3d& p :
         {Vector3d(std::nan(""), 0, 0), Vector3d(0, std::numeric_limits<double>::infinity(), 0)}) {
        EXPECT_TRUE(std::isnan(md.signed_distance(p)));
        EXPECT_TRUE(std::isnan(md.unsigned_distance(p)));
        EXPECT_TRUE(std::isnan(md.winding_number(p)));
        EXPECT_EQ(md.bvh().closest_point(p).face, -1);
    }
    std::vector<Vector3d> points(5000, Vector3d(0.1, 0.2, 0.3));
    points[1234].x() = std::nan("");
    const std::vector<double> s = md.signed_distances(points);
    EXPECT_TRUE(std::isnan(s[1234]));
    EXPECT_LT(s[0], 0.0);
    const Vector3d o(0, 0, 0);
    EXPECT_FALSE(md.bvh().intersect(o, Vector3d::Zero()).has_value());
    EXPECT_FALSE(md.bvh().intersect(o, Vector3d(std::nan(""), 1, 0)).has_value());
    EXPECT_TRUE(md.bvh().intersect(o, Vector3d(0, 0, 1)).has_value());
}

TEST(MeshDistance, RejectsBadMeshes) {
    EXPECT_THROW(MeshDistance(TriangleMesh{}), InvalidArgument);
    TriangleMesh m = icosphere(1, 1);
    m.vertices[3].x() = std::numeric_limits<double>::infinity();
    EXPECT_THROW(MeshDistance{m}, InvalidArgument);
    m = icosphere(1, 1);
    m.faces[2][2] = 1000;
    EXPECT_THROW(MeshDistance{m}, InvalidArgument);
}

TEST(MeshNormalize, PutsTheBoxCentreAtTheOriginAndTheFarthestVertexOnTheSphere) {
    // An off-centre box: centre (3, -2, 5), half extents (2, 1, 0.5); its corners are the
    // farthest vertices, at |h| from the centre.
    TriangleMesh m = box(Vector3d(2, 1, 0.5));
    for (Vector3d& v : m.vertices)
        v += Vector3d(3, -2, 5);
    m.vertices.emplace_back(100, 100, 100); // unused by any face: ignored
    const TriangleMesh before = m;
    const SimilarityTransform T = normalize_to_unit_sphere(m, 0.9);
    EXPECT_NEAR(T.scale, 0.9 / Vector3d(2, 1, 0.5).norm(), 1e-15);
    EXPECT_NEAR((T.apply(Vector3d(3, -2, 5))).norm(), 0.0, 1e-14);
    double far = 0;
    for (std::size_t i = 0; i < 8; ++i) {
        far = std::max(far, m.vertices[i].norm());
        EXPECT_NEAR((T.inverse().apply(m.vertices[i]) - before.vertices[i]).norm(), 0.0, 1e-14);
    }
    EXPECT_NEAR(far, 0.9, 1e-14);
    // Distances scale with the transform.
    const MeshDistance a(before), b(m);
    const Vector3d p(3.5, -2.2, 5.9);
    EXPECT_NEAR(b.signed_distance(T.apply(p)), T.scale * a.signed_distance(p), 1e-14);
}

TEST(MeshNormalize, RejectsDegenerateInput) {
    TriangleMesh point;
    point.vertices = {{1, 1, 1}, {1, 1, 1}, {1, 1, 1}};
    point.faces = {{0, 1, 2}};
    EXPECT_THROW(unit_sphere_transform(point), InvalidArgument);
    EXPECT_THROW(unit_sphere_transform(TriangleMesh{}), InvalidArgument);
    EXPECT_THROW(unit_sphere_transform(box(Vector3d(1, 1, 1)), 0.0), InvalidArgument);
    EXPECT_THROW(unit_sphere_transform(box(Vector3d(1, 1, 1)), std::nan("")), InvalidArgument);
}
