// SceneSource: seeded training scenes generated on the fly (see scene_source.hpp).
#include "model/data/scene_source.hpp"

#include "model/scenes/lighting.hpp"
#include "model/scenes/random.hpp"
#include "runtime/error.hpp"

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

} // namespace

void SceneSourceOptions::validate() const {
    require(min_views >= 2 && max_views <= 8 && min_views <= max_views,
            "min_views/max_views must satisfy 2 <= min_views <= max_views <= 8");
    require(image_size > 0 && patch > 0 && image_size % patch == 0,
            "image_size must be a positive multiple of patch");
    require(near_samples >= 0 && uniform_samples >= 0, "sample counts must be >= 0");
    require(std::isfinite(near_band) && near_band > 0, "near_band must be finite and > 0");
    require(std::isfinite(cube_bound) && cube_bound > 0, "cube_bound must be finite and > 0");
    render.validate();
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
    : ctx_(ctx), options_(std::move(options)), renderer_(ctx) {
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
    scene.object = scenes::ProceduralObject::generate(seed);
    const std::vector<geom::Camera> world_cameras =
        scenes::sample_cameras(rig_seed(seed), views, o.image_size, o.image_size, o.cameras);

    // Images do not change under a similarity of the world, so they are rendered in the
    // object's own frame, where the kernels expect it inside the unit sphere.
    // The targets may be larger than this scene (the renderer keeps its largest allocation),
    // so the device views handed out are exact-size prefixes.
    const ops::RenderTargets& targets = renderer_.render_device(
        scene.object, world_cameras, scenes::with_scene_lighting(o.render, seed));
    const std::int64_t pixels = static_cast<std::int64_t>(views) * o.image_size * o.image_size;
    last_ = {targets.rgb.prefix({3 * pixels}), targets.mask.prefix({pixels}),
             targets.depth.prefix({pixels}), targets.normal.prefix({3 * pixels})};
    has_last_ = true;
    if (o.host_images) {
        render::Views& v = scene.host_views;
        v.resize(views, o.image_size, o.image_size);
        ctx_.read(last_.rgb, v.rgb.data(), v.rgb.size() * sizeof(float));
        ctx_.read(last_.mask, v.mask.data(), v.mask.size() * sizeof(float));
        ctx_.read(last_.depth, v.depth.data(), v.depth.size() * sizeof(float));
        ctx_.read(last_.normal, v.normal.data(), v.normal.size() * sizeof(float));
    }

    geom::NormalizeOptions frame;
    frame.centre = Eigen::Vector3d::Zero(); // the object centre
    const geom::NormalizedCameras normalized = geom::normalize_cameras(world_cameras, frame);
    scene.to_normalized = normalized.transform;
    scene.cameras = normalized.cameras;

    // GT rays: exact hits of the analytic surface from the host tracer (the rendered depth is
    // float and sampled at pixel centres, whereas patch centres lie on pixel corners).
    const int S = geom::patch_grid_size(o.image_size, o.patch);
    const double bound = o.render.bound_radius;
    const geom::HitDistance hit = [&](const Eigen::Vector3d& origin, const Eigen::Vector3d& dir) {
        return trace_surface(scene.object, origin, dir, 1e-9, bound);
    };
    const std::size_t rays_per_view = static_cast<std::size_t>(S) * static_cast<std::size_t>(S);
    scene.rays_flat.resize(static_cast<std::size_t>(views) * rays_per_view * geom::kRayDims);
    scene.ray_mask.reserve(static_cast<std::size_t>(views) * rays_per_view);
    for (int i = 0; i < views; ++i) {
        const geom::RayBundle world_rays = geom::camera_to_rays(world_cameras[i], S, hit);
        scene.rays.push_back(geom::transform_rays(world_rays, scene.to_normalized));
        scene.rays.back().write_flat(scene.rays_flat.data() +
                                     static_cast<std::size_t>(i) * rays_per_view * geom::kRayDims);
        const std::vector<float> mask = scene.rays.back().mask_flat();
        scene.ray_mask.insert(scene.ray_mask.end(), mask.begin(), mask.end());
    }

    // SDF samples. Near: rejection from the world cube around the unit sphere, kept when within
    // the band (exact CSG distance, so the band is exact too). Uniform: in the normalised cube.
    scenes::SplitMix64 rng(scenes::derive_seed(seed, kSdfStream));
    const geom::SimilarityTransform to_world = scene.to_normalized.inverse();
    const double scale = scene.to_normalized.scale;
    const std::size_t total = static_cast<std::size_t>(o.near_samples + o.uniform_samples);
    scene.sdf_points.reserve(3 * total);
    scene.sdf_distances.reserve(total);
    auto add = [&](const Eigen::Vector3d& normalized_point, double distance) {
        for (int k = 0; k < 3; ++k)
            scene.sdf_points.push_back(static_cast<float>(normalized_point[k]));
        scene.sdf_distances.push_back(static_cast<float>(distance));
    };
    const double box = bound + o.near_band;
    for (int n = 0; n < o.near_samples;) {
        const Eigen::Vector3d x(rng.uniform(-box, box), rng.uniform(-box, box),
                                rng.uniform(-box, box));
        const double d = scene.object.evaluate(x);
        if (std::fabs(d) >= o.near_band)
            continue;
        add(scene.to_normalized.apply(x), scale * d);
        ++n;
    }
    const double B = o.cube_bound;
    for (int n = 0; n < o.uniform_samples; ++n) {
        const Eigen::Vector3d xn(rng.uniform(-B, B), rng.uniform(-B, B), rng.uniform(-B, B));
        add(xn, scale * scene.object.evaluate(to_world.apply(xn)));
    }
    return scene;
}

const ops::RenderTargets& SceneSource::device_views() const {
    if (!has_last_)
        throw InvalidArgument("SceneSource::device_views: no scene generated yet");
    return last_;
}

} // namespace gcray::data
