// Renderer members for triangle meshes (apart from renderer.cpp so that the procedural path does
// not depend on the BVH).
#include "model/render/device_mesh.hpp"
#include "model/render/renderer.hpp"

namespace gcray::render {

const ops::RenderTargets& Renderer::render_device(const DeviceMesh& mesh,
                                                  const std::vector<geom::Camera>& cameras,
                                                  const RenderSettings& settings) {
    const ops::RenderSize size = prepare(cameras, settings);
    const std::vector<float> texture = settings.mesh_surface().to_flat_floats();
    if (!texture_)
        texture_ = ctx_.tensor({ops::render_texture_floats}, DType::f32, "render.texture");
    ctx_.write(texture_, texture);
    ops::render_mesh(ctx_, targets_, cameras_, mesh.buffers(), texture_, size,
                     settings.smooth_normals, device_shading(settings.lighting));
    return targets_;
}

Views Renderer::render(const DeviceMesh& mesh, const std::vector<geom::Camera>& cameras,
                       const RenderSettings& settings) {
    render_device(mesh, cameras, settings);
    return download({cameras[0].width, cameras[0].height, static_cast<int>(cameras.size())});
}

} // namespace gcray::render
