// The training loop of `gcray train` (issue 9, DESIGN.md section 6): data preparation on the
// first run, batches built one step ahead on a second thread, AdamW with warmup and cosine decay
// and device-side clipping, an EMA of the weights, validation every K steps on the EMA weights,
// JSON-lines logs and a curves PNG, checkpoints every few minutes and on SIGINT / SIGTERM, and
// exact resumption from the last checkpoint.
//
// Run folder:  options.json  config.json  log.jsonl  curves.png  weights.safetensors (EMA)
//              checkpoints/step_XXXXXXXX.safetensors (the last keep_last)
#pragma once

#include "model/net/gcray_net.hpp"
#include "train/options.hpp"
#include "train/run_log.hpp"

#include <cstdint>
#include <filesystem>
#include <functional>
#include <iosfwd>
#include <string>
#include <vector>

namespace gcray::train {

// Validation of the network as it stands (EMA weights swapped in by the trainer).
using ValidateFn = std::function<ValRecord(Context& ctx, net::GCRayNet& net)>;

struct TrainerSetup {
    std::filesystem::path run_dir;
    net::ModelConfig config; // before the ablations; ignored on resume (the checkpoint's is used)
    TrainOptions options;    // ignored on resume (the run's options.json is used) except hours
    bool resume = false;
    double resume_hours = -1;              // >= 0: replaces the stored budget on resume
    std::int64_t resume_stop_at_step = -1; // >= 0: replaces the stored step budget on resume
    bool progress_bar = false;   // one rewritten line on a terminal; plain lines otherwise
    std::ostream* out = nullptr; // progress and messages (stderr when null)
    // Called after every step with the step number and its losses [kLossCount] (tests, tools).
    std::function<void(std::int64_t step, const std::vector<float>& losses)> on_step;
    // Builds the validation for the run's held-out scenes; null: no validation.
    std::function<ValidateFn(Context& ctx, const net::ModelConfig& config,
                             const TrainOptions& options)>
        make_validation;
};

enum class TrainOutcome { finished, budget, step_budget, stopped };

struct TrainResult {
    TrainOutcome outcome = TrainOutcome::finished;
    std::int64_t step = 0;  // steps completed
    std::string checkpoint; // the last checkpoint written
    double time_s = 0;      // training wall time across resumes
};

// Throws InvalidArgument for a bad setup (a fresh run into a folder that holds one, nothing to
// resume, a corrupt checkpoint, a loss that became NaN: the message says which step).
TrainResult run_training(Context& ctx, const TrainerSetup& setup);

// The network's batch limits a run with these options needs (batch, SDF and eikonal points):
// the trainer and `gcray train --validate` size the network the same way.
net::Limits training_limits(const TrainOptions& options);

} // namespace gcray::train
