// Surface metrics and what they stand on (mesh generators, area-weighted sampling, the kd-tree),
// on cases with known answers. The sampling floor is stated where it matters: n samples on a
// surface of area A form a near-Poisson set of density rho = n / A, whose nearest-neighbour
// distance s has P(s > x) = exp(-pi rho x^2), so E[s] = 1 / (2 sqrt rho) and E[s^2] = 1 / (pi rho).
#include "model/geometry/kdtree.hpp"
#include "model/geometry/mesh_primitives.hpp"
#include "model/geometry/mesh_sampling.hpp"
#include "model/metrics/surface_metrics.hpp"
#include "model/scenes/random.hpp"
#include "runtime/error.hpp"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

using Eigen::Vector3d;
using gcray::InvalidArgument;
using gcray::geom::KdTree;
using gcray::geom::SurfaceSamples;
using gcray::geom::TriangleMesh;
using gcray::scenes::SplitMix64;
namespace geom = gcray::geom;
namespace m = gcray::metrics;

namespace {

constexpr double pi = 3.14159265358979323846;

Vector3d face_normal(const TriangleMesh& mesh, const Eigen::Vector3i& f) {
    return (mesh.vertices[f[1]] - mesh.vertices[f[0]])
        .cross(mesh.vertices[f[2]] - mesh.vertices[f[0]])
        .normalized();
}

// Every face's normal points away from the centre (the meshes are star-shaped about it).
void expect_outward(const TriangleMesh& mesh, const Vector3d& centre) {
    for (const auto& f : mesh.faces) {
        const Vector3d centroid =
            (mesh.vertices[f[0]] + mesh.vertices[f[1]] + mesh.vertices[f[2]]) / 3.0;
        ASSERT_GT(face_normal(mesh, f).dot(centroid - centre), 0.0);
    }
}

// The largest distance by which a sphere mesh's faces sink below the sphere (its flat faces lie
// inside it): radius minus the smallest distance of a face plane from the centre.
double tessellation_depth(const TriangleMesh& sphere, double radius) {
    double nearest = radius;
    for (const auto& f : sphere.faces)
        nearest = std::min(nearest, std::abs(face_normal(sphere, f).dot(sphere.vertices[f[0]])));
    return radius - nearest;
}

} // namespace

TEST(MeshPrimitives, SpheresAndBoxAreClosedOutwardAndTheRightSize) {
    for (int s = 0; s <= 4; ++s) {
        const TriangleMesh ico = geom::icosphere(s, 0.7, {0.1, 0.2, 0.3});
        EXPECT_EQ(ico.faces.size(), 20u << (2 * s));
        EXPECT_EQ(ico.vertices.size(), 10u * (1u << (2 * s)) + 2u); // shared edge midpoints
        for (const auto& v : ico.vertices)
            EXPECT_NEAR((v - Vector3d(0.1, 0.2, 0.3)).norm(), 0.7, 1e-12);
        expect_outward(ico, {0.1, 0.2, 0.3});
    }
    // The inscribed polyhedron's volume approaches the ball's from below.
    const double ball = 4.0 / 3.0 * pi * 0.7 * 0.7 * 0.7;
    const double v5 = geom::signed_volume(geom::icosphere(5, 0.7));
    EXPECT_LT(v5, ball);
    EXPECT_GT(v5, ball * (1 - 1e-3));

    const TriangleMesh uv = geom::uv_sphere(10, 16, 2.0);
    EXPECT_EQ(uv.faces.size(), 2u * 16u * 9u);
    expect_outward(uv, Vector3d::Zero());

    const TriangleMesh box = geom::box_mesh({1, 2, 3}, {5, 0, 0});
    EXPECT_EQ(box.faces.size(), 12u);
    EXPECT_NEAR(geom::signed_volume(box), 48.0, 1e-12);
    EXPECT_NEAR(geom::surface_area(box), 88.0, 1e-12);
    expect_outward(box, {5, 0, 0});

    EXPECT_THROW(geom::icosphere(-1), InvalidArgument);
    EXPECT_THROW(geom::uv_sphere(1, 8), InvalidArgument);
    EXPECT_THROW(geom::box_mesh({1, 0, 1}), InvalidArgument);
}

