// Mesh file tests: PLY/OBJ write -> read round trips, each readable format written by hand
// (quads, a non-convex polygon, STL triangle soup), vertex welding, every kind of bad file
// giving an error that names it, atomic writes, and a real closed mesh from Debian's
// libcgal-demo data when it is installed.
#include "io/cgal_data.hpp"
#include "io/mesh_io.hpp"
#include "model/geometry/mesh_distance.hpp"
#include "model/geometry/mesh_normalize.hpp"
#include "model/geometry/mesh_primitives.hpp"
#include "runtime/error.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <string>
#include <vector>

using namespace gcray;
using Eigen::Vector3d;
using gcray::geom::TriangleMesh;
namespace fs = std::filesystem;

namespace {

// A fresh folder per test, removed afterwards.
class MeshIo : public ::testing::Test {
  protected:
    void SetUp() override {
        const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
        dir_ = fs::path(::testing::TempDir()) /
               ("gcray_mesh_io_" + std::to_string(::getpid()) + "_" + info->name());
        fs::remove_all(dir_);
        fs::create_directories(dir_);
    }
    void TearDown() override { fs::remove_all(dir_); }

    fs::path file(const std::string& name, const std::string& text) const {
        const fs::path p = dir_ / name;
        std::ofstream(p, std::ios::binary) << text;
        return p;
    }
    fs::path path(const std::string& name) const { return dir_ / name; }

    fs::path dir_;
};

// The message of the InvalidArgument that reading `p` throws ("" when none is thrown).
std::string read_error(const fs::path& p) {
    try {
        io::read_mesh(p);
    } catch (const InvalidArgument& e) {
        return e.what();
    }
    return "";
}

// True when `message` names the file and contains `what`.
::testing::AssertionResult names(const std::string& message, const fs::path& p,
                                 const std::string& what) {
    if (message.empty())
        return ::testing::AssertionFailure() << "no error reading " << p;
    if (message.find(p.string()) == std::string::npos)
        return ::testing::AssertionFailure() << "message does not name the file: " << message;
    if (message.find(what) == std::string::npos)
        return ::testing::AssertionFailure() << "message lacks '" << what << "': " << message;
    return ::testing::AssertionSuccess();
}

// Unit cube [0, 1]^3 as 6 outward quads: the same surface in every text format below.
const char* const cube_vertices[] = {"0 0 0", "1 0 0", "1 1 0", "0 1 0",
                                     "0 0 1", "1 0 1", "1 1 1", "0 1 1"};
const int cube_quads[6][4] = {{0, 3, 2, 1}, {4, 5, 6, 7}, {0, 1, 5, 4},
                              {2, 3, 7, 6}, {1, 2, 6, 5}, {0, 4, 7, 3}};

void expect_unit_cube(const TriangleMesh& m) {
    EXPECT_EQ(m.vertices.size(), 8u);
    EXPECT_EQ(m.faces.size(), 12u);
    EXPECT_TRUE(geom::is_closed_oriented_manifold(m));
    EXPECT_NEAR(geom::signed_volume(m), 1.0, 1e-12);
}

} // namespace

TEST_F(MeshIo, PlyAndObjRoundTrips) {
    // Off-centre, rotated, with coordinates that need all float digits.
    TriangleMesh m = geom::icosphere(3, 1.7);
    const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Vector3d(1, 2, 3).normalized()).matrix();
    for (Vector3d& v : m.vertices)
        v = R * v + Vector3d(12.345678, -3.21, 0.001);
    double scale = 0;
    for (const Vector3d& v : m.vertices)
        scale = std::max(scale, v.cwiseAbs().maxCoeff());
    for (const char* name : {"sphere.ply", "sphere.obj", "SPHERE.PLY"}) {
        io::write_mesh(path(name), m);
        const TriangleMesh r = io::read_mesh(path(name));
        ASSERT_EQ(r.vertices.size(), m.vertices.size()) << name;
        ASSERT_EQ(r.faces.size(), m.faces.size()) << name;
        double max_err = 0;
        for (std::size_t i = 0; i < m.vertices.size(); ++i)
            max_err = std::max(max_err, (r.vertices[i] - m.vertices[i]).cwiseAbs().maxCoeff());
        for (std::size_t f = 0; f < m.faces.size(); ++f)
            ASSERT_EQ(r.faces[f], m.faces[f]) << name << " face " << f;
        // Float32 storage: half an ulp of the largest coordinate (2^-24 relative), plus room for
        // the decimal text of OBJ.
        std::printf("%s: max vertex error %.3g (largest coordinate %.3g)\n", name, max_err, scale);
        EXPECT_LE(max_err, 1.2e-7 * scale) << name;
    }
    // No temporary files are left next to the outputs.
    int files = 0;
    for ([[maybe_unused]] const auto& entry : fs::directory_iterator(dir_))
        ++files;
    EXPECT_EQ(files, 3);
}

