// Marching-cubes tests: a sphere SDF grid gives a closed genus-0 mesh with outward faces whose
// vertices lie on the sphere within the interpolation error and whose volume is 4/3 pi r^3
// within 1%; a torus gives genus 1; grid values exactly on the level keep the mesh manifold;
// values on or within rounding of the level give no slivers and survive a float PLY round trip;
// float and double grids agree; empty, clipped and bad grids behave as documented.
#include "io/marching_cubes.hpp"
#include "io/mesh_io.hpp"
#include "model/geometry/mesh_distance.hpp"
#include "runtime/error.hpp"

#include <gtest/gtest.h>

#include <unistd.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <set>
#include <string>
#include <utility>
#include <vector>

using namespace gcray;
using Eigen::Vector3d;
using gcray::geom::TriangleMesh;

namespace {

// Samples f on the G^3 lattice over [-B, B]^3, x fastest (the layout of ops::sdf_grid).
std::vector<double> sample(const std::function<double(const Vector3d&)>& f, int G, double B) {
    std::vector<double> v(static_cast<std::size_t>(G) * G * G);
    const double h = 2 * B / (G - 1);
    for (int z = 0; z < G; ++z)
        for (int y = 0; y < G; ++y)
            for (int x = 0; x < G; ++x)
                v[static_cast<std::size_t>(x + G * (y + G * z))] =
                    f(Vector3d(-B + x * h, -B + y * h, -B + z * h));
    return v;
}

double signed_volume(const TriangleMesh& m) {
    double v = 0;
    for (const Eigen::Vector3i& f : m.faces)
        v += m.vertices[f[0]].dot(m.vertices[f[1]].cross(m.vertices[f[2]])) / 6.0;
    return v;
}

// V - E + F: 2 for a closed genus-0 surface, 0 for a torus.
long euler_characteristic(const TriangleMesh& m) {
    std::set<std::pair<int, int>> edges;
    for (const Eigen::Vector3i& f : m.faces)
        for (int k = 0; k < 3; ++k)
            edges.insert(std::minmax(f[k], f[(k + 1) % 3]));
    return static_cast<long>(m.vertices.size()) - static_cast<long>(edges.size()) +
           static_cast<long>(m.faces.size());
}

const Vector3d centre(0.031, -0.017, 0.012); // off the lattice, so no symmetry helps
const double radius = 0.7;

double sphere(const Vector3d& p) {
    return (p - centre).norm() - radius;
}

} // namespace

TEST(MarchingCubes, SphereIsClosedOutwardAndOnTheSphere) {
    const int G = 64;
    const double B = 1.0, h = 2 * B / (G - 1);
    const TriangleMesh m = io::marching_cubes(sample(sphere, G, B), G, B);
    ASSERT_FALSE(m.empty());
    EXPECT_TRUE(geom::is_closed_oriented_manifold(m)); // every edge shared by two faces
    EXPECT_EQ(euler_characteristic(m), 2);
    // Linear interpolation along an edge of the curved SDF puts a vertex about h^2 / (8 r) off
    // the sphere, more where an edge meets the sphere at a grazing angle; h^2 / (2 r) bounds it
    // with room (well below h).
    double max_off = 0;
    for (const Vector3d& v : m.vertices)
        max_off = std::max(max_off, std::abs(sphere(v)));
    const double volume = signed_volume(m);
    const double exact = 4.0 / 3.0 * M_PI * radius * radius * radius;
    std::printf("G %d: %zu vertices, %zu faces; max |sdf(vertex)| %.3g (h %.3g, h^2/8r %.3g); "
                "volume %.6f vs %.6f (%.3f%%)\n",
                G, m.vertices.size(), m.faces.size(), max_off, h, h * h / (8 * radius), volume,
                exact, 100 * (volume - exact) / exact);
    EXPECT_LE(max_off, h * h / (2 * radius));
    EXPECT_GT(volume, 0.0); // outward faces
    EXPECT_NEAR(volume, exact, 0.01 * exact);
    // Every face's normal points away from the centre.
    for (const Eigen::Vector3i& f : m.faces) {
        const Vector3d n =
            (m.vertices[f[1]] - m.vertices[f[0]]).cross(m.vertices[f[2]] - m.vertices[f[0]]);
        ASSERT_GT(n.dot((m.vertices[f[0]] + m.vertices[f[1]] + m.vertices[f[2]]) / 3 - centre),
                  0.0);
    }
}