TEST(MeshSampling, AreaWeightedOnTheSurfaceAndSeeded) {
    // Box of half extents (1, 2, 3): the x faces have area 24 each, y 12, z 8; total 88.
    const TriangleMesh box = geom::box_mesh({1, 2, 3});
    const std::size_t n = 60000;
    const SurfaceSamples s = geom::sample_surface(box, n, 42);
    ASSERT_EQ(s.points.size(), n);
    ASSERT_EQ(s.normals.size(), n);
    Eigen::Vector3d share = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < n; ++i) {
        const Vector3d q = s.points[i].cwiseAbs() - Vector3d(1, 2, 3);
        ASSERT_NEAR(q.maxCoeff(), 0.0, 1e-12); // on the box surface
        ASSERT_LE(q.minCoeff(), 1e-12);
        int axis = 0;
        s.normals[i].cwiseAbs().maxCoeff(&axis);
        ASSERT_NEAR(std::abs(s.normals[i][axis]), 1.0, 1e-12);
        // The normal is the outward normal of the face the point is on.
        ASSERT_NEAR(s.points[i][axis] * s.normals[i][axis], Vector3d(1, 2, 3)[axis], 1e-12);
        share[axis] += 1.0 / n;
    }
    // Binomial sigma is below 0.0021 for every face pair; 5 sigma.
    EXPECT_NEAR(share[0], 48.0 / 88.0, 0.0105);
    EXPECT_NEAR(share[1], 24.0 / 88.0, 0.0105);
    EXPECT_NEAR(share[2], 16.0 / 88.0, 0.0105);

    // Uniform inside a triangle: the sample mean is the centroid (sigma ~ 0.001 here).
    TriangleMesh tri;
    tri.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 2, 0}};
    tri.faces = {{0, 1, 2}};
    const SurfaceSamples t = geom::sample_surface(tri, 40000, 1);
    Vector3d mean = Vector3d::Zero();
    for (const auto& p : t.points)
        mean += p / 40000.0;
    EXPECT_LT((mean - Vector3d(1.0 / 3.0, 2.0 / 3.0, 0)).norm(), 0.006);

    const SurfaceSamples again = geom::sample_surface(box, n, 42);
    EXPECT_EQ(again.points, s.points);
    EXPECT_NE(geom::sample_surface(box, 10, 43).points[0], s.points[0]);
}

TEST(MeshSampling, SkipsZeroAreaFacesAndRejectsBadMeshes) {
    TriangleMesh mesh = geom::box_mesh({1, 1, 1});
    mesh.faces.push_back({0, 0, 1}); // degenerate: never drawn, so no zero normals
    const SurfaceSamples s = geom::sample_surface(mesh, 5000, 3);
    for (const auto& n : s.normals)
        ASSERT_NEAR(n.norm(), 1.0, 1e-12);

    EXPECT_THROW(geom::sample_surface(TriangleMesh{}, 10, 0), InvalidArgument);
    TriangleMesh bad = geom::box_mesh({1, 1, 1});
    bad.faces[3][1] = 8; // only 8 vertices
    EXPECT_THROW(geom::sample_surface(bad, 10, 0), InvalidArgument);
    bad = geom::box_mesh({1, 1, 1});
    bad.vertices[2].x() = NAN;
    EXPECT_THROW(geom::sample_surface(bad, 10, 0), InvalidArgument);
    TriangleMesh flat;
    flat.vertices = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}};
    flat.faces = {{0, 1, 2}};
    try {
        geom::sample_surface(flat, 10, 0);
        FAIL() << "expected an error";
    } catch (const InvalidArgument& e) {
        EXPECT_NE(std::string(e.what()).find("zero surface area"), std::string::npos);
    }
}

