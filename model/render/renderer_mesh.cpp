// Renderer members for triangle meshes (apart from renderer.cpp so that the procedural path does
// not depend on the BVH).
#include "model/render/device_mesh.hpp"
#include "model/render/renderer.hpp"

namespace gcray::render {

const ops::RenderTargets& Renderer::render_device(const DeviceMesh& mesh,
                                                  const std::vector<geom::Camera>& cameras,
                                                  const RenderSettings& settings) {
    const ops::RenderSize size = prepare(cameras, settings);
    const float albedo[3] = {static_cast<float>(settings.mesh_albedo[0]),
                             static_cast<float>(settings.mesh_albedo[1]),
                             static_cast<float>(settings.mesh_albedo[2])};
    ops::render_mesh(ctx_, targets_, cameras_, mesh.buffers(), size, settings.smooth_normals,
                     albedo, device_shading(settings.lighting));
    return targets_;
}

Views Renderer::render(const DeviceMesh& mesh, const std::vector<geom::Camera>& cameras,
                       const RenderSettings& settings) {
    render_device(mesh, cameras, settings);
    return download({cameras[0].width, cameras[0].height, static_cast<int>(cameras.size())});
}

} // namespace gcray::render
