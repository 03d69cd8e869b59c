// SimilarityTransform transforms of cameras, rays, points and meshes; the normalised frame.
#include "model/geometry/normalize.hpp"

#include "runtime/error.hpp"

#include <algorithm>
#include <string>

namespace gcray::geom {

SimilarityTransform SimilarityTransform::inverse() const {
    SimilarityTransform inv;
    inv.scale = 1.0 / scale;
    inv.rotation = rotation.transpose();
    inv.translation = -(inv.scale * (inv.rotation * translation));
    return inv;
}

Eigen::Matrix4d SimilarityTransform::matrix() const {
    Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
    M.topLeftCorner<3, 3>() = scale * rotation;
    M.topRightCorner<3, 1>() = translation;
    return M;
}

SimilarityTransform operator*(const SimilarityTransform& a, const SimilarityTransform& b) {
    SimilarityTransform ab;
    ab.scale = a.scale * b.scale;
    ab.rotation = a.rotation * b.rotation;
    ab.translation = a.apply(b.translation);
    return ab;
}

// x_cam = R x + t with x = Q^T (x' - tau) / s; multiplying x_cam by s (which changes no pixel)
// gives R' = R Q^T and t' = s t - R Q^T tau.
Camera transform_camera(const Camera& camera, const SimilarityTransform& T) {
    Camera out = camera;
    out.R = camera.R * T.rotation.transpose();
    out.t = T.scale * camera.t - out.R * T.translation;
    return out;
}

std::vector<Camera> transform_cameras(const std::vector<Camera>& cameras,
                                      const SimilarityTransform& T) {
    std::vector<Camera> out;
    out.reserve(cameras.size());
    for (const Camera& c : cameras)
        out.push_back(transform_camera(c, T));
    return out;
}

// v' = Q v; a point p of the line goes to s Q p + tau, so m' = s Q m + tau x v'. The old
// p_perp lands at tau . v' along the new line, so the endpoint's depth is d' = s d + tau . v'.
RayBundle transform_rays(const RayBundle& rays, const SimilarityTransform& T) {
    rays.check_shape("transform_rays");
    RayBundle out = rays;
    for (int k = 0; k < rays.size(); ++k) {
        out.v[k] = T.rotation * rays.v[k];
        out.m[k] = T.scale * (T.rotation * rays.m[k]) + T.translation.cross(out.v[k]);
        out.d[k] = rays.mask[k] ? T.scale * rays.d[k] + T.translation.dot(out.v[k]) : 0.0;
    }
    return out;
}

std::vector<Eigen::Vector3d> transform_points(const std::vector<Eigen::Vector3d>& points,
                                              const SimilarityTransform& T) {
    std::vector<Eigen::Vector3d> out(points.size());
    for (std::size_t i = 0; i < points.size(); ++i)
        out[i] = T.apply(points[i]);
    return out;
}

TriangleMesh transform_mesh(const TriangleMesh& mesh, const SimilarityTransform& T) {
    TriangleMesh out;
    out.vertices = transform_points(mesh.vertices, T);
    out.faces = mesh.faces; // a proper similarity keeps the winding and so outward normals
    return out;
}

NearestPoint scene_centre(const std::vector<Camera>& cameras) {
    if (cameras.size() < 2)
        throw InvalidArgument("scene_centre: the optical axes of " +
                              std::to_string(cameras.size()) +
                              " camera(s) do not determine a centre; give the centre explicitly");
    std::vector<Eigen::Vector3d> points, axes;
    for (std::size_t i = 0; i < cameras.size(); ++i) {
        check_camera(cameras[i], ("scene_centre: camera " + std::to_string(i)).c_str());
        points.push_back(cameras[i].centre());
        axes.push_back(cameras[i].R.row(2).transpose());
    }
    return nearest_point_to_lines(points, axes, "scene_centre (optical axes)");
}

SimilarityTransform normalizing_transform(const std::vector<Camera>& cameras,
                                          const NormalizeOptions& options) {
    if (cameras.empty())
        throw InvalidArgument("normalizing_transform: no cameras");
    for (std::size_t i = 0; i < cameras.size(); ++i)
        check_camera(cameras[i], ("normalizing_transform: camera " + std::to_string(i)).c_str());
    if (options.centre && !options.centre->allFinite())
        throw InvalidArgument("normalizing_transform: the given centre is not finite");
    const Eigen::Vector3d centre = options.centre ? *options.centre : scene_centre(cameras).point;

    const Camera& first = cameras.front();
    const Eigen::Vector3d c0 = first.centre();
    const Eigen::Vector3d axis = first.R.row(2).transpose();
    const double depth = (centre - c0).dot(axis);
    if (!(depth > 1e-9 * std::max(1.0, (centre - c0).norm())))
        throw InvalidArgument("normalizing_transform: the scene centre is not in front of "
                              "camera 0 (depth " +
                              std::to_string(depth) + ")");
    const Eigen::Vector3d origin =
        options.origin_on_first_axis ? Eigen::Vector3d(c0 + depth * axis) : centre;
    SimilarityTransform T;
    T.rotation = first.R; // camera 0 becomes R_0 T.rotation^T = I
    T.scale = 1.0 / (origin - c0).norm();
    T.translation = -T.scale * (T.rotation * origin);
    return T;
}

NormalizedCameras normalize_cameras(const std::vector<Camera>& cameras,
                                    const NormalizeOptions& options) {
    NormalizedCameras out;
    out.transform = normalizing_transform(cameras, options);
    out.cameras = transform_cameras(cameras, out.transform);
    return out;
}

} // namespace gcray::geom