TEST(KdTree, MatchesBruteForce) {
    SplitMix64 rng(9);
    std::vector<Vector3d> points;
    for (int i = 0; i < 3000; ++i) // uniform points, a tight cluster and exact duplicates
        points.emplace_back(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
    for (int i = 0; i < 1000; ++i)
        points.emplace_back(0.3 + 1e-4 * rng.uniform(), 0.1, -0.2 + 1e-4 * rng.uniform());
    for (int i = 0; i < 200; ++i)
        points.push_back(points[static_cast<std::size_t>(i) * 7]);
    for (int leaf : {1, 8, 64}) {
        const KdTree tree(points, leaf);
        EXPECT_EQ(tree.size(), points.size());
        for (int q = 0; q < 1000; ++q) {
            const Vector3d query(rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5),
                                 rng.uniform(-1.5, 1.5));
            double best = std::numeric_limits<double>::infinity();
            for (const auto& p : points)
                best = std::min(best, (p - query).squaredNorm());
            const auto nn = tree.nearest(query);
            ASSERT_EQ(nn.distance_squared, best);
            ASSERT_EQ((points[nn.index] - query).squaredNorm(), best);
        }
        // A query at a stored point finds distance 0.
        EXPECT_EQ(tree.nearest(points[3100]).distance_squared, 0.0);
    }
    const KdTree one({Vector3d(1, 2, 3)});
    EXPECT_EQ(one.nearest(Vector3d(1, 2, 5)).index, 0u);
    EXPECT_NEAR(one.nearest_distances({Vector3d(1, 2, 5)})[0], 2.0, 1e-15);
}

TEST(KdTree, RejectsBadInput) {
    EXPECT_THROW(KdTree(std::vector<Vector3d>{}), InvalidArgument);
    EXPECT_THROW(KdTree({Vector3d(0, 0, 0), Vector3d(NAN, 0, 0)}), InvalidArgument);
    EXPECT_THROW(KdTree({Vector3d::Zero()}, 0), InvalidArgument);
    const KdTree tree({Vector3d::Zero()});
    EXPECT_THROW(tree.nearest(Vector3d(INFINITY, 0, 0)), InvalidArgument);
}

// Every formula on a hand-made case: one ground-truth point at the origin, four predicted ones.
TEST(SurfaceMetrics, FormulasOnAHandMadeCase) {
    SurfaceSamples gt, pred;
    gt.points = {Vector3d::Zero()};
    gt.normals = {Vector3d::UnitZ()};
    pred.points = {{0.005, 0, 0}, {0.02, 0, 0}, {0.03, 0, 0}, {0.2, 0, 0}};
    pred.normals = {Vector3d::UnitZ(), Vector3d::UnitX(), -Vector3d::UnitZ(), Vector3d::UnitY()};
    const auto s = m::compare_samples(pred, gt);
    EXPECT_NEAR(s.accuracy, (0.005 + 0.02 + 0.03 + 0.2) / 4, 1e-15);
    EXPECT_NEAR(s.completeness, 0.005, 1e-15);
    EXPECT_NEAR(s.chamfer_l1, 0.5 * (0.06375 + 0.005), 1e-15);
    EXPECT_NEAR(s.hausdorff, 0.2, 1e-15);
    EXPECT_NEAR(s.normal_consistency, 0.5 * (0.5 + 1.0), 1e-15); // |n.n|: 1,0,1,0 and 1
    ASSERT_EQ(s.f_scores.size(), 2u);
    EXPECT_EQ(s.f_scores[0].threshold, 0.05);
    EXPECT_NEAR(s.f_scores[0].precision, 0.75, 1e-15);
    EXPECT_NEAR(s.f_scores[0].recall, 1.0, 1e-15);
    EXPECT_NEAR(s.f_scores[0].f, 2 * 0.75 / 1.75, 1e-15);
    EXPECT_NEAR(s.f_scores[1].precision, 0.25, 1e-15);
    EXPECT_NEAR(s.f_scores[1].f, 2 * 0.25 / 1.25, 1e-15);

    const auto same = m::compare_samples(pred, pred);
    EXPECT_EQ(same.chamfer_l1, 0.0);
    EXPECT_EQ(same.hausdorff, 0.0);
    EXPECT_EQ(same.normal_consistency, 1.0);
    EXPECT_EQ(same.f_scores[1].f, 1.0);
}