TEST(MarchingCubes, ItsSdfMatchesTheGridItCameFrom) {
    // Through point-mesh distance: the mesh's SDF at the lattice points is the sphere's within
    // the vertex error plus the chord sag of triangles about h long.
    const int G = 40;
    const double B = 1.0, h = 2 * B / (G - 1);
    const std::vector<double> grid = sample(sphere, G, B);
    const geom::MeshDistance md(io::marching_cubes(grid, G, B));
    double max_err = 0;
    for (int z = 0; z < G; z += 3)
        for (int y = 0; y < G; y += 3)
            for (int x = 0; x < G; x += 3) {
                const Vector3d p(-B + x * h, -B + y * h, -B + z * h);
                max_err = std::max(max_err, std::abs(md.signed_distance(p) - sphere(p)));
            }
    std::printf("max |mesh sdf - sphere sdf| at lattice points %.3g (h %.3g)\n", max_err, h);
    EXPECT_LE(max_err, h * h / radius);
}

TEST(MarchingCubes, TorusHasGenusOne) {
    const auto torus = [](const Vector3d& p) {
        const double q = std::hypot(p.x(), p.y()) - 0.6;
        return std::hypot(q, p.z()) - 0.25;
    };
    const TriangleMesh m = io::marching_cubes(sample(torus, 48, 1.0), 48, 1.0);
    EXPECT_TRUE(geom::is_closed_oriented_manifold(m));
    EXPECT_EQ(euler_characteristic(m), 0);
    const double exact = 2 * M_PI * M_PI * 0.6 * 0.25 * 0.25;
    EXPECT_NEAR(signed_volume(m), exact, 0.02 * exact);
}

TEST(MarchingCubes, ValuesExactlyOnTheLevelKeepTheMeshManifold) {
    // A cube whose faces lie on lattice planes: many grid values are exactly 0.
    const int G = 21;
    const double B = 1.0, a = 0.5; // x = +-0.5 are lattice planes (h = 0.1)
    const auto cube = [&](const Vector3d& p) { return p.cwiseAbs().maxCoeff() - a; };
    const std::vector<double> grid = sample(cube, G, B);
    ASSERT_EQ(std::count(grid.begin(), grid.end(), 0.0), 602); // the 11^3 - 9^3 shell
    const TriangleMesh m = io::marching_cubes(grid, G, B);
    EXPECT_TRUE(geom::is_closed_oriented_manifold(m));
    EXPECT_EQ(euler_characteristic(m), 2);
    // Marching cubes chamfers each of the 12 edges by a right triangle with legs h (the lattice
    // cannot hold the sharp edge); the zeros, lifted by 1e-4 h, move the faces by no more.
    const double h = 2 * B / (G - 1), full = 8 * a * a * a;
    EXPECT_LT(signed_volume(m), full);
    EXPECT_GT(signed_volume(m), full - 12 * (h * h / 2) * (2 * a));
    double min_area = 1e300;
    for (const Eigen::Vector3i& f : m.faces)
        min_area = std::min(min_area, (m.vertices[f[1]] - m.vertices[f[0]])
                                          .cross(m.vertices[f[2]] - m.vertices[f[0]])
                                          .norm());
    EXPECT_GT(min_area, 0.0);
}

TEST(MarchingCubes, LatticePointsOnTheSphereGiveNoDegenerateFaces) {
    // Integer lattice (h = 1) and a sphere of radius 5 through lattice points such as (3, 4, 0):
    // zeros with inside neighbours along two axes, where two crossed edges would meet in one
    // point and collapse the triangles between them.
    const int G = 21;
    const double B = 10.0;
    const auto ball = [](const Vector3d& p) { return p.norm() - 5.0; };
    std::vector<double> grid = sample(ball, G, B);
    ASSERT_EQ(std::count(grid.begin(), grid.end(), 0.0), 30); // (5,0,0) and (3,4,0) patterns
    // Exactly on the level, and within rounding of it on either side.
    for (const double offset : {0.0, 1e-13, -1e-13}) {
        for (double& v : grid)
            if (std::abs(v) < 1e-9)
                v = offset;
        const TriangleMesh m = io::marching_cubes(grid, G, B);
        EXPECT_TRUE(geom::is_closed_oriented_manifold(m)) << offset;
        EXPECT_EQ(euler_characteristic(m), 2) << offset;
        double min_area = 1e300;
        for (const Eigen::Vector3i& f : m.faces)
            min_area = std::min(min_area, (m.vertices[f[1]] - m.vertices[f[0]])
                                              .cross(m.vertices[f[2]] - m.vertices[f[0]])
                                              .norm());
        // h = 1 and vertices >= ~1e-4 from grid points: small triangles near a grid point, but
        // none of rounding size (edges of 1e-4 give |cross| ~ 1e-8).
        EXPECT_GT(min_area, 1e-9) << offset;
        // Stored as float32 PLY and read back (which merges identical positions), it stays
        // the same closed mesh.
        const std::filesystem::path file = std::filesystem::path(::testing::TempDir()) /
                                           ("gcray_mc_" + std::to_string(::getpid()) + ".ply");
        io::write_mesh(file, m);
        const TriangleMesh back = io::read_mesh(file);
        std::filesystem::remove(file);
        EXPECT_EQ(back.vertices.size(), m.vertices.size()) << offset;
        EXPECT_EQ(back.faces.size(), m.faces.size()) << offset;
        EXPECT_TRUE(geom::is_closed_oriented_manifold(back)) << offset;
    }
}

