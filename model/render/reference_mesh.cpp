// Host reference of kernels/render.cl render_mesh in double.
#include "model/render/reference_mesh.hpp"

#include "model/render/device_mesh.hpp"
#include "model/render/reference_common.hpp"
#include "runtime/error.hpp"

#include <Eigen/Geometry>

namespace gcray::render {

Views render_reference(const geom::TriangleMesh& mesh, const geom::Bvh& bvh,
                       const std::vector<geom::Camera>& cameras, const RenderSettings& settings) {
    geom::validate_mesh(mesh, "render mesh");
    if (bvh.face_count() != static_cast<int>(mesh.faces.size()))
        throw InvalidArgument("render mesh: the BVH was not built over this mesh");
    Views v = detail::start_views(cameras, settings);
    const std::vector<Eigen::Vector3d> vn = vertex_normals(mesh);
    const scenes::SolidTexture surface = settings.mesh_surface();
    for (int c = 0; c < v.count; ++c)
        for (int j = 0; j < v.height; ++j)
            for (int i = 0; i < v.width; ++i) {
                const PixelRay r =
                    pixel_ray(cameras[static_cast<std::size_t>(c)], i + 0.5, j + 0.5);
                const auto hit = bvh.intersect(r.origin, r.direction);
                Eigen::Vector3d n = Eigen::Vector3d::Zero(), albedo = Eigen::Vector3d::Zero();
                if (hit) {
                    albedo = surface.albedo(r.origin + hit->t * r.direction);
                    const Eigen::Vector3i& f = mesh.faces[static_cast<std::size_t>(hit->face)];
                    if (settings.smooth_normals) {
                        const auto cn = corner_normals(mesh, vn, hit->face);
                        n = ((1 - hit->u - hit->v) * cn[0] + hit->u * cn[1] + hit->v * cn[2])
                                .normalized();
                    } else {
                        const Eigen::Vector3d& a = mesh.vertices[static_cast<std::size_t>(f[0])];
                        n = (mesh.vertices[static_cast<std::size_t>(f[1])] - a)
                                .cross(mesh.vertices[static_cast<std::size_t>(f[2])] - a)
                                .normalized();
                    }
                }
                detail::store_pixel(v, v.index(c, i, j), hit.has_value(),
                                    hit ? hit->t * r.z_per_t : 0.0, n, albedo, settings.lighting);
            }
    return v;
}

} // namespace gcray::render