// Identical meshes sampled independently (two sub-streams of the seed): the only error is the
// sampling floor, CD ~ E[s] = 1 / (2 sqrt rho) with rho = 100k / area.
TEST(SurfaceMetrics, IdenticalMeshesScorePerfectlyUpToTheSamplingFloor) {
    const TriangleMesh sphere = geom::icosphere(6, 0.5); // 81920 faces
    const auto s = m::surface_metrics(sphere, sphere);
    EXPECT_NEAR(s.scale, 1.0, 1e-12); // axis points are vertices, so it touches the cube already
    const double rho = 1e5 / geom::surface_area(sphere);
    const double floor = 1.0 / (2.0 * std::sqrt(rho)); // ~0.0028
    EXPECT_GT(s.chamfer_l1, 0.8 * floor);
    EXPECT_LT(s.chamfer_l1, 1.2 * floor);
    // The largest gap among n samples stays below sqrt((ln n + ln 1e9) / (pi rho)) except with
    // probability 1e-9.
    EXPECT_LT(s.hausdorff, std::sqrt((std::log(1e5) + std::log(1e9)) / (pi * rho)));
    EXPECT_GT(s.normal_consistency, 0.999);
    EXPECT_EQ(s.f_scores[0].f, 1.0);   // tau = 0.05: all within
    EXPECT_GT(s.f_scores[1].f, 0.999); // tau = 0.01: P(s > tau) = exp(-pi rho tau^2) ~ 5e-5
}

// A sphere of radius r against a concentric one of radius r + delta: every nearest-neighbour
// distance is at least delta - t (t: how far the flat faces sink inside the sphere), and at most
// sqrt((delta + t)^2 + s^2) with s the tangential gap, so
//   delta - t <= CD <= delta + t + E[s^2] / (2 delta) = delta + t + 1 / (2 pi rho delta),
//   delta - t <= HD <= sqrt((delta + t)^2 + (ln n + ln 1e9) / (pi rho))   (fails w.p. 1e-9).
TEST(SurfaceMetrics, ConcentricSpheresGiveDeltaUpToTheSamplingFloor) {
    const double r = 0.5, delta = 0.03;
    const TriangleMesh gt = geom::icosphere(6, r), pred = geom::icosphere(6, r + delta);
    const auto s = m::surface_metrics(pred, gt);
    ASSERT_NEAR(s.scale, 1.0, 1e-12);
    const double t = tessellation_depth(pred, r + delta);       // ~3e-5, the larger of the two
    const double rho = 1e5 / geom::surface_area(pred);          // the sparser of the two sets
    const double cd_floor = t + 1.0 / (2.0 * pi * rho * delta); // ~2e-4 above delta
    EXPECT_GE(s.accuracy, delta - t);
    EXPECT_GE(s.completeness, delta - t);
    EXPECT_LE(s.chamfer_l1, delta + cd_floor);
    EXPECT_GE(s.hausdorff, delta - t);
    EXPECT_LE(s.hausdorff,
              std::sqrt((delta + t) * (delta + t) + (std::log(1e5) + std::log(1e9)) / (pi * rho)));
    EXPECT_GT(s.normal_consistency, 0.999);
    EXPECT_EQ(s.f_scores[0].f, 1.0); // delta < 0.05 with room to spare for the gaps
    EXPECT_EQ(s.f_scores[1].f, 0.0); // every distance exceeds delta - t > 0.01
}

