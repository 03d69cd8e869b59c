// TrainOptions: checks, JSON, the ablations and the learning-rate schedule (options.hpp).
#include "train/options.hpp"

#include "runtime/error.hpp"

#include <nlohmann/json.hpp>

#include <cmath>
#include <set>

namespace gcray::train {

namespace {

using json = nlohmann::json;

// Every field once, by name: the JSON writer and reader both walk this list, so they cannot
// disagree about a name.
template <class Options, class Visit>
void visit_fields(Options& o, Visit&& f) {
    f("data_dir", o.data_dir);
    f("train_scenes", o.train_scenes);
    f("val_scenes", o.val_scenes);
    f("val_first_seed", o.val_first_seed);
    f("render_size", o.render_size);
    f("scene_views", o.scene_views);
    f("solid_textures", o.solid_textures);
    f("examples.sdf_near", o.examples.sdf_near);
    f("examples.sdf_uniform", o.examples.sdf_uniform);
    f("examples.eik_near", o.examples.eik_near);
    f("examples.eik_uniform", o.examples.eik_uniform);
    f("examples.eik_jitter", o.examples.eik_jitter);
    f("seed", o.seed);
    f("batch", o.batch);
    f("n_min", o.n_min);
    f("n_max", o.n_max);
    f("first_views", o.first_views);
    f("curriculum_steps", o.curriculum_steps);
    f("curriculum_start_deg", o.curriculum_start_deg);
    f("steps", o.steps);
    f("warmup_steps", o.warmup_steps);
    f("lr", o.lr);
    f("min_lr_ratio", o.min_lr_ratio);
    f("weight_decay", o.weight_decay);
    f("max_grad_norm", o.max_grad_norm);
    f("ema_decay", o.ema_decay);
    f("init_from", o.init_from);
    f("init_step", o.init_step);
    f("init_time_s", o.init_time_s);
    f("log_every", o.log_every);
    f("validate_every", o.validate_every);
    f("checkpoint_minutes", o.checkpoint_minutes);
    f("keep_last", o.keep_last);
    f("hours", o.hours);
    f("stop_at_step", o.stop_at_step);
    f("val_views", o.val_views);
    f("val_sampler_steps", o.val_sampler_steps);
    f("val_surface_scenes", o.val_surface_scenes);
    f("val_grid", o.val_grid);
    f("no_sdf_condition", o.no_sdf_condition);
    f("no_surface_loss", o.no_surface_loss);
}

void require(bool ok, const std::string& what) {
    if (!ok)
        throw InvalidArgument("training options: " + what);
}

} // namespace

void TrainOptions::validate() const {
    require(!data_dir.empty(), "data_dir is empty");
    require(train_scenes >= 1 && val_scenes >= 1, "train_scenes and val_scenes must be >= 1");
    require(val_first_seed >= static_cast<std::uint64_t>(train_scenes),
            "val_first_seed must lie beyond the training seeds [0, train_scenes)");
    require(render_size >= 64, "render_size must be >= 64");
    examples.validate();
    require(batch >= 1 && batch <= 64, "batch must be in [1, 64]");
    require(n_min >= 2 && n_max <= 8 && n_min <= n_max, "need 2 <= n_min <= n_max <= 8");
    require(scene_views >= n_max && scene_views <= 8, "scene_views must be in [n_max, 8]");
    require(curriculum_steps >= 0 && curriculum_start_deg > 0 && curriculum_start_deg <= 180,
            "curriculum_steps must be >= 0 and curriculum_start_deg in (0, 180]");
    require(steps >= 1 && warmup_steps >= 0, "steps must be >= 1 and warmup_steps >= 0");
    require(std::isfinite(lr) && lr > 0, "lr must be > 0");
    require(min_lr_ratio >= 0 && min_lr_ratio <= 1, "min_lr_ratio must be in [0, 1]");
    require(weight_decay >= 0 && std::isfinite(max_grad_norm), "bad weight_decay/max_grad_norm");
    require(ema_decay >= 0 && ema_decay < 1, "ema_decay must be in [0, 1)");
    require(init_step >= 0 && init_step < steps && init_time_s >= 0,
            "init_step must be in [0, steps) and init_time_s >= 0");
    require(!init_from.empty() || (init_step == 0 && init_time_s == 0),
            "init_step and init_time_s need init_from");
    require(log_every >= 1 && validate_every >= 0 && keep_last >= 1,
            "log_every and keep_last must be >= 1, validate_every >= 0");
    require(checkpoint_minutes > 0 && hours >= 0, "checkpoint_minutes must be > 0, hours >= 0");
    require(stop_at_step >= 0 && stop_at_step <= steps, "stop_at_step must be in [0, steps]");
    require(!val_views.empty(), "val_views is empty");
    for (const int n : val_views)
        require(n >= 2 && n <= 8, "val_views must be in [2, 8]");
    require(val_sampler_steps >= 1 && val_surface_scenes >= 0 && val_grid >= 8,
            "val_sampler_steps >= 1, val_surface_scenes >= 0, val_grid >= 8");
}

data::ExampleOptions example_options(const TrainOptions& options, const net::ModelConfig& config) {
    data::ExampleOptions e = options.examples;
    e.cube_bound = config.triplane.bound;
    return e;
}

net::ModelConfig apply_ablations(net::ModelConfig config, const TrainOptions& options) {
    if (options.no_sdf_condition)
        config.denoiser.sdf_condition = false;
    if (options.no_surface_loss)
        config.loss.lambda_surf = 0.0f;
    return config;
}

std::string options_to_json(const TrainOptions& options) {
    json j = json::object();
    TrainOptions copy = options;
    visit_fields(copy, [&](const char* name, auto& value) { j[name] = value; });
    return j.dump(2);
}

TrainOptions options_from_json(const std::string& text, const std::string& source) {
    json j;
    try {
        j = json::parse(text);
    } catch (const json::exception& e) {
        throw InvalidArgument(source + ": malformed JSON: " + e.what());
    }
    if (!j.is_object())
        throw InvalidArgument(source + ": training options must be a JSON object");
    TrainOptions o;
    std::set<std::string> known;
    visit_fields(o, [&](const char* name, auto& value) {
        known.insert(name);
        const auto it = j.find(name);
        if (it == j.end())
            return; // absent: the default
        try {
            value = it->template get<std::decay_t<decltype(value)>>();
        } catch (const json::exception&) {
            throw InvalidArgument(source + ": training option \"" + name +
                                  "\" has the wrong type (" + it->dump() + ")");
        }
    });
    for (auto it = j.begin(); it != j.end(); ++it)
        if (!known.count(it.key()))
            throw InvalidArgument(source + ": unknown training option \"" + it.key() + "\"");
    o.validate();
    return o;
}

float learning_rate(const TrainOptions& o, int step) {
    if (o.warmup_steps > 0 && step <= o.warmup_steps)
        return o.lr * static_cast<float>(step) / static_cast<float>(o.warmup_steps);
    const int span = std::max(1, o.steps - o.warmup_steps);
    const double progress =
        std::min(1.0, static_cast<double>(step - o.warmup_steps) / static_cast<double>(span));
    const double cosine = 0.5 * (1.0 + std::cos(M_PI * progress));
    return static_cast<float>(o.lr * (o.min_lr_ratio + (1.0 - o.min_lr_ratio) * cosine));
}

} // namespace gcray::train
