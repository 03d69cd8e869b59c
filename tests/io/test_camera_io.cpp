// Across the camera formats: cameras.json -> COLMAP text -> transforms.json -> cameras.json gives
// the same cameras (R and K within 1e-12), the shared checks reject what they should, and a
// camera keeps projecting the same world point to the same pixel through every format.
#include "io/cameras_json.hpp"
#include "io/colmap_text.hpp"
#include "io/transforms_json.hpp"

#include "io_test_support.hpp"

#include <random>

using gcray::geom::Camera;
using gcray::io::check_camera;
using gcray::io::testing::expect_invalid;
using gcray::io::testing::expect_same_views;
using gcray::io::testing::random_views;
using gcray::io::testing::ScratchDir;

TEST(CameraFormats, JsonToColmapToTransformsAndBack) {
    ScratchDir dir;
    std::mt19937_64 rng(41);
    const auto views = random_views(rng, 8);
    gcray::io::write_cameras_json(dir.file("cameras.json"), views);
    const auto from_json = gcray::io::read_cameras_json(dir.file("cameras.json")).views;
    gcray::io::write_colmap_text(dir.str(), from_json);
    const auto from_colmap = gcray::io::read_colmap_text(dir.str()).cameras.views;
    gcray::io::write_transforms_json(dir.file("transforms.json"), from_colmap);
    const auto from_transforms = gcray::io::read_transforms_json(dir.file("transforms.json")).views;
    gcray::io::write_cameras_json(dir.file("again.json"), from_transforms);
    const auto back = gcray::io::read_cameras_json(dir.file("again.json")).views;
    expect_same_views(views, back, 1e-12);

    // The geometry, not just the numbers: a point in front of each camera lands on the same
    // pixel (1e-9 px on images up to 1024 px).
    for (size_t i = 0; i < views.size(); ++i) {
        const Camera& a = views[i].camera;
        const Eigen::Vector3d world = a.centre() + a.R.transpose() * Eigen::Vector3d(0.3, -0.2, 4);
        EXPECT_LE((a.project(world) - back[i].camera.project(world)).norm(), 1e-9);
    }
}

TEST(CameraFormats, CheckCameraNamesTheProblem) {
    Camera c;
    c.width = 8;
    c.height = 8;
    check_camera(c, "x"); // identity R and K, positive size: fine
    Camera bad = c;
    bad.R(0, 1) = 2e-6; // just outside the 1e-6 orthonormality tolerance
    expect_invalid([&] { check_camera(bad, "f.json: camera 3"); },
                   {"f.json: camera 3", "not a rotation"});
    bad = c;
    bad.R(0, 1) = 5e-7; // inside it
    check_camera(bad, "x");
    bad = c;
    bad.K(0, 0) = 0.0;
    expect_invalid([&] { check_camera(bad, "w"); }, {"w", "focal"});
    bad = c;
    bad.K(2, 0) = 0.1;
    expect_invalid([&] { check_camera(bad, "w"); }, {"w", "pinhole"});
    bad = c;
    bad.width = 0;
    expect_invalid([&] { check_camera(bad, "w"); }, {"w", "size"});
    bad = c;
    bad.K(1, 2) = std::numeric_limits<double>::quiet_NaN();
    expect_invalid([&] { check_camera(bad, "w"); }, {"w", "K", "non-finite"});
}