// The upper half of a sphere (a UV sphere has its equator as a vertex ring, so the half is exact)
// against the whole sphere, r = 0.5. A lower-hemisphere point at latitude -psi is a chord
// 2 r sin(psi / 2) from the rim, so:
//   recall(tau) = 1/2 + sin(2 asin(tau / 2r)) / 2,
//   completeness = 1/2 * 2r (2 sqrt 2 - 2) / 3 + (upper half's floor, E[s] / 2),
//   HD = r sqrt 2 (south pole to rim), precision = 1, accuracy = the floor.
TEST(SurfaceMetrics, HalfSphereAgainstSphere) {
    const double r = 0.5;
    const TriangleMesh sphere = geom::uv_sphere(200, 400, r);
    TriangleMesh half = sphere;
    half.faces.clear();
    for (const auto& f : sphere.faces) {
        if (sphere.vertices[f[0]].z() + sphere.vertices[f[1]].z() + sphere.vertices[f[2]].z() > 0)
            half.faces.push_back(f);
    }
    const auto s = m::surface_metrics(half, sphere);
    ASSERT_NEAR(s.scale, 1.0, 1e-12);
    const double rho_full = 1e5 / geom::surface_area(sphere), rho_half = 2.0 * rho_full;
    const double floor_full = 1.0 / (2.0 * std::sqrt(rho_full));
    const double floor_half = 1.0 / (2.0 * std::sqrt(rho_half));
    EXPECT_LT(s.accuracy, 1.2 * floor_full);
    const double lower_mean = 2.0 * r * (2.0 * std::sqrt(2.0) - 2.0) / 3.0;
    EXPECT_NEAR(s.completeness, 0.5 * lower_mean + 0.5 * floor_half, 0.003); // 0.003: sampling
    EXPECT_NEAR(s.hausdorff, r * std::sqrt(2.0), 0.01);
    for (const auto& f : s.f_scores) {
        const double recall = 0.5 + 0.5 * std::sin(2.0 * std::asin(f.threshold / (2.0 * r)));
        EXPECT_GT(f.precision, 0.999) << f.threshold;
        EXPECT_NEAR(f.recall, recall, 0.01) << f.threshold; // binomial 5 sigma = 0.008
    }
}

TEST(SurfaceMetrics, ScaleFitsTheGroundTruthIntoTheUnitCube) {
    const TriangleMesh box = geom::box_mesh({0.2, 0.4, 1.0});
    EXPECT_NEAR(m::unit_cube_scale(box), 0.5, 1e-15);
    // Both meshes scale together, so scaling the pair changes nothing but rounding.
    const TriangleMesh sphere = geom::icosphere(4, 0.4, {0.05, 0, 0});
    m::SurfaceMetricOptions options;
    options.samples = 20000;
    const auto a = m::surface_metrics(sphere, box, options);
    const auto b =
        m::surface_metrics(geom::transformed(sphere, 3.0), geom::transformed(box, 3.0), options);
    EXPECT_NEAR(a.scale, 3.0 * b.scale, 1e-12);
    EXPECT_NEAR(a.chamfer_l1, b.chamfer_l1, 1e-6);
    EXPECT_NEAR(a.hausdorff, b.hausdorff, 1e-6);
    options.fit_ground_truth_to_cube = false;
    EXPECT_EQ(m::surface_metrics(sphere, box, options).scale, 1.0);
}

TEST(SurfaceMetrics, RejectsEmptyOrBrokenMeshes) {
    const TriangleMesh sphere = geom::icosphere(2);
    try {
        m::surface_metrics(TriangleMesh{}, sphere);
        FAIL() << "expected an error";
    } catch (const InvalidArgument& e) {
        EXPECT_NE(std::string(e.what()).find("predicted"), std::string::npos) << e.what();
    }
    TriangleMesh broken = sphere;
    broken.vertices[0].y() = NAN;
    EXPECT_THROW(m::surface_metrics(sphere, broken), InvalidArgument);
    m::SurfaceMetricOptions none;
    none.samples = 0;
    EXPECT_THROW(m::surface_metrics(sphere, sphere, none), InvalidArgument);
    SurfaceSamples mismatched;
    mismatched.points = {Vector3d::Zero()};
    EXPECT_THROW(m::compare_samples(mismatched, mismatched), InvalidArgument);
}
