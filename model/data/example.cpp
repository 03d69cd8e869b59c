// Training examples: a view subset normalised, its rays, images and SDF samples (example.hpp).
#include "model/data/example.hpp"

#include "runtime/error.hpp"

#include <cmath>
#include <limits>
#include <string>

namespace gcray::data {

void ExampleOptions::validate() const {
    if (sdf_near < 0 || sdf_uniform < 0 || eik_near < 0 || eik_uniform < 0 || sdf_points() < 1 ||
        eik_points() < 1)
        throw InvalidArgument("ExampleOptions: sample counts must be >= 0, with at least one "
                              "SDF and one eikonal point");
    if (!(cube_bound > 0) || !std::isfinite(cube_bound) || !(eik_jitter >= 0))
        throw InvalidArgument("ExampleOptions: cube_bound must be > 0 and eik_jitter >= 0");
}

std::vector<int> random_views(int num_views, int count, scenes::SplitMix64& rng) {
    if (count < 1 || count > num_views)
        throw InvalidArgument("random_views: need 1 <= count <= num_views");
    std::vector<int> all(static_cast<std::size_t>(num_views));
    for (int i = 0; i < num_views; ++i)
        all[static_cast<std::size_t>(i)] = i;
    for (int i = 0; i < count; ++i) {
        const int j = i + static_cast<int>(rng.below(static_cast<std::uint64_t>(num_views - i)));
        std::swap(all[static_cast<std::size_t>(i)], all[static_cast<std::size_t>(j)]);
    }
    all.resize(static_cast<std::size_t>(count));
    return all;
}

Example make_example(const TrainingScene& scene, const std::vector<int>& views,
                     const ExampleOptions& options, scenes::SplitMix64& rng) {
    options.validate();
    scene.check("make_example");
    if (views.empty())
        throw InvalidArgument("make_example: no views");
    std::vector<bool> used(static_cast<std::size_t>(scene.views), false);
    for (const int v : views) {
        if (v < 0 || v >= scene.views || used[static_cast<std::size_t>(v)])
            throw InvalidArgument("make_example: view " + std::to_string(v) +
                                  " is out of range or repeated");
        used[static_cast<std::size_t>(v)] = true;
    }
    if (scene.near_distances.empty() && (options.sdf_near > 0 || options.eik_near > 0))
        throw InvalidArgument("make_example: the scene has no near-surface samples");

    Example ex;
    ex.views = static_cast<int>(views.size());
    ex.view_ids = views;
    std::vector<geom::Camera> world;
    for (const int v : views)
        world.push_back(scene.cameras[static_cast<std::size_t>(v)]);
    geom::NormalizeOptions frame;
    frame.centre = Eigen::Vector3d::Zero(); // the object centre
    const geom::NormalizedCameras normalized = geom::normalize_cameras(world, frame);
    ex.to_normalized = normalized.transform;
    ex.cameras = normalized.cameras;

    const int I = scene.image_size, S = I / scene.patch, L = S * S;
    const std::size_t px = static_cast<std::size_t>(I) * static_cast<std::size_t>(I);
    const double inf = std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < views.size(); ++i) {
        const std::size_t v = static_cast<std::size_t>(views[i]);
        const std::uint8_t* rgb = scene.rgb.data() + v * px * 3;
        for (std::size_t k = 0; k < px * 3; ++k)
            ex.images.push_back(static_cast<float>(rgb[k]) / 127.5f - 1.0f);
        std::vector<double> hits(static_cast<std::size_t>(L));
        for (int k = 0; k < L; ++k) {
            const float h =
                scene.hits[v * static_cast<std::size_t>(L) + static_cast<std::size_t>(k)];
            hits[static_cast<std::size_t>(k)] = h >= 0 ? static_cast<double>(h) : inf;
        }
        const geom::RayBundle rays =
            geom::transform_rays(geom::camera_to_rays(world[i], S, hits), ex.to_normalized);
        const std::vector<float> flat = rays.to_flat();
        ex.rays.insert(ex.rays.end(), flat.begin(), flat.end());
        const std::vector<float> mask = rays.mask_flat();
        ex.fg.insert(ex.fg.end(), mask.begin(), mask.end());
    }

    const geom::SimilarityTransform& T = ex.to_normalized;
    const geom::SimilarityTransform to_world = T.inverse();
    const double B = options.cube_bound;
    const std::size_t pool = scene.near_distances.size();
    auto pool_point = [&](std::size_t j) {
        return Eigen::Vector3d(scene.near_points[3 * j], scene.near_points[3 * j + 1],
                               scene.near_points[3 * j + 2]);
    };
    auto push3 = [](std::vector<float>& out, const Eigen::Vector3d& x) {
        for (int k = 0; k < 3; ++k)
            out.push_back(static_cast<float>(x[k]));
    };
    for (int n = 0; n < options.sdf_near; ++n) {
        const std::size_t j = static_cast<std::size_t>(rng.below(pool));
        push3(ex.sdf_points, T.apply(pool_point(j)));
        ex.sdf_values.push_back(static_cast<float>(T.scale * scene.near_distances[j]));
    }
    for (int n = 0; n < options.sdf_uniform; ++n) {
        const Eigen::Vector3d x(rng.uniform(-B, B), rng.uniform(-B, B), rng.uniform(-B, B));
        push3(ex.sdf_points, x);
        ex.sdf_values.push_back(
            static_cast<float>(T.scale * scene.object.evaluate(to_world.apply(x))));
    }
    const double J = options.eik_jitter;
    for (int n = 0; n < options.eik_near; ++n) {
        const std::size_t j = static_cast<std::size_t>(rng.below(pool));
        const Eigen::Vector3d jitter(rng.uniform(-J, J), rng.uniform(-J, J), rng.uniform(-J, J));
        push3(ex.eik_points, T.apply(pool_point(j)) + jitter);
    }
    for (int n = 0; n < options.eik_uniform; ++n)
        push3(ex.eik_points,
              Eigen::Vector3d(rng.uniform(-B, B), rng.uniform(-B, B), rng.uniform(-B, B)));
    return ex;
}

net::HostBatch pack_batch(const std::vector<Example>& examples, const std::vector<int>& t,
                          const std::vector<float>& noise, const net::ModelConfig& config) {
    if (examples.empty())
        throw InvalidArgument("pack_batch: no examples");
    net::HostBatch b;
    const Example& first = examples.front();
    b.size.B = static_cast<int>(examples.size());
    b.size.N = first.views;
    b.size.Q = static_cast<int>(first.sdf_values.size());
    b.size.E = static_cast<int>(first.eik_points.size() / 3);
    for (const Example& e : examples) {
        if (e.views != first.views || e.sdf_values.size() != first.sdf_values.size() ||
            e.eik_points.size() != first.eik_points.size())
            throw InvalidArgument("pack_batch: the examples' N, Q or E differ");
        b.images.insert(b.images.end(), e.images.begin(), e.images.end());
        b.rays.insert(b.rays.end(), e.rays.begin(), e.rays.end());
        b.fg.insert(b.fg.end(), e.fg.begin(), e.fg.end());
        b.sdf_points.insert(b.sdf_points.end(), e.sdf_points.begin(), e.sdf_points.end());
        b.sdf_values.insert(b.sdf_values.end(), e.sdf_values.begin(), e.sdf_values.end());
        b.eik_points.insert(b.eik_points.end(), e.eik_points.begin(), e.eik_points.end());
    }
    b.t.assign(t.begin(), t.end());
    b.noise = noise;
    net::check_batch(b, config);
    return b;
}

} // namespace gcray::data
