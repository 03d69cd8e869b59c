// Cameras to neural bundle rays: patch-centre layout, unit directions orthogonal to their
// moments, depths measured from p_perp (endpoints on an analytic sphere), the flat model layout,
// and bad input.
#include "model/geometry/rays.hpp"

#include "geometry_fixtures.hpp"
#include "runtime/error.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

namespace gcray::geom {
namespace {

using testing::random_camera;
using testing::sphere_hit;

constexpr int kS = 8; // 64 / 8

TEST(Rays, PatchGridAndCentres) {
    EXPECT_EQ(patch_grid_size(64, 8), 8);
    EXPECT_EQ(patch_grid_size(224, 16), 14);
    EXPECT_THROW(patch_grid_size(64, 7), InvalidArgument);
    EXPECT_THROW(patch_grid_size(0, 8), InvalidArgument);
    EXPECT_THROW(patch_grid_size(64, 0), InvalidArgument);
    // Row-major, centres at (col + 0.5) * 64 / 8 in the pixel convention of Camera::look_at.
    EXPECT_EQ(patch_centre(0, 8, 64, 64), Eigen::Vector2d(4.0, 4.0));
    EXPECT_EQ(patch_centre(7, 8, 64, 64), Eigen::Vector2d(60.0, 4.0));
    EXPECT_EQ(patch_centre(9, 8, 64, 64), Eigen::Vector2d(12.0, 12.0));
    EXPECT_EQ(patch_centre(63, 8, 64, 64), Eigen::Vector2d(60.0, 60.0));
    EXPECT_EQ(patch_centre(3, 2, 40, 20), Eigen::Vector2d(30.0, 15.0)); // non-square image
}

// |v| = 1 and v . m = 0 (1e-12); every ray passes through the camera centre (1e-12) and projects
// back to its patch centre (1e-9 px); p_perp is orthogonal to v.
TEST(Rays, ValidPlueckerRaysThroughTheCentre) {
    std::mt19937_64 rng(1);
    for (int trial = 0; trial < 20; ++trial) {
        const Camera cam = random_camera(rng);
        const RayBundle rays = camera_to_rays(cam, kS);
        ASSERT_EQ(rays.size(), kS * kS);
        const RayValidity ok = ray_validity(rays);
        EXPECT_LT(ok.max_unit_error, 1e-12);
        EXPECT_LT(ok.max_orthogonality_error, 1e-12);
        const Eigen::Vector3d c = cam.centre();
        for (int k = 0; k < rays.size(); ++k) {
            EXPECT_LT((c.cross(rays.v[k]) - rays.m[k]).norm(), 1e-12);
            const Eigen::Vector3d p = rays.closest_point(k);
            EXPECT_LT(std::abs(p.dot(rays.v[k])), 1e-12);
            // c lies on the line: its offset from p_perp is along v.
            EXPECT_LT((c - p).cross(rays.v[k]).norm(), 1e-12);
            const Eigen::Vector3d ahead = c + 0.7 * rays.v[k];
            EXPECT_LT((cam.project(ahead) - rays.pixel(k)).norm(), 1e-9);
            EXPECT_EQ(rays.d[k], 0.0);
            EXPECT_EQ(rays.mask[k], 0);
            EXPECT_LT((rays.endpoint(k) - p).norm(), 1e-15); // background endpoint = p_perp
        }
    }
}

// Foreground endpoints lie on the sphere (1e-9), project to their patch centres and are in front
// of the camera; the mask is exactly the set of rays that hit. The sphere is off the origin so
// the offset between p_perp and the camera centre matters.
TEST(Rays, SphereDepthsPutEndpointsOnTheSurface) {
    const Eigen::Vector3d centre(0.1, -0.2, 0.05);
    const double radius = 0.7;
    std::mt19937_64 rng(2);
    int foreground = 0, background = 0;
    for (int trial = 0; trial < 20; ++trial) {
        const Camera cam = random_camera(rng);
        const RayBundle rays =
            camera_to_rays(cam, kS, [&](const Eigen::Vector3d& o, const Eigen::Vector3d& v) {
                return sphere_hit(o, v, centre, radius);
            });
        for (int k = 0; k < rays.size(); ++k) {
            const bool hits = std::isfinite(sphere_hit(cam.centre(), rays.v[k], centre, radius));
            ASSERT_EQ(rays.mask[k], hits ? 1 : 0) << "ray " << k;
            if (!hits) {
                EXPECT_EQ(rays.d[k], 0.0);
                ++background;
                continue;
            }
            ++foreground;
            const Eigen::Vector3d e = rays.endpoint(k);
            EXPECT_NEAR((e - centre).norm(), radius, 1e-9) << "ray " << k;
            EXPECT_GT(cam.depth(e), 0.0);
            EXPECT_LT((cam.project(e) - rays.pixel(k)).norm(), 1e-9);
            // The nearer intersection: the surface normal faces the camera.
            EXPECT_LT((e - centre).dot(rays.v[k]), 0.0);
        }
    }
    EXPECT_GT(foreground, 200); // both kinds occur, so the test says something about each
    EXPECT_GT(background, 200);
}

TEST(Rays, HitArrayMatchesCallback) {
    std::mt19937_64 rng(3);
    const Camera cam = random_camera(rng);
    const Eigen::Vector3d centre(0.0, 0.1, 0.0);
    const auto hit = [&](const Eigen::Vector3d& o, const Eigen::Vector3d& v) {
        return sphere_hit(o, v, centre, 0.8);
    };
    const RayBundle from_callback = camera_to_rays(cam, kS, hit);
    std::vector<double> distances(kS * kS);
    for (int k = 0; k < kS * kS; ++k)
        distances[k] = k % 5 == 0 ? std::numeric_limits<double>::quiet_NaN()
                                  : hit(cam.centre(), from_callback.v[k]);
    const RayBundle from_array = camera_to_rays(cam, kS, distances);
    for (int k = 0; k < kS * kS; ++k) {
        EXPECT_EQ(from_array.v[k], from_callback.v[k]);
        if (k % 5 == 0) { // NaN means no hit
            EXPECT_EQ(from_array.mask[k], 0);
            EXPECT_EQ(from_array.d[k], 0.0);
        } else {
            EXPECT_EQ(from_array.mask[k], from_callback.mask[k]);
            EXPECT_EQ(from_array.d[k], from_callback.d[k]);
        }
    }
}

// A non-square image with an off-centre principal point: still projects to the patch centres.
TEST(Rays, NonSquareImageAndOffsetPrincipalPoint) {
    Camera cam = Camera::look_at({2.0, -1.0, 0.5}, {0, 0, 0}, {0, 0, 1}, 0.7, 96, 48);
    cam.K << 70.0, 0.0, 50.0, 0.0, 65.0, 21.0, 0.0, 0.0, 1.0;
    const RayBundle rays = camera_to_rays(cam, 6);
    EXPECT_EQ(rays.width, 96);
    EXPECT_EQ(rays.height, 48);
    for (int k = 0; k < rays.size(); ++k)
        EXPECT_LT((cam.project(cam.centre() + rays.v[k]) - rays.pixel(k)).norm(), 1e-9);
}

// [S*S, 7] rows of (v, m, d); from_flat reads it back (float rounding, 1e-6 relative).
TEST(Rays, FlatLayoutRoundTrip) {
    std::mt19937_64 rng(4);
    const Camera cam = random_camera(rng);
    const RayBundle rays =
        camera_to_rays(cam, kS, [](const Eigen::Vector3d& o, const Eigen::Vector3d& v) {
            return sphere_hit(o, v, Eigen::Vector3d::Zero(), 0.9);
        });
    const std::vector<float> flat = rays.to_flat();
    ASSERT_EQ(flat.size(), static_cast<std::size_t>(kS * kS * kRayDims));
    for (int k = 0; k < rays.size(); ++k)
        for (int i = 0; i < 3; ++i) {
            EXPECT_EQ(flat[k * 7 + i], static_cast<float>(rays.v[k](i)));
            EXPECT_EQ(flat[k * 7 + 3 + i], static_cast<float>(rays.m[k](i)));
            EXPECT_EQ(flat[k * 7 + 6], static_cast<float>(rays.d[k]));
        }
    const std::vector<float> mask = rays.mask_flat();
    for (int k = 0; k < rays.size(); ++k)
        EXPECT_EQ(mask[k], rays.mask[k] ? 1.0f : 0.0f);

    const RayBundle back = RayBundle::from_flat(flat.data(), flat.size(), kS, 64, 64, rays.mask);
    for (int k = 0; k < rays.size(); ++k) {
        EXPECT_LT((back.v[k] - rays.v[k]).norm(), 1e-6);
        EXPECT_LT((back.m[k] - rays.m[k]).norm(), 1e-6 * (1.0 + rays.m[k].norm()));
        EXPECT_NEAR(back.d[k], rays.d[k], 1e-6 * (1.0 + std::abs(rays.d[k])));
        EXPECT_EQ(back.mask[k], rays.mask[k]);
    }
    const RayBundle no_mask = RayBundle::from_flat(flat.data(), flat.size(), kS, 64, 64);
    for (int k = 0; k < rays.size(); ++k)
        EXPECT_EQ(no_mask.mask[k], 1);
    EXPECT_THROW(RayBundle::from_flat(flat.data(), flat.size() - 1, kS, 64, 64), InvalidArgument);
    EXPECT_THROW(RayBundle::from_flat(flat.data(), flat.size(), kS, 0, 64), InvalidArgument);
    EXPECT_THROW(RayBundle::from_flat(flat.data(), flat.size(), kS, 64, 64, {1, 0}),
                 InvalidArgument);
}

// canonicalize maps (s v, s m + a v) to the valid ray of the same line.
TEST(Rays, CanonicalizeRecoversTheSameLine) {
    std::mt19937_64 rng(5);
    const Camera cam = random_camera(rng);
    const RayBundle rays = camera_to_rays(cam, kS);
    RayBundle skewed = rays;
    for (int k = 0; k < rays.size(); ++k) {
        const double s = 0.3 + 0.05 * k, a = 0.2 - 0.01 * k;
        skewed.v[k] = s * rays.v[k];
        skewed.m[k] = s * rays.m[k] + a * rays.v[k];
    }
    canonicalize(skewed);
    for (int k = 0; k < rays.size(); ++k) {
        EXPECT_LT((skewed.v[k] - rays.v[k]).norm(), 1e-12);
        EXPECT_LT((skewed.m[k] - rays.m[k]).norm(), 1e-12);
    }
    RayBundle zero = rays;
    zero.v[3].setZero();
    EXPECT_THROW(canonicalize(zero), InvalidArgument);
    RayBundle nan = rays;
    nan.m[4].x() = std::numeric_limits<double>::quiet_NaN();
    EXPECT_THROW(canonicalize(nan), InvalidArgument);
}

TEST(Rays, BadInputThrows) {
    std::mt19937_64 rng(6);
    const Camera cam = random_camera(rng);
    EXPECT_THROW(camera_to_rays(cam, 0), InvalidArgument);
    EXPECT_THROW(camera_to_rays(cam, kS, std::vector<double>(kS * kS - 1, 1.0)), InvalidArgument);
    std::vector<double> behind(kS * kS, 2.0);
    behind[10] = -0.5;
    try {
        camera_to_rays(cam, kS, behind);
        ADD_FAILURE() << "a negative hit distance was accepted";
    } catch (const InvalidArgument& e) {
        EXPECT_NE(std::string(e.what()).find("ray 10"), std::string::npos) << e.what();
    }
    behind[10] = -std::numeric_limits<double>::infinity();
    EXPECT_THROW(camera_to_rays(cam, kS, behind), InvalidArgument);

    Camera bad = cam;
    bad.width = 0;
    EXPECT_THROW(camera_to_rays(bad, kS), InvalidArgument);
    bad = cam;
    bad.R(0, 0) += 0.01; // not a rotation
    EXPECT_THROW(camera_to_rays(bad, kS), InvalidArgument);
    bad = cam;
    bad.R = -cam.R; // det -1
    EXPECT_THROW(camera_to_rays(bad, kS), InvalidArgument);
    bad = cam;
    bad.K(0, 2) = std::numeric_limits<double>::quiet_NaN();
    EXPECT_THROW(camera_to_rays(bad, kS), InvalidArgument);
    bad = cam;
    bad.K.row(1).setZero();
    EXPECT_THROW(camera_to_rays(bad, kS), InvalidArgument);
    bad = cam;
    bad.t.y() = std::numeric_limits<double>::infinity();
    EXPECT_THROW(camera_to_rays(bad, kS), InvalidArgument);
}

} // namespace
} // namespace gcray::geom