TEST_F(MeshIo, ReadsQuadCubesInEveryFormat) {
    std::string off = "OFF\n# a comment line\n8 6 12\n";
    std::string obj = "# cube\n";
    std::string ply = "ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float "
                      "y\nproperty float z\nelement face 6\nproperty list uchar int "
                      "vertex_indices\nend_header\n";
    for (const char* v : cube_vertices) {
        off += std::string(v) + "  # trailing comment\n";
        obj += "v " + std::string(v) + "\n";
        ply += std::string(v) + "\n";
    }
    for (const auto& q : cube_quads) {
        char line[64];
        std::snprintf(line, sizeof line, "4 %d %d %d %d\n", q[0], q[1], q[2], q[3]);
        off += line;
        ply += line;
        std::snprintf(line, sizeof line, "f %d %d %d %d\n", q[0] + 1, q[1] + 1, q[2] + 1, q[3] + 1);
        obj += line;
    }
    expect_unit_cube(io::read_mesh(file("cube.off", off)));
    expect_unit_cube(io::read_mesh(file("cube.obj", obj)));
    expect_unit_cube(io::read_mesh(file("cube.ply", ply)));

    // STL: 12 triangles with their own corners each; merging gives the 8 shared vertices.
    const auto corner = [](int i) { return std::string(cube_vertices[i]); };
    std::string stl = "solid cube\n";
    for (const auto& q : cube_quads)
        for (const auto& t : {std::array<int, 3>{q[0], q[1], q[2]}, {q[0], q[2], q[3]}}) {
            stl += " facet normal 0 0 0\n  outer loop\n";
            for (const int k : t)
                stl += "   vertex " + corner(k) + "\n";
            stl += "  endloop\n endfacet\n";
        }
    stl += "endsolid cube\n";
    expect_unit_cube(io::read_mesh(file("cube.stl", stl)));
}

TEST_F(MeshIo, OffVariantsAndHeaderOnOneLine) {
    // COFF with colours after every vertex and face; counts on the header line.
    std::string off = "COFF 8 6 0\n";
    for (const char* v : cube_vertices)
        off += std::string(v) + " 0.5 0.5 0.5 1\n";
    for (const auto& q : cube_quads)
        off += "4 " + std::to_string(q[0]) + " " + std::to_string(q[1]) + " " +
               std::to_string(q[2]) + " " + std::to_string(q[3]) + " 255 0 0\n";
    expect_unit_cube(io::read_mesh(file("colour.off", off)));
}

TEST_F(MeshIo, TriangulatesNonConvexPolygonsKeepingTheirOrientation) {
    // An L-shaped hexagon listed from a vertex that does not see all others: a fan from it
    // would cover area outside the L with a clockwise triangle.
    const std::string off = "OFF\n6 1 0\n2 0 0\n2 1 0\n1 1 0\n1 2 0\n0 2 0\n0 0 0\n"
                            "6 0 1 2 3 4 5\n";
    const TriangleMesh m = io::read_mesh(file("ell.off", off));
    ASSERT_EQ(m.faces.size(), 4u);
    double area = 0;
    for (const Eigen::Vector3i& f : m.faces) {
        const Vector3d n =
            (m.vertices[f[1]] - m.vertices[f[0]]).cross(m.vertices[f[2]] - m.vertices[f[0]]);
        EXPECT_GT(n.z(), 0.0); // counter-clockwise like the polygon
        area += 0.5 * n.norm();
    }
    EXPECT_NEAR(area, 3.0, 1e-12);
}

TEST(MeshWeld, MergesIdenticalPositionsAndDropsCollapsedFaces) {
    TriangleMesh m;
    m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 0, 0}, {0, -0.0, 0}, {0, 1, 0}, {5, 5, 5}};
    m.faces = {{0, 1, 2}, {4, 3, 5}, {0, 4, 1}};
    EXPECT_EQ(io::weld_identical_vertices(m), 3u);
    ASSERT_EQ(m.vertices.size(), 4u);
    EXPECT_EQ(m.vertices[3], Vector3d(5, 5, 5)); // an unused vertex stays
    ASSERT_EQ(m.faces.size(), 2u);               // {0, 4, 1} became {0, 0, 1}
    EXPECT_EQ(m.faces[0], Eigen::Vector3i(0, 1, 2));
    EXPECT_EQ(m.faces[1], Eigen::Vector3i(0, 1, 2));
}

