// SceneSource: seeded training scenes rendered, cropped and traced on the fly (scene_source.hpp).
#include "model/data/scene_source.hpp"

#include "model/geometry/rays.hpp"
#include "model/scenes/lighting.hpp"
#include "model/scenes/random.hpp"
#include "runtime/error.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace gcray::data {

namespace {

// Sub-streams of a scene seed; the object uses the seed itself.
constexpr std::uint64_t kViewsStream = 0, kRigStream = 1, kSdfStream = 2;

void require(bool ok, const std::string& what) {
    if (!ok)
        throw InvalidArgument("SceneSourceOptions: " + what);
}

// Rounds [0, 1] floats to bytes, as an 8-bit image file stores them.
void append_bytes(std::vector<std::uint8_t>& out, const std::vector<float>& values) {
    for (const float x : values)
        out.push_back(static_cast<std::uint8_t>(std::lround(std::clamp(x, 0.0f, 1.0f) * 255.0f)));
}

} // namespace

void SceneSourceOptions::validate() const {
    require(min_views >= 2 && max_views <= 8 && min_views <= max_views,
            "min_views/max_views must satisfy 2 <= min_views <= max_views <= 8");
    require(image_size > 0 && patch > 0 && image_size % patch == 0,
            "image_size must be a positive multiple of patch");
    require(render_size >= 8, "render_size must be >= 8");
    require(std::isfinite(crop_margin) && crop_margin >= 0 && crop_margin <= 2,
            "crop_margin must be in [0, 2]");
    require(near_samples >= 0, "near_samples must be >= 0");
    require(std::isfinite(near_band) && near_band > 0, "near_band must be finite and > 0");
    render.validate();
}

CropSettings SceneSourceOptions::crop() const {
    CropSettings c;
    c.out_size = image_size;
    c.margin = crop_margin;
    return c;
}

void TrainingScene::check(const char* what) const {
    const auto need = [&](std::size_t have, std::size_t want, const char* field) {
        if (have != want)
            throw InvalidArgument(std::string(what) + ": " + field + " has " +
                                  std::to_string(have) + " values, expected " +
                                  std::to_string(want));
    };
    if (views < 1 || image_size <= 0 || patch <= 0 || image_size % patch != 0)
        throw InvalidArgument(std::string(what) + ": bad views/image_size/patch");
    const std::size_t V = static_cast<std::size_t>(views);
    const std::size_t px =
        static_cast<std::size_t>(image_size) * static_cast<std::size_t>(image_size);
    need(cameras.size(), V, "cameras");
    need(rgb.size(), V * px * 3, "rgb");
    need(mask.size(), V * px, "mask");
    need(hits.size(), V * static_cast<std::size_t>(rays_per_view()), "hits");
    need(near_points.size(), 3 * near_distances.size(), "near_points");
    if (!boxes.empty())
        need(boxes.size(), V, "boxes");
}

std::uint64_t rig_seed(std::uint64_t scene_seed) {
    return scenes::derive_seed(scene_seed, kRigStream);
}

int view_count(std::uint64_t scene_seed, int min_views, int max_views) {
    if (min_views < 1 || max_views < min_views)
        throw InvalidArgument("view_count: need 1 <= min_views <= max_views");
    scenes::SplitMix64 rng(scenes::derive_seed(scene_seed, kViewsStream));
    return min_views +
           static_cast<int>(rng.below(static_cast<std::uint64_t>(max_views - min_views + 1)));
}

double trace_surface(const scenes::ProceduralObject& object, const Eigen::Vector3d& origin,
                     const Eigen::Vector3d& direction, double epsilon, double bound_radius,
                     int max_steps) {
    const double inf = std::numeric_limits<double>::infinity();
    // Clip to the bounding sphere: |o + t v|^2 = r^2 with |v| = 1.
    const double b = origin.dot(direction);
    const double c = origin.squaredNorm() - bound_radius * bound_radius;
    const double disc = b * b - c;
    if (disc <= 0)
        return inf;
    const double root = std::sqrt(disc);
    const double t_exit = -b + root;
    if (t_exit <= 0)
        return inf;
    double t = std::max(0.0, -b - root);
    for (int step = 0; step < max_steps && t <= t_exit; ++step) {
        const double d = object.evaluate(origin + t * direction);
        if (d < epsilon)
            return t;
        t += d;
    }
    return inf;
}

