// Rays back to cameras: exact round trips on random cameras (homography and Procrustes), a
// general K, FocalOnly with a given off-centre principal point, RANSAC against outlier rays,
// errors that stay small and grow smoothly with ray noise, and degenerate input that must throw.
#include "model/geometry/rays_to_camera.hpp"

#include "geometry_fixtures.hpp"
#include "model/geometry/rays.hpp"
#include "model/geometry/rotation.hpp"
#include "runtime/error.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <string>
#include <utility>
#include <vector>

namespace gcray::geom {
namespace {

using testing::random_camera;

constexpr int kS = 8;

struct PoseError {
    double rotation_deg = 0.0, centre = 0.0, focal_rel = 0.0;
};

PoseError pose_error(const Camera& truth, const Camera& got) {
    PoseError e;
    e.rotation_deg = rotation_angle_deg(got.R, truth.R);
    e.centre = (got.centre() - truth.centre()).norm();
    e.focal_rel = std::max(std::abs(got.K(0, 0) / truth.K(0, 0) - 1.0),
                           std::abs(got.K(1, 1) / truth.K(1, 1) - 1.0));
    return e;
}

// Gaussian noise of size sigma on v and m, then v renormalised and m re-orthogonalised. The unit
// noise is passed in so different sigmas reuse one draw (errors then scale almost exactly).
RayBundle noisy(const RayBundle& rays, double sigma, const std::vector<Eigen::Vector3d>& noise) {
    RayBundle out = rays;
    for (int k = 0; k < rays.size(); ++k) {
        out.v[k] = (rays.v[k] + sigma * noise[2 * k]).normalized();
        out.m[k] = rays.m[k] + sigma * noise[2 * k + 1];
        out.m[k] -= out.m[k].dot(out.v[k]) * out.v[k];
    }
    return out;
}

std::vector<Eigen::Vector3d> unit_noise(std::mt19937_64& rng, int rays) {
    std::normal_distribution<double> gauss(0.0, 1.0);
    std::vector<Eigen::Vector3d> noise(2 * rays);
    for (Eigen::Vector3d& n : noise)
        n = Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
    return noise;
}

// Exact rays: well inside the required 0.01 degrees, 1e-4 and 0.1% (measured ~1e-12).
TEST(RaysToCamera, HomographyRoundTrip) {
    std::mt19937_64 rng(11);
    PoseError worst;
    for (int trial = 0; trial < 50; ++trial) {
        const Camera cam = random_camera(rng);
        const RaysToCameraResult got = rays_to_camera(camera_to_rays(cam, kS));
        const PoseError e = pose_error(cam, got.camera);
        worst.rotation_deg = std::max(worst.rotation_deg, e.rotation_deg);
        worst.centre = std::max(worst.centre, e.centre);
        worst.focal_rel = std::max(worst.focal_rel, e.focal_rel);
        EXPECT_TRUE(got.report.homography);
        EXPECT_EQ(got.report.rays, kS * kS);
        EXPECT_EQ(got.report.inliers, kS * kS);
        EXPECT_LT(got.report.direction_max_deg, 1e-6);
        EXPECT_LT(got.report.centre_max, 1e-9);
        EXPECT_TRUE(is_rotation(got.camera.R, 1e-12));
        // The rest of K: principal point at the centre, no skew, K(2, 2) = 1.
        EXPECT_LT((got.camera.K - cam.K).cwiseAbs().maxCoeff(), 1e-6 * cam.K(0, 0));
        EXPECT_LT((got.camera.t - cam.t).norm(), 1e-9);
        EXPECT_EQ(got.camera.width, 64);
        EXPECT_EQ(got.camera.height, 64);
    }
    std::printf("homography round trip, worst of 50: rotation %.3g deg, centre %.3g, focal %.3g\n",
                worst.rotation_deg, worst.centre, worst.focal_rel);
    EXPECT_LT(worst.rotation_deg, 1e-6);
    EXPECT_LT(worst.centre, 1e-9);
    EXPECT_LT(worst.focal_rel, 1e-9);
}

TEST(RaysToCamera, ProcrustesRoundTrip) {
    std::mt19937_64 rng(12);
    PoseError worst;
    for (int trial = 0; trial < 50; ++trial) {
        const Camera cam = random_camera(rng);
        RaysToCameraOptions options;
        options.known_K = cam.K;
        const RaysToCameraResult got = rays_to_camera(camera_to_rays(cam, kS), options);
        const PoseError e = pose_error(cam, got.camera);
        worst.rotation_deg = std::max(worst.rotation_deg, e.rotation_deg);
        worst.centre = std::max(worst.centre, e.centre);
        EXPECT_FALSE(got.report.homography);
        EXPECT_EQ(got.camera.K, cam.K);
        EXPECT_TRUE(is_rotation(got.camera.R, 1e-12));
        EXPECT_LT(got.report.direction_max_deg, 1e-6);
    }
    std::printf("Procrustes round trip, worst of 50: rotation %.3g deg, centre %.3g\n",
                worst.rotation_deg, worst.centre);
    EXPECT_LT(worst.rotation_deg, 1e-6);
    EXPECT_LT(worst.centre, 1e-9);
}

// fx != fy, an off-centre principal point and a non-square image: the full K comes back. A skew
// is recovered too: the homography has 8 degrees of freedom, exactly R (3) and K (5).
TEST(RaysToCamera, GeneralIntrinsics) {
    Camera cam =
        Camera::look_at({0.3, -2.4, 1.1}, {0.05, 0.0, -0.02}, {0.2, 0.1, 1.0}, 0.7, 80, 48);
    cam.K << 71.0, 0.8, 43.5, 0.0, 66.0, 21.0, 0.0, 0.0, 1.0;
    const RaysToCameraResult got = rays_to_camera(camera_to_rays(cam, 10));
    EXPECT_LT((got.camera.K - cam.K).cwiseAbs().maxCoeff(), 1e-8);
    EXPECT_LT(rotation_angle_deg(got.camera.R, cam.R), 1e-8);
    EXPECT_LT((got.camera.centre() - cam.centre()).norm(), 1e-9);
}

// A camera looking along world +-x or +-y: directions in the world frame have z ~ 0, which a
// homography on world directions (dehomogenised by z) would not survive.
TEST(RaysToCamera, CamerasLookingSideways) {
    const Eigen::Vector3d eyes[] = {{2.5, 0, 0}, {-2.5, 0, 0}, {0, 2.5, 0}, {0, 0, 2.5}};
    const Eigen::Vector3d ups[] = {{0, 0, 1}, {0, 0, 1}, {0, 0, 1}, {0, 1, 0}};
    for (int i = 0; i < 4; ++i) {
        const Camera cam = Camera::look_at(eyes[i], {0, 0, 0}, ups[i], 0.7, 64, 64);
        const PoseError e = pose_error(cam, rays_to_camera(camera_to_rays(cam, kS)).camera);
        EXPECT_LT(e.rotation_deg, 1e-6) << "camera " << i;
        EXPECT_LT(e.centre, 1e-9) << "camera " << i;
        EXPECT_LT(e.focal_rel, 1e-9) << "camera " << i;
    }
}

// 6 of 64 rays replaced by random lines: RANSAC drops them from the homography and the centre.
TEST(RaysToCamera, RansacRejectsOutlierRays) {
    std::mt19937_64 rng(13);
    for (int trial = 0; trial < 10; ++trial) {
        const Camera cam = random_camera(rng);
        RayBundle rays = camera_to_rays(cam, kS);
        for (int j = 0; j < 6; ++j) {
            const int k = (7 * j + 3 * trial + 5) % rays.size();
            rays.v[k] = testing::random_unit(rng);
            rays.m[k] = (testing::random_unit(rng) * 2.0).cross(rays.v[k]);
        }
        const RaysToCameraResult got = rays_to_camera(rays);
        const PoseError e = pose_error(cam, got.camera);
        EXPECT_EQ(got.report.inliers, rays.size() - 6);
        EXPECT_LT(e.rotation_deg, 1e-6);
        EXPECT_LT(e.centre, 1e-9);
        EXPECT_LT(e.focal_rel, 1e-9);
        EXPECT_GT(got.report.direction_max_deg, 1.0); // the outliers are reported, not hidden
    }
}

// The same outliers on top of sigma = 0.01 noise: the re-classified inlier set keeps nearly all
// good rays and drops the bad ones; errors stay at the noise level of the clean case.
TEST(RaysToCamera, RansacWithNoiseAndOutliers) {
    std::mt19937_64 rng(16);
    for (int trial = 0; trial < 10; ++trial) {
        const Camera cam = random_camera(rng);
        RayBundle rays = noisy(camera_to_rays(cam, kS), 0.01, unit_noise(rng, kS * kS));
        for (int j = 0; j < 6; ++j) {
            const int k = (7 * j + 3 * trial + 5) % rays.size();
            rays.v[k] = testing::random_unit(rng);
            rays.m[k] = (testing::random_unit(rng) * 2.0).cross(rays.v[k]);
        }
        RaysToCameraOptions options;
        options.intrinsics = IntrinsicsModel::FocalOnly;
        const RaysToCameraResult got = rays_to_camera(rays, options);
        const PoseError e = pose_error(cam, got.camera);
        EXPECT_GE(got.report.inliers, rays.size() - 8);
        EXPECT_LE(got.report.inliers, rays.size() - 6);
        EXPECT_LT(e.rotation_deg, 1.0);
        EXPECT_LT(e.centre, 0.05);
        EXPECT_LT(e.focal_rel, 0.02);
    }
}

// The focal-only prior (principal point at the centre, square pixels) on exact rays.
TEST(RaysToCamera, FocalOnlyRoundTrip) {
    std::mt19937_64 rng(15);
    for (int trial = 0; trial < 20; ++trial) {
        const Camera cam = random_camera(rng);
        RaysToCameraOptions options;
        options.intrinsics = IntrinsicsModel::FocalOnly;
        const RaysToCameraResult got = rays_to_camera(camera_to_rays(cam, kS), options);
        const PoseError e = pose_error(cam, got.camera);
        EXPECT_LT(e.rotation_deg, 1e-6);
        EXPECT_LT(e.centre, 1e-9);
        EXPECT_LT(e.focal_rel, 1e-9);
        EXPECT_EQ(got.camera.K(0, 1), 0.0);
        EXPECT_EQ(got.camera.K(0, 0), got.camera.K(1, 1));
        EXPECT_EQ(got.camera.K(0, 2), 32.0);
    }
}

// The camera of a crop (model/data's crop): the principal point moved off the image centre by up
// to 16 pixels each way, as a crop box not centred on the original principal point does.
Camera off_centre(Camera cam, std::mt19937_64& rng) {
    std::uniform_real_distribution<double> shift(-16.0, 16.0);
    cam.K(0, 2) += shift(rng);
    cam.K(1, 2) += shift(rng);
    return cam;
}

// FocalOnly with the principal point given: exact on exact rays, where assuming the centre is not.
TEST(RaysToCamera, FocalOnlyGivenPrincipalPointRoundTrip) {
    std::mt19937_64 rng(18);
    double worst_centred_assumption = 0.0;
    for (int trial = 0; trial < 20; ++trial) {
        const Camera cam = off_centre(random_camera(rng), rng);
        const RayBundle rays = camera_to_rays(cam, kS);
        RaysToCameraOptions options;
        options.intrinsics = IntrinsicsModel::FocalOnly;
        options.principal_point = Eigen::Vector2d(cam.K(0, 2), cam.K(1, 2));
        const RaysToCameraResult got = rays_to_camera(rays, options);
        const PoseError e = pose_error(cam, got.camera);
        EXPECT_LT(e.rotation_deg, 1e-6);
        EXPECT_LT(e.centre, 1e-9);
        EXPECT_LT(e.focal_rel, 1e-9);
        EXPECT_LT(got.report.direction_max_deg, 1e-6);
        EXPECT_EQ(got.camera.K(0, 2), cam.K(0, 2));
        EXPECT_EQ(got.camera.K(1, 2), cam.K(1, 2));
        EXPECT_EQ(got.camera.K(0, 1), 0.0);
        EXPECT_EQ(got.camera.K(0, 0), got.camera.K(1, 1));
        options.principal_point.reset();
        worst_centred_assumption =
            std::max(worst_centred_assumption,
                     pose_error(cam, rays_to_camera(rays, options).camera).rotation_deg);
    }
    // Without it the centre is assumed and R tilts by up to ~atan(16 / f) ~ 10 degrees.
    std::printf("off-centre principal point assumed at the centre: worst rotation %.3g deg\n",
                worst_centred_assumption);
    EXPECT_GT(worst_centred_assumption, 1.0);
}

// Noise costs FocalOnly with a given principal point what it costs FocalOnly on centred cameras:
// the same 20 cameras and unit noise draws at sigma = 0.01, the principal point moved for the
// first. The full-K homography on the moved cameras is the comparison that loses.
TEST(RaysToCamera, FocalOnlyGivenPrincipalPointNoise) {
    constexpr int kCameras = 20;
    constexpr double kSigma = 0.01;
    std::mt19937_64 rng(19);
    PoseError centred, given, full;
    for (int i = 0; i < kCameras; ++i) {
        const Camera cam = random_camera(rng);
        const Camera moved = off_centre(cam, rng);
        const std::vector<Eigen::Vector3d> noise = unit_noise(rng, kS * kS);
        RaysToCameraOptions options;
        options.intrinsics = IntrinsicsModel::FocalOnly;
        const PoseError a = pose_error(
            cam, rays_to_camera(noisy(camera_to_rays(cam, kS), kSigma, noise), options).camera);
        const RayBundle moved_rays = noisy(camera_to_rays(moved, kS), kSigma, noise);
        options.principal_point = Eigen::Vector2d(moved.K(0, 2), moved.K(1, 2));
        const PoseError b = pose_error(moved, rays_to_camera(moved_rays, options).camera);
        const PoseError c = pose_error(moved, rays_to_camera(moved_rays).camera);
        for (auto [sum, e] :
             {std::pair<PoseError*, PoseError>{&centred, a}, {&given, b}, {&full, c}}) {
            sum->rotation_deg += e.rotation_deg / kCameras;
            sum->centre += e.centre / kCameras;
            sum->focal_rel += e.focal_rel / kCameras;
        }
    }
    std::printf("sigma %.2f, mean rotation / centre / focal: focal only centred %.4f deg %.5f "
                "%.4f%% | given pp %.4f deg %.5f %.4f%% | full K %.4f deg %.5f %.4f%%\n",
                kSigma, centred.rotation_deg, centred.centre, 100 * centred.focal_rel,
                given.rotation_deg, given.centre, 100 * given.focal_rel, full.rotation_deg,
                full.centre, 100 * full.focal_rel);
    EXPECT_LT(given.rotation_deg, 1.5 * centred.rotation_deg);
    EXPECT_LT(given.centre, 1.5 * centred.centre);
    EXPECT_LT(given.focal_rel, 1.5 * centred.focal_rel + 1e-4);
    EXPECT_LT(given.rotation_deg, full.rotation_deg);
}

// sigma in {0.001, 0.003, 0.01, 0.03} on the same 20 cameras and unit noise draws, for the full-K
// homography, the focal-only prior and Procrustes with the true K. Required: small errors at
// sigma = 0.001 and 0.01 (bounds below, 2-2.5x the measured means), and growth with sigma that
// is monotone and smooth: the mean error per unit sigma stays within a factor of 1.5 of its
// value at sigma = 0.001 (measured: within 1.35x), i.e. the fit is close to linear in the noise.
TEST(RaysToCamera, NoiseGrowsSmoothly) {
    const double sigmas[] = {0.001, 0.003, 0.01, 0.03};
    constexpr int kSigmas = 4, kCameras = 20, kPaths = 3;
    const char* names[kPaths] = {"full K", "focal only", "known K"};
    std::mt19937_64 rng(14);
    std::vector<Camera> cams;
    std::vector<std::vector<Eigen::Vector3d>> noise;
    for (int i = 0; i < kCameras; ++i) {
        cams.push_back(random_camera(rng));
        noise.push_back(unit_noise(rng, kS * kS));
    }
    PoseError mean[kPaths][kSigmas], worst[kPaths][kSigmas];
    for (int s = 0; s < kSigmas; ++s)
        for (int i = 0; i < kCameras; ++i)
            for (int path = 0; path < kPaths; ++path) {
                RaysToCameraOptions options;
                if (path == 1)
                    options.intrinsics = IntrinsicsModel::FocalOnly;
                if (path == 2)
                    options.known_K = cams[i].K;
                const RayBundle rays = noisy(camera_to_rays(cams[i], kS), sigmas[s], noise[i]);
                const PoseError e = pose_error(cams[i], rays_to_camera(rays, options).camera);
                PoseError& m = mean[path][s];
                PoseError& w = worst[path][s];
                m.rotation_deg += e.rotation_deg / kCameras;
                m.centre += e.centre / kCameras;
                m.focal_rel += e.focal_rel / kCameras;
                w.rotation_deg = std::max(w.rotation_deg, e.rotation_deg);
                w.centre = std::max(w.centre, e.centre);
                w.focal_rel = std::max(w.focal_rel, e.focal_rel);
            }
    for (int path = 0; path < kPaths; ++path)
        for (int s = 0; s < kSigmas; ++s)
            std::printf("%-10s sigma %.3f: mean rotation %.4f deg, centre %.5f, focal %.4f%% | "
                        "worst %.4f deg, %.5f, %.4f%%\n",
                        names[path], sigmas[s], mean[path][s].rotation_deg, mean[path][s].centre,
                        100 * mean[path][s].focal_rel, worst[path][s].rotation_deg,
                        worst[path][s].centre, 100 * worst[path][s].focal_rel);

    // Small: [path] bounds on the mean at sigma = 0.001 and at 0.01.
    const double rotation_001[kPaths] = {0.5, 0.05, 0.05}, rotation_01[kPaths] = {5.0, 0.5, 0.5};
    const double focal_001[kPaths] = {0.0015, 0.001, 0.0}, focal_01[kPaths] = {0.015, 0.01, 0.0};
    for (int path = 0; path < kPaths; ++path) {
        SCOPED_TRACE(names[path]);
        EXPECT_LT(mean[path][0].rotation_deg, rotation_001[path]);
        EXPECT_LT(mean[path][2].rotation_deg, rotation_01[path]);
        EXPECT_LT(mean[path][0].centre, 0.003);
        EXPECT_LT(mean[path][2].centre, 0.03);
        EXPECT_LE(mean[path][0].focal_rel, focal_001[path]);
        EXPECT_LE(mean[path][2].focal_rel, focal_01[path]);
        for (int s = 1; s < kSigmas; ++s) {
            const double limit = 1.5;
            const auto check = [&](double at_s, double at_0, const char* what) {
                EXPECT_GT(at_s, at_0 * sigmas[s] / sigmas[0] / limit) << what << " sigma " << s;
                EXPECT_LT(at_s, at_0 * sigmas[s] / sigmas[0] * limit) << what << " sigma " << s;
            };
            EXPECT_GT(mean[path][s].rotation_deg, mean[path][s - 1].rotation_deg);
            EXPECT_GT(mean[path][s].centre, mean[path][s - 1].centre);
            check(mean[path][s].rotation_deg, mean[path][0].rotation_deg, "rotation");
            check(mean[path][s].centre, mean[path][0].centre, "centre");
            if (path < 2) {
                EXPECT_GT(mean[path][s].focal_rel, mean[path][s - 1].focal_rel);
                check(mean[path][s].focal_rel, mean[path][0].focal_rel, "focal");
            }
        }
    }
}

// Throws InvalidArgument whose message contains `needle`.
void expect_invalid(const RayBundle& rays, const std::string& needle,
                    const RaysToCameraOptions& options = {}) {
    try {
        const RaysToCameraResult got = rays_to_camera(rays, options);
        ADD_FAILURE() << "accepted; returned R =\n" << got.camera.R;
    } catch (const InvalidArgument& e) {
        EXPECT_NE(std::string(e.what()).find(needle), std::string::npos)
            << "message: " << e.what() << "\nexpected to contain: " << needle;
    }
}

TEST(RaysToCamera, DegenerateInputThrows) {
    std::mt19937_64 rng(17);
    const Camera cam = random_camera(rng);
    const RayBundle good = camera_to_rays(cam, kS);
    const double nan = std::numeric_limits<double>::quiet_NaN();

    RayBundle parallel = good; // distinct parallel lines: no point is nearest to all
    for (int k = 0; k < parallel.size(); ++k) {
        parallel.v[k] = good.v[0];
        parallel.m[k] = (cam.centre() + 0.1 * testing::random_unit(rng)).cross(good.v[0]);
    }
    expect_invalid(parallel, "parallel");
    RaysToCameraOptions known;
    known.known_K = cam.K;
    expect_invalid(parallel, "parallel", known);

    RayBundle bad = good;
    bad.v[17].y() = nan;
    expect_invalid(bad, "ray 17");
    bad = good;
    bad.m[3].z() = std::numeric_limits<double>::infinity();
    expect_invalid(bad, "ray 3");
    bad = good;
    bad.v[40].setZero();
    expect_invalid(bad, "zero-length");
    expect_invalid(bad, "zero-length", known);

    expect_invalid(camera_to_rays(cam, 1), "at least 4"); // S = 1: one ray
    bad = good;
    bad.v.pop_back();
    expect_invalid(bad, "needs 64 rays");
    bad = good;
    bad.width = 0;
    expect_invalid(bad, "positive");

    // A mirror image of a camera's rays (x -> -x): no rotation maps the pixel grid onto them.
    RayBundle mirror = good;
    const Eigen::Vector3d c(-cam.centre().x(), cam.centre().y(), cam.centre().z());
    for (int k = 0; k < mirror.size(); ++k) {
        mirror.v[k].x() = -mirror.v[k].x();
        mirror.m[k] = c.cross(mirror.v[k]);
    }
    expect_invalid(mirror, "mirror");

    RaysToCameraOptions singular;
    singular.known_K = Eigen::Matrix3d::Zero();
    expect_invalid(good, "known K", singular);
    RaysToCameraOptions not_finite;
    not_finite.known_K = cam.K;
    (*not_finite.known_K)(0, 0) = nan;
    expect_invalid(good, "known K", not_finite);

    RaysToCameraOptions pp_full; // the full homography estimates the principal point itself
    pp_full.principal_point = Eigen::Vector2d(30.0, 33.0);
    expect_invalid(good, "only used by FocalOnly", pp_full);
    RaysToCameraOptions pp_known = known;
    pp_known.intrinsics = IntrinsicsModel::FocalOnly;
    pp_known.principal_point = Eigen::Vector2d(30.0, 33.0);
    expect_invalid(good, "only used by FocalOnly", pp_known);
    RaysToCameraOptions pp_nan;
    pp_nan.intrinsics = IntrinsicsModel::FocalOnly;
    pp_nan.principal_point = Eigen::Vector2d(nan, 33.0);
    expect_invalid(good, "principal point is not finite", pp_nan);
}

} // namespace
} // namespace gcray::geom