TEST_F(MeshIo, BadFilesGiveErrorsNamingThem) {
    const fs::path missing = path("missing.ply");
    EXPECT_TRUE(names(read_error(missing), missing, "no such file"));
    EXPECT_TRUE(names(read_error(dir_), dir_, "not a regular file"));
    const fs::path xyz = file("points.xyz", "0 0 0\n");
    EXPECT_TRUE(names(read_error(xyz), xyz, "unknown mesh format '.xyz'"));

    const fs::path garbage_ply = file("garbage.ply", "this is not a mesh\n\x01\x02\x03");
    EXPECT_TRUE(names(read_error(garbage_ply), garbage_ply, "not a PLY file"));
    const fs::path garbage_stl = file("garbage.stl", "solid x\n facet nonsense\n");
    EXPECT_FALSE(read_error(garbage_stl).empty());
    EXPECT_TRUE(names(read_error(garbage_stl), garbage_stl, "garbage.stl"));

    // OFF: each way a file can be broken.
    const std::string v3 = "0 0 0\n1 0 0\n0 1 0\n";
    const std::vector<std::pair<std::string, std::string>> off_cases = {
        {"", "the file is empty"},
        {"PLY\n", "expected an 'OFF' header"},
        {"OFF BINARY\n", "binary OFF is not supported"},
        {"4OFF\n3 1 0\n", "not supported"},
        {"OFF\n3\n", "counts"},
        {"OFF\n300000000 1 0\n" + v3, "do not fit in a file"},
        {"OFF\n3 1 0\n0 0 0\n1 0 0\n", "ends after 2 of 3 vertices"},
        {"OFF\n3 1 0\n0 0 0\n1 zero 0\n0 1 0\n3 0 1 2\n", "vertex 1 is not three numbers"},
        {"OFF\n3 1 0\n" + v3 + "3 0 1 3\n", "face 0 refers to vertex 3 but there are 3"},
        {"OFF\n3 1 0\n" + v3 + "3 0 -1 2\n", "refers to vertex -1"},
        {"OFF\n3 1 0\n" + v3 + "2 0 1\n", "face 0 has 2 vertices"},
        {"OFF\n3 1 0\n" + v3 + "4 0 1 2\n", "lists fewer than its 4 vertices"},
        {"OFF\n3 2 0\n" + v3 + "3 0 1 2\n", "ends after 1 of 2 faces"},
        {"OFF\n3 0 0\n" + v3, "no triangles"},
        {"OFF\n3 1 0\n0 0 0\nnan 0 0\n0 1 0\n3 0 1 2\n", "vertex 1 is not finite"},
        {"OFF\n3 1 0\n0 0 0\n1 0 inf\n0 1 0\n3 0 1 2\n", "vertex 1 is not finite"},
        {"OFF\n3 1 0\n0 0 0\n0 0 0\n0 1 0\n3 0 1 2\n", "no triangles with three distinct"},
    };
    for (std::size_t i = 0; i < off_cases.size(); ++i) {
        const fs::path p = file("case" + std::to_string(i) + ".off", off_cases[i].first);
        EXPECT_TRUE(names(read_error(p), p, off_cases[i].second)) << "OFF case " << i;
    }

    // PLY and OBJ whose parsers accept them but whose contents are invalid.
    const std::string ply_head = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                                 "property float y\nproperty float z\nelement face 1\n"
                                 "property list uchar int vertex_indices\nend_header\n";
    const fs::path ply_index = file("index.ply", ply_head + v3 + "3 0 1 7\n");
    EXPECT_TRUE(names(read_error(ply_index), ply_index, "refers to vertex 7"));
    const fs::path ply_nan = file("nan.ply", ply_head + "0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n");
    EXPECT_TRUE(names(read_error(ply_nan), ply_nan, "vertex 1 is not finite"));
    const fs::path obj_points = file("points.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n");
    EXPECT_TRUE(names(read_error(obj_points), obj_points, "no triangles"));
    const fs::path obj_index = file("index.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n");
    EXPECT_TRUE(names(read_error(obj_index), obj_index, "index.obj"));

    const fs::path ply_no_xyz =
        file("noxyz.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                          "end_header\n0\n");
    EXPECT_TRUE(names(read_error(ply_no_xyz), ply_no_xyz, "no 'vertex' element with x, y and z"));

    // Truncated files, which VTK 9.1's PLY reader crashes on and its STL reader half-reads.
    io::write_mesh(path("whole.ply"), geom::icosphere(2, 1));
    const auto size = fs::file_size(path("whole.ply"));
    for (const double keep : {0.1, 0.5, 0.99}) {
        fs::remove(path("cut.ply"));
        fs::copy_file(path("whole.ply"), path("cut.ply"));
        fs::resize_file(path("cut.ply"),
                        static_cast<std::uintmax_t>(keep * static_cast<double>(size)));
        EXPECT_TRUE(names(read_error(path("cut.ply")), path("cut.ply"),
                          "the file ends before all the data its PLY header declares"))
            << keep;
    }
    const fs::path ascii_cut = file("ascii_cut.ply", ply_head + v3 + "3 0 1");
    EXPECT_TRUE(names(read_error(ascii_cut), ascii_cut, "ends before all the data"));
    std::string stl(84, '\0');
    stl[80] = 2; // two triangles announced, one present
    stl += std::string(50, '\0');
    const fs::path stl_cut = file("cut.stl", stl);
    EXPECT_TRUE(names(read_error(stl_cut), stl_cut, "announces 2 triangles"));
}

TEST_F(MeshIo, WriteErrors) {
    const TriangleMesh m = geom::icosphere(1, 1);
    const fs::path nowhere = dir_ / "no_such_folder" / "m.ply";
    try {
        io::write_mesh(nowhere, m);
        FAIL() << "no error writing into a missing folder";
    } catch (const InvalidArgument&) {
        FAIL() << "a write failure is not an invalid argument";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find(nowhere.string()), std::string::npos) << e.what();
    }
    EXPECT_THROW(io::write_mesh(path("m.stl"), m), InvalidArgument);
    TriangleMesh bad = m;
    bad.faces[0][0] = 99;
    EXPECT_THROW(io::write_mesh(path("bad.ply"), bad), InvalidArgument);
    bad = m;
    bad.vertices[0].x() = std::nan("");
    EXPECT_THROW(io::write_mesh(path("bad.obj"), bad), InvalidArgument);
    EXPECT_THROW(io::write_mesh(path("empty.ply"), TriangleMesh{}), InvalidArgument);
    // Nothing, not even a temporary file, was left behind.
    EXPECT_TRUE(fs::is_empty(dir_));
}

