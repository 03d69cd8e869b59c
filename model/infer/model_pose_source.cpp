// The network behind the PoseSource interface (model_pose_source.hpp).
#include "model/infer/model_pose_source.hpp"

#include "model/geometry/rays.hpp"
#include "runtime/error.hpp"

#include <chrono>
#include <cmath>
#include <cstddef>
#include <utility>

namespace gcray::infer {

Eigen::Vector2d crop_principal_point(const PreparedView& view, int image_size) {
    const Eigen::Vector2d pp = view.source_principal_point.value_or(
        Eigen::Vector2d(0.5 * view.source_width, 0.5 * view.source_height));
    return (pp - Eigen::Vector2d(view.box.x0, view.box.y0)) * (image_size / view.box.side);
}

geom::Camera uncrop_camera(const geom::Camera& crop_camera, const CropWindow& box, int source_width,
                           int source_height) {
    // A^-1 = [1/s 0 x0; 0 1/s y0; 0 0 1], written out rather than inverted numerically so that
    // K's last row stays exactly (0, 0, 1) (the camera files require a pinhole K).
    const double inv_s = box.side / crop_camera.width;
    Eigen::Matrix3d A_inv;
    A_inv << inv_s, 0.0, box.x0, 0.0, inv_s, box.y0, 0.0, 0.0, 1.0;
    geom::Camera out = crop_camera;
    out.K = A_inv * crop_camera.K;
    out.width = source_width;
    out.height = source_height;
    return out;
}

CamerasFromRays cameras_from_crop_rays(const std::vector<float>& rays,
                                       const std::vector<PreparedView>& views, int S,
                                       int image_size, CameraFromRaysOptions options) {
    options.principal_points.clear();
    for (const PreparedView& v : views)
        options.principal_points.push_back(crop_principal_point(v, image_size));
    CamerasFromRays got =
        cameras_from_rays(rays, static_cast<int>(views.size()), S, image_size, options);
    for (std::size_t i = 0; i < views.size(); ++i)
        if (got.cameras[i])
            got.cameras[i] = uncrop_camera(*got.cameras[i], views[i].box, views[i].source_width,
                                           views[i].source_height);
    return got;
}

ModelPoseSource::ModelPoseSource(Context& ctx, net::GCRayNet& net, ViewPreparer prepare,
                                 ModelPoseSourceOptions options)
    : ctx_(ctx), net_(net), prepare_(std::move(prepare)), options_(std::move(options)) {
    if (!prepare_)
        throw InvalidArgument("ModelPoseSource: no view preparer");
    if (!options_.cameras.known_K.empty() || options_.cameras.rays.known_K)
        throw InvalidArgument("ModelPoseSource: known intrinsics are not part of the model's "
                              "input");
}

namespace {

void check_view(const PreparedView& v, std::size_t index, int I) {
    const std::string what = "prepared view " + std::to_string(index);
    if (v.rgb.size() != static_cast<std::size_t>(I) * I * 3)
        throw InvalidArgument(what + " has " + std::to_string(v.rgb.size()) +
                              " floats, the model takes " + std::to_string(I) + "x" +
                              std::to_string(I) + "x3");
    if (!(v.box.side > 0.0) || !std::isfinite(v.box.side) || !std::isfinite(v.box.x0) ||
        !std::isfinite(v.box.y0) || v.source_width < 1 || v.source_height < 1)
        throw InvalidArgument(what + " has no usable crop box or source size");
    for (float x : v.rgb)
        if (!std::isfinite(x))
            throw InvalidArgument(what + " has a non-finite pixel value");
}

} // namespace

std::vector<float> sample_prepared_views(Context& ctx, net::GCRayNet& net,
                                         const std::vector<PreparedView>& views,
                                         const diffusion::SamplerOptions& sampler,
                                         std::vector<float>& images) {
    const net::ModelConfig& c = net.config();
    const int N = static_cast<int>(views.size()), I = c.image_size;
    if (N < 1 || N > c.max_views)
        throw InvalidArgument(std::to_string(N) + " views; the model takes 1 to " +
                              std::to_string(c.max_views));
    // docs/model.md "Inputs of a batch": [B N, I, I, 3] in [-1, 1].
    const std::size_t per_view = static_cast<std::size_t>(I) * I * 3;
    images.resize(per_view * views.size());
    for (std::size_t i = 0; i < views.size(); ++i) {
        check_view(views[i], i, I);
        for (std::size_t k = 0; k < per_view; ++k)
            images[i * per_view + k] = 2.f * views[i].rgb[k] - 1.f;
    }
    const net::BatchSize s{1, N, 1, 1};
    ctx.write(net.inputs(s).images, images);
    return diffusion::sample_rays(ctx, net, s, sampler);
}

eval::Prediction ModelPoseSource::predict(const eval::EvalScene& scene,
                                          const std::vector<int>& views, std::uint64_t seed,
                                          bool /*want_mesh*/) {
    const auto start = std::chrono::steady_clock::now();
    const net::ModelConfig& c = net_.config();
    const int N = static_cast<int>(views.size()), I = c.image_size;
    if (N < 1 || N > c.max_views)
        throw InvalidArgument("ModelPoseSource: " + std::to_string(N) +
                              " views; the model takes 1 to " + std::to_string(c.max_views));
    const std::vector<PreparedView> prepared = prepare_(scene, views);
    if (prepared.size() != views.size())
        throw InvalidArgument("ModelPoseSource: the preparer returned " +
                              std::to_string(prepared.size()) + " views for " + std::to_string(N));
    diffusion::SamplerOptions sampler = options_.sampler;
    sampler.seed = seed;
    rays_ = sample_prepared_views(ctx_, net_, prepared, sampler, images_);

    const CamerasFromRays got = cameras_from_crop_rays(
        rays_, prepared, geom::patch_grid_size(I, c.patch), I, options_.cameras);
    eval::Prediction p;
    p.cameras = got.cameras;
    p.reason = got.summary();
    if (got.recovered() == 0) {
        p.failed = true;
        p.status = "no_cameras";
    }
    p.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return p;
}

} // namespace gcray::infer
