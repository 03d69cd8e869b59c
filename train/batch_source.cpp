// BatchSource: seeded, position-free training batches (batch_source.hpp).
#include "train/batch_source.hpp"

#include "model/diffusion/sampler.hpp"
#include "model/scenes/random.hpp"
#include "runtime/error.hpp"

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>

namespace gcray::train {

namespace {

// Sub-streams of a step's seed.
constexpr std::uint64_t kShapeStream = 0, kExampleStream = 1, kNoiseStream = 2;

std::uint64_t step_seed(std::uint64_t run_seed, std::int64_t step) {
    return scenes::derive_seed(scenes::derive_seed(run_seed, 0x7261696eull /* "rain" */),
                               static_cast<std::uint64_t>(step));
}

} // namespace

double view_spread_limit_deg(const TrainOptions& o, std::int64_t step) {
    if (o.curriculum_steps <= 0)
        return 180.0;
    const double progress = std::min(1.0, static_cast<double>(step) / o.curriculum_steps);
    return o.curriculum_start_deg + (180.0 - o.curriculum_start_deg) * progress;
}

std::vector<int> views_within(const data::TrainingScene& scene, int n, double limit_deg,
                              scenes::SplitMix64& rng) {
    if (n < 1 || n > scene.views)
        throw InvalidArgument("views_within: need 1 <= n <= the scene's views");
    const int first = static_cast<int>(rng.below(static_cast<std::uint64_t>(scene.views)));
    const Eigen::Vector3d c0 = scene.cameras[static_cast<std::size_t>(first)].centre().normalized();
    std::vector<std::pair<double, int>> others; // (angle, view)
    for (int v = 0; v < scene.views; ++v)
        if (v != first) {
            const Eigen::Vector3d c =
                scene.cameras[static_cast<std::size_t>(v)].centre().normalized();
            others.emplace_back(std::acos(std::clamp(c0.dot(c), -1.0, 1.0)) * 180.0 / M_PI, v);
        }
    std::sort(others.begin(), others.end());
    std::size_t close = 0;
    while (close < others.size() && others[close].first <= limit_deg)
        ++close;
    // Draw n - 1 of the close ones (all of them and the nearest others when too few).
    const std::size_t pool = std::max(close, static_cast<std::size_t>(n - 1));
    for (std::size_t i = 0; i + 1 < static_cast<std::size_t>(n); ++i) {
        const std::size_t j = i + static_cast<std::size_t>(rng.below(pool - i));
        std::swap(others[i], others[j]);
    }
    std::vector<int> views{first};
    for (int i = 0; i + 1 < n; ++i)
        views.push_back(others[static_cast<std::size_t>(i)].second);
    return views;
}

BatchSource::BatchSource(const std::vector<data::TrainingScene>& scenes,
                         const TrainOptions& options, const net::ModelConfig& config)
    : scenes_(scenes), options_(options), config_(config) {
    options_.validate();
    options_.examples = example_options(options_, config_);
    if (scenes_.empty())
        throw InvalidArgument("BatchSource: the training split has no scenes");
    for (const data::TrainingScene& s : scenes_) {
        if (s.views < options_.n_max)
            throw InvalidArgument("BatchSource: scene " + std::to_string(s.seed) + " has " +
                                  std::to_string(s.views) + " views, n_max is " +
                                  std::to_string(options_.n_max));
        if (s.image_size != config_.image_size || s.patch != config_.patch)
            throw InvalidArgument(
                "BatchSource: scene " + std::to_string(s.seed) + " has image_size/patch " +
                std::to_string(s.image_size) + "/" + std::to_string(s.patch) + ", the model " +
                std::to_string(config_.image_size) + "/" + std::to_string(config_.patch));
    }
}

net::BatchSize BatchSource::size_of(std::int64_t step) const {
    scenes::SplitMix64 rng(scenes::derive_seed(step_seed(options_.seed, step), kShapeStream));
    net::BatchSize s;
    s.B = options_.batch;
    s.N = options_.n_min + static_cast<int>(rng.below(
                               static_cast<std::uint64_t>(options_.n_max - options_.n_min + 1)));
    s.Q = options_.examples.sdf_points();
    s.E = options_.examples.eik_points();
    return s;
}

net::HostBatch BatchSource::batch(std::int64_t step) const {
    const net::BatchSize s = size_of(step);
    const std::uint64_t seed = step_seed(options_.seed, step);
    scenes::SplitMix64 rng(scenes::derive_seed(seed, kExampleStream));
    std::vector<data::Example> examples;
    std::vector<int> t;
    for (int b = 0; b < s.B; ++b) {
        const data::TrainingScene& scene =
            scenes_[static_cast<std::size_t>(rng.below(scenes_.size()))];
        std::vector<int> views;
        if (options_.first_views)
            for (int v = 0; v < s.N; ++v)
                views.push_back(v);
        else if (options_.curriculum_steps > 0)
            views = views_within(scene, s.N, view_spread_limit_deg(options_, step), rng);
        else
            views = data::random_views(scene.views, s.N, rng);
        examples.push_back(data::make_example(scene, views, options_.examples, rng));
        t.push_back(
            static_cast<int>(rng.below(static_cast<std::uint64_t>(config_.diffusion.steps))));
    }
    const int L = (config_.image_size / config_.patch) * (config_.image_size / config_.patch);
    std::vector<float> noise(static_cast<std::size_t>(s.B) * static_cast<std::size_t>(s.N) *
                             static_cast<std::size_t>(L) * 7);
    diffusion::NormalRng normal(scenes::derive_seed(seed, kNoiseStream));
    normal.fill(noise);
    return data::pack_batch(examples, t, noise, config_);
}

} // namespace gcray::train
