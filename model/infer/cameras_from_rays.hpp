// The model's output rays back to cameras (DESIGN.md section 1, "Rays -> camera"): one camera per
// view of one scene's [N S^2, 7] rays, each through geom::rays_to_camera. A view whose rays make
// no camera is reported (nullopt and the reason) instead of failing the scene, since one bad view
// of a sampled scene must not cost the others their scores.
#pragma once

#include "model/geometry/camera.hpp"
#include "model/geometry/rays_to_camera.hpp"

#include <Eigen/Core>

#include <optional>
#include <string>
#include <vector>

namespace gcray::infer {

// geom::RaysToCameraOptions with IntrinsicsModel::FocalOnly, the rest at their defaults.
inline geom::RaysToCameraOptions focal_only_options() {
    geom::RaysToCameraOptions o;
    o.intrinsics = geom::IntrinsicsModel::FocalOnly;
    return o;
}

struct CameraFromRaysOptions {
    // The intrinsics model and RANSAC settings shared by every view. The default is FocalOnly:
    // the model sees crops with square pixels, and the full homography trades rotation accuracy
    // for a principal point it can barely see (rays_to_camera.hpp).
    geom::RaysToCameraOptions rays = focal_only_options();
    // FocalOnly: per view, the principal point in pixels of the model's image (a crop's is known
    // from its box; model/infer/model_pose_source.hpp). Empty: rays.principal_point (by default
    // the image centre) for every view.
    std::vector<Eigen::Vector2d> principal_points;
    // Known intrinsics per view (Procrustes instead of the homography). Empty: estimated.
    std::vector<Eigen::Matrix3d> known_K;
};

struct CamerasFromRays {
    std::vector<std::optional<geom::Camera>> cameras; // [N], image_size x image_size each
    std::vector<std::string> reasons;                 // [N], why a camera is missing ("" if not)
    std::vector<geom::RaysToCameraReport> reports;    // [N], default for a missing camera
    int recovered() const;
    // "view 2: <reason>; view 5: <reason>", or "" when every camera was recovered.
    std::string summary() const;
};

// rays: [N S^2, 7] (v, m, d) of one scene, view-major, patch order row-major, as the sampler
// returns one scene's slice. Throws InvalidArgument for sizes that disagree (N < 1, S < 1,
// image_size < 1, a rays length other than N S^2 7, per-view option vectors neither empty nor N
// long, principal_points without FocalOnly); degenerate rays of a view only empty that view.
CamerasFromRays cameras_from_rays(const std::vector<float>& rays, int N, int S, int image_size,
                                  const CameraFromRaysOptions& options = {});

} // namespace gcray::infer
