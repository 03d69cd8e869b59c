// The normalised frame of DESIGN.md section 4 and the similarity transforms that reach it: the
// world origin at the scene centre, camera 0 with R = I and t = (0, 0, 1). The transform found
// for the cameras moves rays, points and meshes into the same frame.
#pragma once

#include "model/geometry/camera.hpp"
#include "model/geometry/lines.hpp"
#include "model/geometry/mesh.hpp"
#include "model/geometry/rays.hpp"

#include <Eigen/Core>

#include <optional>
#include <vector>

namespace gcray::geom {

// x' = scale * rotation * x + translation, scale > 0, rotation proper.
struct SimilarityTransform {
    double scale = 1.0;
    Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
    Eigen::Vector3d translation = Eigen::Vector3d::Zero();

    Eigen::Vector3d apply(const Eigen::Vector3d& x) const {
        return scale * (rotation * x) + translation;
    }
    SimilarityTransform inverse() const;
    Eigen::Matrix4d matrix() const; // homogeneous 4x4 [sR t; 0 1]
    // (a * b).apply(x) == a.apply(b.apply(x))
    friend SimilarityTransform operator*(const SimilarityTransform& a,
                                         const SimilarityTransform& b);
};

// Every conversion keeps the geometry: a point's pixel in a camera is unchanged when both move;
// camera-space depths scale by `scale`.
Camera transform_camera(const Camera& camera, const SimilarityTransform& T);
std::vector<Camera> transform_cameras(const std::vector<Camera>& cameras,
                                      const SimilarityTransform& T);
// Rays keep their lines and foreground endpoints; background rays keep d = 0 (endpoint p_perp).
RayBundle transform_rays(const RayBundle& rays, const SimilarityTransform& T);
std::vector<Eigen::Vector3d> transform_points(const std::vector<Eigen::Vector3d>& points,
                                              const SimilarityTransform& T);
TriangleMesh transform_mesh(const TriangleMesh& mesh, const SimilarityTransform& T);

// The least-squares point nearest all optical axes (the line through each centre along its
// camera's +z). Throws InvalidArgument for fewer than 2 cameras or (nearly) parallel axes.
NearestPoint scene_centre(const std::vector<Camera>& cameras);

struct NormalizeOptions {
    // The scene centre in world coordinates (e.g. the object centre of a render); without it,
    // scene_centre(cameras).
    std::optional<Eigen::Vector3d> centre;
    // The origin is the point of camera 0's optical axis nearest the centre, which makes
    // t_0 = (0, 0, 1) exact; the two differ only by how far camera 0 looks past the centre.
    // false: the origin is the centre itself, t_0 is then a unit vector near (0, 0, 1).
    bool origin_on_first_axis = true;
};

// The similarity into the normalised frame. Throws InvalidArgument for no cameras, a camera
// that is not valid (see check_camera), an undetermined centre, or a centre not in front of
// camera 0.
SimilarityTransform normalizing_transform(const std::vector<Camera>& cameras,
                                          const NormalizeOptions& options = {});

struct NormalizedCameras {
    std::vector<Camera> cameras;   // in the normalised frame
    SimilarityTransform transform; // world -> normalised frame
};
NormalizedCameras normalize_cameras(const std::vector<Camera>& cameras,
                                    const NormalizeOptions& options = {});

} // namespace gcray::geom
