// Validation on the held-out split: sampler -> rays -> cameras -> eval metrics (validation.hpp).
#include "train/validation.hpp"

#include "model/diffusion/sampler.hpp"
#include "model/eval/evaluation.hpp"
#include "model/geometry/rays_to_camera.hpp"
#include "model/scenes/random.hpp"
#include "runtime/error.hpp"
#include "train/data_splits.hpp"
#include "train/stop_signal.hpp"

#include <iostream>
#include <memory>
#include <optional>

namespace gcray::train {

namespace {

// The cameras of one scene's predicted rays [N S^2, 7]; a view whose rays give no camera is
// unregistered (nullopt), as a pose source's failure would be.
std::vector<std::optional<geom::Camera>> predicted_cameras(const float* rays, int N, int S,
                                                           int image_size) {
    std::vector<std::optional<geom::Camera>> out;
    const std::size_t per_view = static_cast<std::size_t>(S) * static_cast<std::size_t>(S) * 7;
    for (int i = 0; i < N; ++i) {
        try {
            const geom::RayBundle b = geom::RayBundle::from_flat(
                rays + static_cast<std::size_t>(i) * per_view, per_view, S, image_size, image_size);
            out.push_back(geom::rays_to_camera(b).camera);
        } catch (const InvalidArgument&) {
            out.push_back(std::nullopt);
        }
    }
    return out;
}

} // namespace

std::vector<int> validation_views(const data::TrainingScene& scene, int n) {
    scenes::SplitMix64 rng(
        scenes::derive_seed(scene.seed, 0x76616cull + static_cast<std::uint64_t>(n)));
    return data::random_views(scene.views, n, rng);
}

ValRecord validate_scenes(Context& ctx, net::GCRayNet& net,
                          const std::vector<data::TrainingScene>& scenes,
                          const TrainOptions& options) {
    const net::ModelConfig& c = net.config();
    const int S = c.image_size / c.patch, L = S * S;
    const int max_b = net.limits().batch;
    ValRecord record;
    for (const int n : options.val_views) {
        if (n > c.max_views || scenes.empty() || n > scenes.front().views)
            continue; // the network takes no more views, or the scenes have fewer
        int subsets = 0;
        double rot = 0, trans = 0, centre = 0;
        for (std::size_t first = 0; first < scenes.size();
             first += static_cast<std::size_t>(max_b)) {
            if (stop_requested())
                return record;
            const std::size_t count =
                std::min(scenes.size() - first, static_cast<std::size_t>(max_b));
            std::vector<data::Example> examples;
            for (std::size_t k = 0; k < count; ++k) {
                const data::TrainingScene& scene = scenes[first + k];
                scenes::SplitMix64 rng(scenes::derive_seed(scene.seed, 7));
                examples.push_back(
                    data::make_example(scene, validation_views(scene, n), options.examples, rng));
            }
            const std::vector<int> t(count, 0);
            const std::vector<float> noise(count * static_cast<std::size_t>(n * L) * 7, 0.0f);
            const net::HostBatch batch = data::pack_batch(examples, t, noise, c);
            net::upload_batch(ctx, net.inputs(batch.size), batch);
            diffusion::SamplerOptions so;
            so.kind = diffusion::SamplerKind::ddim;
            so.steps = options.val_sampler_steps;
            so.seed =
                scenes::derive_seed(options.seed, 0x56414cull + static_cast<std::uint64_t>(n));
            const std::vector<float> rays = diffusion::sample_rays(ctx, net, batch.size, so);
            for (std::size_t k = 0; k < count; ++k) {
                const data::Example& ex = examples[k];
                const auto predicted = predicted_cameras(
                    rays.data() + k * static_cast<std::size_t>(n * L) * 7, n, S, c.image_size);
                const eval::PartialScores p = eval::score_with_failures(
                    predicted, ex.cameras, ex.to_normalized.apply(Eigen::Vector3d::Zero()));
                rot += p.rotation_accuracy();
                trans += p.translation_accuracy();
                centre += p.centre_accuracy();
                ++subsets;
            }
        }
        ValAtN v;
        v.n = n;
        v.subsets = subsets;
        v.rotation = subsets ? rot / subsets : 0;
        v.translation = subsets ? trans / subsets : 0;
        v.centre = subsets ? centre / subsets : 0;
        record.per_n.push_back(v);
    }
    return record;
}

ValidateFn make_validation(Context& ctx, const net::ModelConfig& config,
                           const TrainOptions& options) {
    auto data =
        std::make_shared<io::TrainingData>(load_split(ctx, options, config, "val", std::cerr));
    return [data, options](Context& c, net::GCRayNet& net) {
        return validate_scenes(c, net, data->scenes, options);
    };
}

} // namespace gcray::train