TEST_F(MeshIo, RealClosedMeshFromCgalData) {
    const std::optional<fs::path> found = io::cgal_data_archive();
    if (!found)
        GTEST_SKIP() << "no CGAL data archive (Debian package libcgal-demo; "
                        "scripts/install-deps.sh installs it)";
    const fs::path archive = *found;
    const std::string cmd = "tar -xzf '" + archive.string() + "' -C '" + dir_.string() +
                            "' data/meshes/elephant.off 2>/dev/null";
    if (std::system(cmd.c_str()) != 0)
        GTEST_SKIP() << "could not extract data/meshes/elephant.off from " << archive;
    TriangleMesh m = io::read_mesh(dir_ / "data/meshes/elephant.off");
    EXPECT_EQ(m.vertices.size(), 2775u); // the counts in the file's header
    EXPECT_EQ(m.faces.size(), 5558u);
    EXPECT_TRUE(geom::is_closed_oriented_manifold(m));
    EXPECT_GT(geom::signed_volume(m), 0.0);
    geom::normalize_to_unit_sphere(m);
    double far = 0;
    for (const Vector3d& v : m.vertices)
        far = std::max(far, v.norm());
    EXPECT_NEAR(far, 1.0, 1e-12);
    // Both sign methods agree everywhere off the surface.
    const geom::MeshDistance pseudo(m, geom::SignMethod::pseudonormal);
    const geom::MeshDistance winding(m, geom::SignMethod::winding_number);
    std::mt19937 rng(2);
    std::uniform_real_distribution<double> u(-1, 1);
    int inside = 0;
    for (int i = 0; i < 3000; ++i) {
        const Vector3d p(u(rng), u(rng), u(rng));
        const double s = pseudo.signed_distance(p);
        EXPECT_EQ(s, winding.signed_distance(p)) << "point " << i;
        inside += s < 0;
    }
    EXPECT_GT(inside, 30);
}