SceneSource::SceneSource(Context& ctx, SceneSourceOptions options)
    : options_(std::move(options)), renderer_(ctx) {
    options_.validate();
}

TrainingScene SceneSource::generate(std::uint64_t seed) {
    return generate(seed, view_count(seed, options_.min_views, options_.max_views));
}

TrainingScene SceneSource::generate(std::uint64_t seed, int views) {
    if (views < 2 || views > 8)
        throw InvalidArgument("SceneSource::generate: views must be in [2, 8], got " +
                              std::to_string(views));
    const SceneSourceOptions& o = options_;
    TrainingScene scene;
    scene.seed = seed;
    scene.views = views;
    scene.image_size = o.image_size;
    scene.patch = o.patch;
    scene.object = scenes::ProceduralObject::generate(seed);
    if (!o.solid_textures)
        scene.object.colour_mode = scenes::ColourMode::Uniform;
    const std::vector<geom::Camera> render_cameras =
        scenes::sample_cameras(rig_seed(seed), views, o.render_size, o.render_size, o.cameras);

    // Render large, then cut every view by the one input path, as a user's photo would be.
    const render::RenderSettings settings = scenes::with_scene_lighting(o.render, seed);
    const render::Views full = renderer_.render(scene.object, render_cameras, settings);
    const CropSettings crop = o.crop();
    const int S = o.image_size / o.patch;
    const std::size_t px =
        static_cast<std::size_t>(o.render_size) * static_cast<std::size_t>(o.render_size);
    for (int i = 0; i < views; ++i) {
        const ImageView rgb{full.rgb.data() + 3 * px * static_cast<std::size_t>(i), o.render_size,
                            o.render_size, 3};
        const ImageView mask{full.mask.data() + px * static_cast<std::size_t>(i), o.render_size,
                             o.render_size, 1};
        CroppedView view = crop_view(rgb, mask, render_cameras[static_cast<std::size_t>(i)], crop);
        append_bytes(scene.rgb, view.rgb);
        append_bytes(scene.mask, view.mask);
        scene.boxes.push_back(view.box);
        // Hits of the cropped camera's patch-centre rays on the analytic surface (the render's
        // depth is float and sampled at pixel centres, not at patch centres).
        const geom::Camera& cam = view.camera;
        const Eigen::Vector3d centre = cam.centre();
        for (int k = 0; k < S * S; ++k) {
            const Eigen::Vector2d uv = geom::patch_centre(k, S, cam.width, cam.height);
            const double t = trace_surface(scene.object, centre, cam.direction(uv.x(), uv.y()),
                                           1e-9, settings.bound_radius);
            scene.hits.push_back(std::isfinite(t) ? static_cast<float>(t) : -1.0f);
        }
        scene.cameras.push_back(cam);
    }

    // Near-surface SDF samples: rejection from the cube around the unit sphere, kept when within
    // the band (the CSG distance is exact there, so the band is too).
    scenes::SplitMix64 rng(scenes::derive_seed(seed, kSdfStream));
    const double box = settings.bound_radius + o.near_band;
    scene.near_points.reserve(3 * static_cast<std::size_t>(o.near_samples));
    scene.near_distances.reserve(static_cast<std::size_t>(o.near_samples));
    for (int n = 0; n < o.near_samples;) {
        const Eigen::Vector3d x(rng.uniform(-box, box), rng.uniform(-box, box),
                                rng.uniform(-box, box));
        const double d = scene.object.evaluate(x);
        if (std::fabs(d) >= o.near_band)
            continue;
        for (int k = 0; k < 3; ++k)
            scene.near_points.push_back(static_cast<float>(x[k]));
        // The distance at the float point actually stored, so that point and value agree.
        const Eigen::Vector3d xf(scene.near_points[scene.near_points.size() - 3],
                                 scene.near_points[scene.near_points.size() - 2],
                                 scene.near_points.back());
        scene.near_distances.push_back(static_cast<float>(scene.object.evaluate(xf)));
        ++n;
    }
    return scene;
}

} // namespace gcray::data
