// The OpenCL renderer (DESIGN.md section 7): N cameras of one image size per launch, a procedural
// object sphere-traced from its flat CSG layout or a triangle mesh ray-cast through its BVH
// (the mesh members are in renderer_mesh.cpp). Outputs and conventions are those of Views
// (model/render/views.hpp).
#pragma once

#include "model/geometry/camera.hpp"
#include "model/render/views.hpp"
#include "model/scenes/procedural.hpp"
#include "runtime/ops/render.hpp"

#include <vector>

namespace gcray::render {

class DeviceMesh; // model/render/device_mesh.hpp

class Renderer {
  public:
    explicit Renderer(Context& ctx) : ctx_(ctx) {}

    // Renders and copies the views back to the host.
    Views render(const scenes::ProceduralObject& object, const std::vector<geom::Camera>& cameras,
                 const RenderSettings& settings = {});
    Views render(const DeviceMesh& mesh, const std::vector<geom::Camera>& cameras,
                 const RenderSettings& settings = {});

    // The same, leaving the images on the device: the returned tensors belong to this renderer
    // and are overwritten by its next call (views, height, width as in Views).
    const ops::RenderTargets& render_device(const scenes::ProceduralObject& object,
                                            const std::vector<geom::Camera>& cameras,
                                            const RenderSettings& settings = {});
    const ops::RenderTargets& render_device(const DeviceMesh& mesh,
                                            const std::vector<geom::Camera>& cameras,
                                            const RenderSettings& settings = {});

  private:
    ops::RenderSize prepare(const std::vector<geom::Camera>& cameras,
                            const RenderSettings& settings);
    Views download(const ops::RenderSize& size);

    Context& ctx_;
    ops::RenderTargets targets_;
    Tensor cameras_, scene_, texture_; // texture_: the mesh's solid texture
    std::size_t capacity_ = 0;         // pixels the targets hold
};

// The shading parameters of the kernels from the host settings.
ops::RenderShading device_shading(const Lighting& lighting);

} // namespace gcray::render
