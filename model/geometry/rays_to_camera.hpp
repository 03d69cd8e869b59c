// Neural bundle rays back to a camera (DESIGN.md section 1): the centre is the least-squares point
// nearest all rays; rotation and intrinsics come from a RANSAC homography (OpenCV) between the
// patch-centre pixels of an identity camera (K = I) and the ray directions, split by QR into
// R^T and K^-1; with known intrinsics, Procrustes (Kabsch) gives R instead. t = -R c.
#pragma once

#include "model/geometry/camera.hpp"
#include "model/geometry/rays.hpp"

#include <Eigen/Core>

#include <optional>

namespace gcray::geom {

// What the homography path estimates of K.
enum class IntrinsicsModel {
    // All 5 entries (fx, fy, skew, cx, cy): the homography's QR split as it is. Over a narrow
    // field of view a principal-point shift and a tilt of R look alike, so noise in the rays
    // moves R much more than with the prior below (about 10x at fov 30-50 degrees).
    Full,
    // Principal point known (RaysToCameraOptions::principal_point; by default the image centre,
    // as Camera::look_at and our renders), square pixels, no skew: only f, found by minimising
    // the Procrustes residual over f from the homography's estimate. Noise then costs about as
    // much rotation as with a known K.
    FocalOnly,
};

struct RaysToCameraOptions {
    // Known pixel intrinsics: R by Procrustes, K returned as given. Without: R and K from the
    // homography (K upper triangular with positive diagonal, K(2, 2) = 1).
    std::optional<Eigen::Matrix3d> known_K;
    IntrinsicsModel intrinsics = IntrinsicsModel::Full;
    // FocalOnly's principal point in pixels; nullopt = the image centre (width / 2, height / 2).
    // A crop of an image moves it off the centre (model/data's crop: K' = diag(s, s, 1) T K), and
    // assuming the centre then tilts R by about atan(offset / f). Only FocalOnly without a known
    // K uses it; giving it with the other paths is an error rather than silently ignored.
    std::optional<Eigen::Vector2d> principal_point;
    // RANSAC inlier threshold on the plane z = 1 of a frame whose z axis is the rays' mean
    // direction: about the angular error in radians near the image centre.
    double ransac_threshold = 0.05;
    int ransac_max_iters = 2000;
    double ransac_confidence = 0.995;
    // Levenberg-Marquardt steps in double precision on the RANSAC inliers (OpenCV fits from
    // float copies of the points, which limits exact round trips to ~1e-7).
    int refine_iterations = 20;
};

struct RaysToCameraReport {
    int rays = 0;            // rays in the bundle
    int inliers = 0;         // homography inliers (all rays for Procrustes); the centre uses these
    bool homography = false; // false: Procrustes with the known K
    double centre_rms = 0.0; // RMS distance of the inlier rays from the recovered centre
    double centre_max = 0.0;
    double centre_condition = 0.0;  // smallest / largest eigenvalue of the centre's normal matrix
    double direction_rms_deg = 0.0; // angle between each ray and the recovered camera's ray at
    double direction_max_deg = 0.0; // its patch centre, over all rays
};

struct RaysToCameraResult {
    Camera camera;
    RaysToCameraReport report;
};

// The camera of one image's rays; d and mask are not used. Directions need not be unit and
// moments need not be orthogonal (model output): both are canonicalised first. Throws
// InvalidArgument for fewer than 4 rays, non-finite values, zero-length directions, (nearly)
// parallel rays, rays spread over more than a hemisphere, mirror-imaged rays (no rotation maps
// the pixel grid onto them), too few homography inliers, a non-finite or singular known K, or a
// principal point that is not finite or given to a path other than FocalOnly.
RaysToCameraResult rays_to_camera(const RayBundle& rays, const RaysToCameraOptions& options = {});

} // namespace gcray::geom
