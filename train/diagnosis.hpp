// Where a trained model's poses fail (issue 9: a plateau below target must be explained), on the
// validation split and its fixed subsets (validation.hpp), for each N:
//   * "GT rays": the true rays through the rays -> cameras step, the ceiling of every row;
//   * "x0 from GT at t": the network's one-step R̂_0 from the GT rays noised to t. At t = 99
//     x_t holds almost nothing, so this is what the images alone give; at small t, what the
//     network does with a nearly right iterate.
//   * "DDIM K from GT at t": the deterministic sampler started there (does the sampler keep what
//     one step knows, or drift?).
//   * "DDIM K" and "DDPM T" from pure noise: what validation and eval report (K = 1 is the
//     network's one-step R̂_0 from noise, a regression of the rays on the images).
//   * "floor": every camera at the training rig's mean relative pose (no image).
// Each row's pair rotation errors (a missing camera counts 180 degrees) are summarised as
// acc@15, acc@30 and the median, over all pairs and by group: the angle between the pair's two
// GT cameras, and the object's kind (solid texture or uniform albedo; CSG part count).
#pragma once

#include "io/training_shards.hpp"
#include "model/net/gcray_net.hpp"
#include "train/options.hpp"
#include "train/validation.hpp"

#include <nlohmann/json_fwd.hpp>

#include <string>
#include <vector>

namespace gcray::train {

struct DiagnosisOptions {
    std::vector<int> one_step_t{10, 30, 50, 70, 90, 99}; // "x0 from GT at t" rows
    std::vector<int> ddim_from_t{50, 90};                // "DDIM K from GT at t" rows
    // "DDIM K" rows from noise; the first K also for the rows from GT (20: validation's).
    std::vector<int> ddim_steps{20, 5, 1};
    bool ddpm = true;       // the "DDPM T" row (T network calls)
    std::uint64_t seed = 0; // the noise of every row
};

// One row (a way of predicting) at one N and one group of pairs.
struct DiagnosisCell {
    std::string row, group;
    int n = 0;
    RotationSummary rotation;
};

struct Diagnosis {
    std::vector<std::string> rows, groups; // in the order they were made
    std::vector<int> ns;
    std::vector<DiagnosisCell> cells;
    const DiagnosisCell* find(const std::string& row, const std::string& group, int n) const;
};

// The group of a pair whose GT cameras are `angle_deg` apart: "pair angle 0-45", "45-90",
// "90-135" or "135-180".
std::string pair_angle_group(double angle_deg);

// The scene's object kind groups: "textured" or "uniform", and "N parts".
std::vector<std::string> object_groups(const data::TrainingScene& scene);

// Runs every row on `scenes` at options.val_views (N above the network's or the scenes' views
// skipped). The network must hold trained weights and limits for options.batch scenes of up to
// its max_views; `progress` gets one line per N.
Diagnosis diagnose(Context& ctx, net::GCRayNet& net, const std::vector<data::TrainingScene>& scenes,
                   const TrainOptions& options, const DiagnosisOptions& diagnosis,
                   std::ostream& progress);

// Markdown: one table of every row over all pairs (columns N), then one per row of interest
// (the sampler from noise, one step at the last t, the floor) by group.
std::string diagnosis_markdown(const Diagnosis& d);
nlohmann::json diagnosis_json(const Diagnosis& d);

} // namespace gcray::train
