// The normalised frame of DESIGN.md section 4: camera 0 becomes R = I, t = (0, 0, 1) exactly;
// relative poses, projections and ray geometry survive; rays moved into the frame equal rays
// recomputed from the moved cameras; the similarity's algebra; bad input.
#include "model/geometry/normalize.hpp"

#include "geometry_fixtures.hpp"
#include "model/geometry/rays.hpp"
#include "model/geometry/rotation.hpp"
#include "runtime/error.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

namespace gcray::geom {
namespace {

using testing::random_camera;
using testing::random_unit;
using testing::sphere_hit;

std::vector<Camera> random_rig(std::mt19937_64& rng, int n, double jitter = 0.05) {
    std::vector<Camera> cams;
    for (int i = 0; i < n; ++i)
        cams.push_back(random_camera(rng, 64, jitter));
    return cams;
}

SimilarityTransform random_similarity(std::mt19937_64& rng) {
    std::uniform_real_distribution<double> scale(0.3, 3.0);
    SimilarityTransform T;
    T.scale = scale(rng);
    T.rotation = random_rotation(rng);
    T.translation = random_unit(rng) * 1.7;
    return T;
}

TEST(Normalize, FirstCameraIsCanonical) {
    std::mt19937_64 rng(21);
    for (int n = 2; n <= 8; ++n)
        for (int trial = 0; trial < 5; ++trial) {
            const std::vector<Camera> cams = random_rig(rng, n);
            const NormalizedCameras out = normalize_cameras(cams);
            ASSERT_EQ(out.cameras.size(), cams.size());
            const Camera& first = out.cameras[0];
            EXPECT_LT((first.R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-12);
            EXPECT_LT((first.t - Eigen::Vector3d(0, 0, 1)).cwiseAbs().maxCoeff(), 1e-12);
            EXPECT_NEAR(first.centre().norm(), 1.0, 1e-12);
            // The origin is the point of camera 0's axis (now the z axis) nearest the scene
            // centre, so the centre lands in the plane z = 0, off the origin by about the
            // cameras' aim jitter (0.05 at distance 2-3).
            const Eigen::Vector3d centre = scene_centre(out.cameras).point;
            EXPECT_LT(std::abs(centre.z()), 1e-12);
            EXPECT_LT(centre.head<2>().norm(), 0.15);
        }
}

// Cameras that all look exactly at one point: that point is the scene centre and becomes the
// origin; with the explicit-centre option too.
TEST(Normalize, SceneCentreOfConvergingCameras) {
    std::mt19937_64 rng(22);
    const Eigen::Vector3d target(0.3, -0.1, 0.2);
    std::vector<Camera> cams;
    for (int i = 0; i < 6; ++i) {
        const Eigen::Vector3d eye = target + random_unit(rng) * 2.5;
        Eigen::Vector3d up = random_unit(rng);
        cams.push_back(Camera::look_at(eye, target, up, 0.7, 64, 64));
    }
    const NearestPoint centre = scene_centre(cams);
    EXPECT_LT((centre.point - target).norm(), 1e-12);
    EXPECT_LT(centre.max_distance, 1e-12);
    for (const bool on_axis : {true, false}) {
        NormalizeOptions options;
        options.origin_on_first_axis = on_axis;
        const SimilarityTransform T = normalizing_transform(cams, options);
        EXPECT_LT(T.apply(target).norm(), 1e-12);
        EXPECT_NEAR(T.scale, 1.0 / 2.5, 1e-12);
        options.centre = target;
        EXPECT_LT(normalizing_transform(cams, options).apply(target).norm(), 1e-12);
    }
}

// An explicit centre off camera 0's axis: by default the origin is its nearest point on the
// axis (t_0 exact); without that projection the centre itself is the origin, |c_0| = 1.
TEST(Normalize, ExplicitCentreOffTheFirstAxis) {
    std::mt19937_64 rng(23);
    const std::vector<Camera> cams = random_rig(rng, 3, 0.2);
    NormalizeOptions options;
    options.centre = Eigen::Vector3d(0.1, 0.05, -0.08);
    const NormalizedCameras on_axis = normalize_cameras(cams, options);
    EXPECT_LT((on_axis.cameras[0].t - Eigen::Vector3d(0, 0, 1)).norm(), 1e-12);
    const Eigen::Vector3d moved = on_axis.transform.apply(*options.centre);
    EXPECT_GT(moved.head<2>().norm(), 1e-3); // the centre is not the origin here
    options.origin_on_first_axis = false;
    const NormalizedCameras at_centre = normalize_cameras(cams, options);
    EXPECT_LT(at_centre.transform.apply(*options.centre).norm(), 1e-12);
    EXPECT_LT((at_centre.cameras[0].R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_NEAR(at_centre.cameras[0].t.norm(), 1.0, 1e-12);
    EXPECT_GT(at_centre.cameras[0].t.z(), 0.9);
}

// Relative rotations R_i R_j^T are unchanged, every point projects to the same pixel in every
// camera after it moves with them (1e-9 px), and camera depths scale by the similarity's scale.
TEST(Normalize, ProjectionsAndRelativePosesPreserved) {
    std::mt19937_64 rng(24);
    for (int trial = 0; trial < 10; ++trial) {
        const std::vector<Camera> cams = random_rig(rng, 5);
        const NormalizedCameras out = normalize_cameras(cams);
        const SimilarityTransform& T = out.transform;
        for (std::size_t i = 0; i < cams.size(); ++i) {
            EXPECT_TRUE(is_rotation(out.cameras[i].R, 1e-12));
            EXPECT_EQ(out.cameras[i].K, cams[i].K);
            EXPECT_LT((out.cameras[i].centre() - T.apply(cams[i].centre())).norm(), 1e-12);
            for (std::size_t j = 0; j < cams.size(); ++j)
                EXPECT_LT(rotation_angle(out.cameras[i].R * out.cameras[j].R.transpose(),
                                         cams[i].R * cams[j].R.transpose()),
                          1e-12);
        }
        for (int p = 0; p < 20; ++p) {
            const Eigen::Vector3d x = random_unit(rng) * 0.9;
            const Eigen::Vector3d y = T.apply(x);
            for (std::size_t i = 0; i < cams.size(); ++i) {
                EXPECT_LT((cams[i].project(x) - out.cameras[i].project(y)).norm(), 1e-9);
                EXPECT_NEAR(out.cameras[i].depth(y), T.scale * cams[i].depth(x), 1e-12);
            }
        }
    }
}

// Rays moved by transform_rays equal the rays of the moved cameras against the moved sphere
// (hit distances scale by s): v, m, d to 1e-12, masks equal, endpoints on the moved sphere.
TEST(Normalize, RaysThroughTheFrameMatchRecomputedRays) {
    std::mt19937_64 rng(25);
    const Eigen::Vector3d centre(0.1, 0.0, -0.15);
    const double radius = 0.75;
    for (int trial = 0; trial < 10; ++trial) {
        const std::vector<Camera> cams = random_rig(rng, 4);
        const SimilarityTransform T =
            trial % 2 ? normalizing_transform(cams) : random_similarity(rng);
        const Eigen::Vector3d moved_centre = T.apply(centre);
        for (const Camera& cam : cams) {
            const RayBundle rays =
                camera_to_rays(cam, 8, [&](const Eigen::Vector3d& o, const Eigen::Vector3d& v) {
                    return sphere_hit(o, v, centre, radius);
                });
            const RayBundle moved = transform_rays(rays, T);
            const RayBundle recomputed =
                camera_to_rays(transform_camera(cam, T), 8,
                               [&](const Eigen::Vector3d& o, const Eigen::Vector3d& v) {
                                   return sphere_hit(o, v, moved_centre, T.scale * radius);
                               });
            const RayValidity ok = ray_validity(moved);
            EXPECT_LT(ok.max_unit_error, 1e-12);
            EXPECT_LT(ok.max_orthogonality_error, 1e-12);
            for (int k = 0; k < rays.size(); ++k) {
                ASSERT_EQ(moved.mask[k], recomputed.mask[k]) << "ray " << k;
                EXPECT_LT((moved.v[k] - recomputed.v[k]).norm(), 1e-12);
                EXPECT_LT((moved.m[k] - recomputed.m[k]).norm(), 1e-12);
                EXPECT_NEAR(moved.d[k], recomputed.d[k], 1e-12);
                if (moved.mask[k]) {
                    EXPECT_NEAR((moved.endpoint(k) - moved_centre).norm(), T.scale * radius, 1e-9);
                    EXPECT_LT((moved.endpoint(k) - T.apply(rays.endpoint(k))).norm(), 1e-12);
                } else {
                    EXPECT_EQ(moved.d[k], 0.0);
                }
            }
        }
    }
}

TEST(Normalize, SimilarityAlgebra) {
    std::mt19937_64 rng(26);
    const SimilarityTransform A = random_similarity(rng), B = random_similarity(rng);
    const SimilarityTransform AB = A * B, A_inv = A.inverse();
    for (int p = 0; p < 10; ++p) {
        const Eigen::Vector3d x = random_unit(rng) * 2.0;
        EXPECT_LT((AB.apply(x) - A.apply(B.apply(x))).norm(), 1e-12);
        EXPECT_LT((A_inv.apply(A.apply(x)) - x).norm(), 1e-12);
        const Eigen::Vector4d h = A.matrix() * x.homogeneous();
        EXPECT_LT((h.head<3>() - A.apply(x)).norm(), 1e-12);
        EXPECT_EQ(h.w(), 1.0);
    }
    // Cameras, points and meshes moved forwards and back are unchanged.
    const Camera cam = random_camera(rng);
    const Camera back = transform_camera(transform_camera(cam, A), A_inv);
    EXPECT_LT((back.R - cam.R).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LT((back.t - cam.t).cwiseAbs().maxCoeff(), 1e-12);
    TriangleMesh mesh;
    mesh.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
    mesh.faces = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
    const TriangleMesh moved = transform_mesh(mesh, A);
    EXPECT_EQ(moved.faces, mesh.faces);
    for (std::size_t i = 0; i < mesh.vertices.size(); ++i)
        EXPECT_LT((moved.vertices[i] - A.apply(mesh.vertices[i])).norm(), 1e-15);
    // Winding kept: the outward normal of face 3 still points away from vertex 0.
    const auto& v = moved.vertices;
    const Eigen::Vector3d n = (v[2] - v[1]).cross(v[3] - v[1]);
    EXPECT_GT(n.dot(v[1] - v[0]), 0.0);
}

TEST(Normalize, BadInputThrows) {
    std::mt19937_64 rng(27);
    EXPECT_THROW(normalize_cameras({}), InvalidArgument);
    const std::vector<Camera> one = random_rig(rng, 1);
    EXPECT_THROW(normalize_cameras(one), InvalidArgument); // one axis fixes no centre
    NormalizeOptions options;
    options.centre = Eigen::Vector3d::Zero();
    EXPECT_NO_THROW(normalize_cameras(one, options));

    // Parallel optical axes: same orientation, shifted sideways.
    Camera a = Camera::look_at({0, -3, 0}, {0, 0, 0}, {0, 0, 1}, 0.7, 64, 64);
    Camera b = Camera::look_at({1, -3, 0}, {1, 0, 0}, {0, 0, 1}, 0.7, 64, 64);
    try {
        normalize_cameras({a, b});
        ADD_FAILURE() << "parallel optical axes were accepted";
    } catch (const InvalidArgument& e) {
        EXPECT_NE(std::string(e.what()).find("parallel"), std::string::npos) << e.what();
    }
    // A centre behind camera 0.
    options.centre = a.centre() - 2.0 * a.R.row(2).transpose();
    EXPECT_THROW(normalize_cameras({a, b}, options), InvalidArgument);
    options.centre = Eigen::Vector3d(std::numeric_limits<double>::quiet_NaN(), 0, 0);
    EXPECT_THROW(normalize_cameras({a, b}, options), InvalidArgument);
    options.centre = a.centre(); // at camera 0: no scale
    EXPECT_THROW(normalize_cameras({a, b}, options), InvalidArgument);
    Camera broken = a;
    broken.R *= 1.1;
    options.centre = Eigen::Vector3d::Zero();
    EXPECT_THROW(normalize_cameras({a, broken}, options), InvalidArgument);
    RayBundle rays = camera_to_rays(a, 8);
    rays.d.pop_back();
    EXPECT_THROW(transform_rays(rays, SimilarityTransform{}), InvalidArgument);
}

} // namespace
} // namespace gcray::geom
