// Photos in, cameras and a mesh out (reconstruction.hpp).
#include "io/reconstruction.hpp"

#include "io/marching_cubes.hpp"
#include "model/geometry/rays.hpp"
#include "model/infer/sdf_grid_evaluator.hpp"
#include "runtime/error.hpp"

#include <chrono>
#include <cmath>

namespace gcray::io {

std::vector<PreparedPhoto> prepare_photos(const std::vector<PhotoInput>& photos,
                                          const data::CropSettings& crop,
                                          const BackgroundMaskSettings& background) {
    std::vector<PreparedPhoto> out;
    out.reserve(photos.size());
    for (const PhotoInput& in : photos) {
        const Photo photo = read_photo(in.image);
        const PhotoMask mask = photo_mask(photo, in.image, in.mask, background);
        const std::vector<float> rgb = to_unit_float(photo.rgb), m = to_unit_float(mask.mask);
        const data::CropBox box =
            data::crop_box_from_mask({m.data(), mask.mask.width, mask.mask.height, 1}, crop);
        PreparedPhoto p;
        p.image = in.image;
        p.view.rgb = data::crop_image({rgb.data(), photo.rgb.width, photo.rgb.height, 3}, box,
                                      crop.out_size);
        p.view.box = {box.x0, box.y0, box.side};
        p.view.source_width = photo.rgb.width;
        p.view.source_height = photo.rgb.height;
        p.mask_origin = mask.origin;
        p.conversion = photo.conversion;
        out.push_back(std::move(p));
    }
    return out;
}

namespace {

// A photo's K moved into its crop (data::crop_camera's K' = A K).
Eigen::Matrix3d crop_intrinsics(const Eigen::Matrix3d& K, const infer::PreparedView& v,
                                int image_size) {
    geom::Camera c;
    c.K = K;
    c.width = v.source_width;
    c.height = v.source_height;
    return data::crop_camera(c, {v.box.x0, v.box.y0, v.box.side}, image_size).K;
}

class StageClock {
  public:
    StageClock(std::vector<StageTime>& out, const StageObserver& observer)
        : out_(out), observer_(observer) {}
    void begin(const std::string& stage) {
        end();
        if (observer_)
            observer_(stage);
        out_.push_back({stage, 0.0});
        start_ = std::chrono::steady_clock::now();
        open_ = true;
    }
    void end() {
        if (open_)
            out_.back().seconds =
                std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
        open_ = false;
    }

  private:
    std::vector<StageTime>& out_;
    const StageObserver& observer_;
    std::chrono::steady_clock::time_point start_;
    bool open_ = false;
};

} // namespace

Reconstruction reconstruct(Context& ctx, net::GCRayNet& net,
                           const std::vector<PreparedPhoto>& photos,
                           const ReconstructOptions& options, const StageObserver& observer) {
    const net::ModelConfig& c = net.config();
    const int N = static_cast<int>(photos.size()), I = c.image_size;
    if (N < 2 || N > c.max_views)
        throw InvalidArgument("reconstruct: " + std::to_string(N) +
                              " photos; the model takes 2 to " + std::to_string(c.max_views));
    if (!options.intrinsics.empty() && options.intrinsics.size() != photos.size())
        throw InvalidArgument("reconstruct: " + std::to_string(options.intrinsics.size()) +
                              " intrinsics for " + std::to_string(N) + " photos");
    if (!std::isfinite(options.mesh_bound) || options.mesh_bound < 0.0)
        throw InvalidArgument("reconstruct: the mesh bound must be finite and >= 0");
    const double bound =
        options.mesh_bound > 0.0 ? options.mesh_bound : static_cast<double>(c.triplane.bound);
    // Checked before the device work, so a bad resolution costs no sampling.
    infer::SdfGridEvaluator grid(ctx, options.mesh_resolution, bound);

    Reconstruction r;
    StageClock clock(r.stages, observer);
    std::vector<infer::PreparedView> views;
    for (const PreparedPhoto& p : photos)
        views.push_back(p.view);

    clock.begin("sample");
    std::vector<float> scratch;
    r.rays = infer::sample_prepared_views(ctx, net, views, options.sampler, scratch);

    clock.begin("cameras");
    infer::CameraFromRaysOptions cam;
    for (std::size_t i = 0; i < options.intrinsics.size(); ++i)
        cam.known_K.push_back(crop_intrinsics(options.intrinsics[i], views[i], I));
    const infer::CamerasFromRays got =
        infer::cameras_from_crop_rays(r.rays, views, geom::patch_grid_size(I, c.patch), I, cam);
    r.cameras = got.cameras;
    r.reasons = got.reasons;

    clock.begin("sdf_grid");
    const net::BatchSize one{1, N, 1, 1};
    const std::vector<float> sdf =
        options.dense_sdf ? grid.evaluate(ctx, net, one, 0)
                          : grid.evaluate_near_surface(ctx, net, one, 0, {}, &r.sdf_stats);
    if (options.dense_sdf)
        r.sdf_stats.evaluated = r.sdf_stats.exact = sdf.size();
    clock.begin("marching_cubes");
    r.mesh = marching_cubes(sdf, grid.resolution(), grid.bound());
    r.mesh_resolution = grid.resolution();
    r.mesh_bound = grid.bound();
    clock.end();
    return r;
}

} // namespace gcray::io