TEST(MarchingCubes, FloatAndDoubleGridsAgree) {
    const int G = 32;
    const std::vector<double> d = sample(sphere, G, 1.0);
    const std::vector<float> f(d.begin(), d.end());
    const TriangleMesh md = io::marching_cubes(d, G, 1.0);
    const TriangleMesh mf = io::marching_cubes(f, G, 1.0);
    const TriangleMesh mp = io::marching_cubes(f.data(), f.size(), G, 1.0);
    ASSERT_EQ(md.faces.size(), mf.faces.size());
    ASSERT_EQ(md.vertices.size(), mf.vertices.size());
    EXPECT_EQ(mf.faces, mp.faces);
    double max_diff = 0;
    for (std::size_t i = 0; i < md.vertices.size(); ++i)
        max_diff = std::max(max_diff, (md.vertices[i] - mf.vertices[i]).norm());
    EXPECT_LE(max_diff, 1e-5);
}

TEST(MarchingCubes, OtherLevelsAndBounds) {
    // The level set sdf = 0.1 of the sphere is the sphere of radius r + 0.1.
    const int G = 48;
    const double B = 1.5;
    const TriangleMesh m = io::marching_cubes(sample(sphere, G, B), G, B, 0.1);
    double max_off = 0;
    for (const Vector3d& v : m.vertices)
        max_off = std::max(max_off, std::abs((v - centre).norm() - (radius + 0.1)));
    const double h = 2 * B / (G - 1);
    EXPECT_LE(max_off, h * h / (2 * (radius + 0.1)));
}

TEST(MarchingCubes, EmptyAndClippedSurfaces) {
    const int G = 16;
    EXPECT_TRUE(io::marching_cubes(std::vector<double>(G * G * G, 1.0), G, 1.0).empty());
    EXPECT_TRUE(io::marching_cubes(std::vector<double>(G * G * G, -1.0), G, 1.0).empty());
    // A sphere larger than the grid is cut open at the grid's faces.
    const auto big = [](const Vector3d& p) { return p.norm() - 1.2; };
    const TriangleMesh m = io::marching_cubes(sample(big, G, 1.0), G, 1.0);
    EXPECT_FALSE(m.empty());
    EXPECT_FALSE(geom::is_closed_oriented_manifold(m));
}

TEST(MarchingCubes, RejectsBadGrids) {
    const int G = 8;
    std::vector<double> grid = sample(sphere, G, 1.0);
    EXPECT_THROW(io::marching_cubes(grid, 1, 1.0), InvalidArgument);
    EXPECT_THROW(io::marching_cubes(grid, 9, 1.0), InvalidArgument);
    EXPECT_THROW(io::marching_cubes(std::vector<double>(grid.begin(), grid.end() - 1), G, 1.0),
                 InvalidArgument);
    EXPECT_THROW(io::marching_cubes(grid, G, 0.0), InvalidArgument);
    EXPECT_THROW(io::marching_cubes(grid, G, std::nan("")), InvalidArgument);
    EXPECT_THROW(io::marching_cubes(grid, G, 1.0, std::nan("")), InvalidArgument);
    EXPECT_THROW(io::marching_cubes(nullptr, 512, G, 1.0), InvalidArgument);
    grid[3 + G * (4 + G * 5)] = std::nan("");
    try {
        io::marching_cubes(grid, G, 1.0);
        FAIL() << "no error for a NaN value";
    } catch (const InvalidArgument& e) {
        EXPECT_NE(std::string(e.what()).find("(x 3, y 4, z 5) is not finite"), std::string::npos)
            << e.what();
    }
}
