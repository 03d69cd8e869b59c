// Everything a training run is made of besides the network's config (issue 9, DESIGN.md
// section 6): data, optimisation, schedule, EMA, validation, checkpoints and the ablation
// switches. Stored as JSON in the run folder and in every checkpoint, so a resumed run is the
// same run.
#pragma once

#include "model/data/example.hpp"
#include "model/net/config.hpp"

#include <cstdint>
#include <string>
#include <vector>

namespace gcray::train {

struct TrainOptions {
    // Data: pre-rendered splits under data_dir/train and data_dir/val (io/training_shards.hpp),
    // rendered on the first run. Validation seeds start at val_first_seed, far from training's.
    std::string data_dir = "/var/tmp/gcray-data";
    int train_scenes = 20000;
    int val_scenes = 64;
    std::uint64_t val_first_seed = 1000000000ull;
    int render_size = 96;          // renders are cut down to the model's image_size by the crop
    int scene_views = 8;           // views rendered per scene; subsets of N <= this are drawn
    bool solid_textures = true;    // false: every object one uniform albedo (the study arm)
    data::ExampleOptions examples; // cube_bound is always the config's triplane.bound

    // Optimisation: AdamW, linear warmup then cosine decay to min_lr_ratio * lr at `steps`.
    std::uint64_t seed = 0; // initialisation and every batch (batch k depends on seed and k only)
    int batch = 8;
    int n_min = 2, n_max = 8; // N uniform per batch
    bool first_views = false; // views 0..N-1 in order instead of a random subset (overfit checks)
    // Curriculum over the views' angular spread: for the first curriculum_steps steps the other
    // views of an example lie within a limit of its first view (the angle between the cameras'
    // directions from the object centre), growing linearly from curriculum_start_deg to 180.
    // 0 steps: no curriculum (any subset).
    int curriculum_steps = 0;
    double curriculum_start_deg = 45.0;
    int steps = 60000;
    int warmup_steps = 1000;
    float lr = 3e-4f;
    float min_lr_ratio = 0.05f;
    float weight_decay = 0.01f;
    float max_grad_norm = 1.0f;
    float ema_decay = 0.999f; // EMA of the weights, used for validation and shipping
    // A run that starts from trained weights instead of random ones (a long run whose folder was
    // lost, continued from the committed weights/): parameters and EMA from init_from, the step
    // (so the schedule and the data order) from init_step, the training time from init_time_s.
    // AdamW's moments start at zero and its bias correction counts from init_step.
    std::string init_from;
    std::int64_t init_step = 0;
    double init_time_s = 0;

    // Side work.
    int log_every = 25;             // steps per JSON-lines record and progress update
    int validate_every = 2000;      // steps; 0 = never
    double checkpoint_minutes = 10; // wall time between checkpoints
    int keep_last = 3;              // checkpoints kept
    double hours = 0;               // total training wall time budget across resumes; 0 = none
    // A step budget: stop cleanly at this step while the schedule still ends at `steps` (an
    // ablation trained exactly as far as the checkpoint it is compared with); 0 = none.
    std::int64_t stop_at_step = 0;

    // Validation (train/validation.hpp).
    std::vector<int> val_views{2, 4, 8};
    int val_sampler_steps = 20; // DDIM steps
    int val_surface_scenes = 16;
    int val_grid = 64;

    // Ablations (DESIGN.md section 6); applied to the network config by apply_ablations.
    bool no_sdf_condition = false;
    bool no_surface_loss = false;

    // Throws InvalidArgument naming the field.
    void validate() const;
};

// The example options of a run with this config: the uniform samples fill the triplane's cube.
data::ExampleOptions example_options(const TrainOptions& options, const net::ModelConfig& config);

// The config the run trains: `config` with the ablation switches applied.
net::ModelConfig apply_ablations(net::ModelConfig config, const TrainOptions& options);

std::string options_to_json(const TrainOptions& options);
// Unknown keys are errors (a typo must not silently train something else); `source` names the
// file in errors.
TrainOptions options_from_json(const std::string& json, const std::string& source);

// The learning rate of 1-based step `step`.
float learning_rate(const TrainOptions& options, int step);

} // namespace gcray::train
