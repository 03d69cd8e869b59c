// Host wrapper of the render kernels: packs cameras and scenes, keeps the output buffers between
// calls (a training data source renders many small batches) and reads the views back.
#include "model/render/renderer.hpp"

#include "runtime/error.hpp"

#include <cmath>

namespace gcray::render {

static_assert(scenes::SolidTexture::flat_floats == ops::render_texture_floats,
              "the texture layout of model/scenes/solid_texture.hpp and the kernels differ");

ops::RenderShading device_shading(const Lighting& lighting) {
    ops::RenderShading s;
    const Eigen::Vector3d l = lighting.to_light.normalized();
    for (int k = 0; k < 3; ++k) {
        s.light[k] = static_cast<float>(l[k]);
        s.background[k] = static_cast<float>(lighting.background[k]);
    }
    s.ambient = static_cast<float>(lighting.ambient);
    s.diffuse = static_cast<float>(lighting.diffuse);
    return s;
}

ops::RenderSize Renderer::prepare(const std::vector<geom::Camera>& cameras,
                                  const RenderSettings& settings) {
    settings.validate();
    const std::vector<float> packed = pack_cameras(cameras);
    ops::RenderSize size;
    size.width = cameras[0].width;
    size.height = cameras[0].height;
    size.views = static_cast<int>(cameras.size());
    const std::size_t pixels = static_cast<std::size_t>(size.width) *
                               static_cast<std::size_t>(size.height) *
                               static_cast<std::size_t>(size.views);
    if (pixels > capacity_) {
        const auto p = static_cast<std::int64_t>(pixels);
        targets_.rgb = ctx_.tensor({p, 3}, DType::f32, "render.rgb");
        targets_.mask = ctx_.tensor({p}, DType::f32, "render.mask");
        targets_.depth = ctx_.tensor({p}, DType::f32, "render.depth");
        targets_.normal = ctx_.tensor({p, 3}, DType::f32, "render.normal");
        capacity_ = pixels;
    }
    if (!cameras_ || cameras_.numel() < packed.size())
        cameras_ =
            ctx_.tensor({static_cast<std::int64_t>(packed.size())}, DType::f32, "render.cameras");
    ctx_.write(cameras_.prefix({static_cast<std::int64_t>(packed.size())}), packed.data(),
               packed.size() * sizeof(float));
    return size;
}

Views Renderer::download(const ops::RenderSize& size) {
    Views v;
    v.resize(size.views, size.width, size.height);
    ctx_.read(targets_.rgb.prefix({static_cast<std::int64_t>(v.rgb.size())}), v.rgb.data(),
              v.rgb.size() * sizeof(float));
    ctx_.read(targets_.mask.prefix({static_cast<std::int64_t>(v.mask.size())}), v.mask.data(),
              v.mask.size() * sizeof(float));
    ctx_.read(targets_.depth.prefix({static_cast<std::int64_t>(v.depth.size())}), v.depth.data(),
              v.depth.size() * sizeof(float));
    ctx_.read(targets_.normal.prefix({static_cast<std::int64_t>(v.normal.size())}), v.normal.data(),
              v.normal.size() * sizeof(float));
    return v;
}

const ops::RenderTargets& Renderer::render_device(const scenes::ProceduralObject& object,
                                                  const std::vector<geom::Camera>& cameras,
                                                  const RenderSettings& settings) {
    const std::vector<float> flat = object.to_flat_floats(); // validates the object
    const ops::RenderSize size = prepare(cameras, settings);
    if (!scene_ || scene_.numel() < flat.size())
        scene_ = ctx_.tensor({static_cast<std::int64_t>(flat.size())}, DType::f32, "render.scene");
    ctx_.write(scene_.prefix({static_cast<std::int64_t>(flat.size())}), flat.data(),
               flat.size() * sizeof(float));
    ops::SphereTraceSettings trace;
    trace.max_steps = settings.max_steps;
    trace.hit_epsilon = static_cast<float>(settings.hit_epsilon);
    trace.normal_epsilon = static_cast<float>(settings.normal_epsilon);
    trace.bound_radius = static_cast<float>(settings.bound_radius);
    ops::render_sdf(ctx_, targets_, cameras_, scene_, static_cast<int>(object.parts.size()), size,
                    trace, device_shading(settings.lighting));
    return targets_;
}

Views Renderer::render(const scenes::ProceduralObject& object,
                       const std::vector<geom::Camera>& cameras, const RenderSettings& settings) {
    render_device(object, cameras, settings);
    return download({cameras[0].width, cameras[0].height, static_cast<int>(cameras.size())});
}

} // namespace gcray::render
