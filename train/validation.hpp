// Validation while training (issue 9 item 4): on a fixed held-out split (seeds disjoint from
// training's), for each N of val_views, one fixed view subset per scene; the sampler (DDIM,
// val_sampler_steps) turns the images into rays, the rays into cameras, and the cameras are
// scored by the same functions `gcray eval` uses (eval::score_with_failures: rotation acc@15,
// translation acc@0.1, aligned centre acc@0.1). For the first val_surface_scenes scenes at the
// middle N: the SDF's L1 error at the held-out samples and the F-score of its mesh.
#pragma once

#include "io/training_shards.hpp"
#include "model/eval/evaluation.hpp"
#include "model/eval/pose_sources.hpp"
#include "train/trainer.hpp"

#include <vector>

namespace gcray::train {

// The scores of one example's predicted rays [N S^2, 7]: cameras by the focal-only fit with the
// crops' principal points, then eval::score_with_failures against the example's GT cameras.
eval::PartialScores score_rays(const std::vector<float>& rays, const data::TrainingScene& scene,
                               const data::Example& example, int S);

// The pair-error summary validation and the diagnosis report (model/eval/evaluation.hpp).
using eval::RotationSummary;
using eval::summarize_rotation_errors;

// The fixed subset of a validation scene for N views.
std::vector<int> validation_views(const data::TrainingScene& scene, int n);

// The example of that subset (its SDF samples drawn from a seed fixed by the scene).
data::Example validation_example(const data::TrainingScene& scene, int n,
                                 const data::ExampleOptions& options);

// Example options for uses that read only the cameras or rays: the fewest SDF samples.
data::ExampleOptions fewest_samples();

// Loads (rendering on first use) the validation split of the run and returns the validation.
ValidateFn make_validation(Context& ctx, const net::ModelConfig& config,
                           const TrainOptions& options);

// The validation on given scenes (tests, tools); `surface` holds the world-frame GT meshes of
// the first scenes, whose surfaces are scored (fewer or none: fewer surface scores).
ValRecord validate_scenes(Context& ctx, net::GCRayNet& net,
                          const std::vector<data::TrainingScene>& scenes,
                          const std::vector<geom::TriangleMesh>& surface,
                          const TrainOptions& options);

// The floor's prediction for one example (its cameras in subset order), scored.
eval::PartialScores floor_example_scores(eval::FloorPoseSource& floor, const data::Example& ex);

// The floor of DESIGN.md section 9 (every camera at the training rig's mean relative pose) on
// the validation subsets: what accuracy means nothing was learned.
ValRecord floor_scores(const std::vector<data::TrainingScene>& scenes, const TrainOptions& options,
                       int max_views);

// What L_diff (x0 target) an image-blind predictor reaches on the validation subsets of N
// views: every ray at its position's mean over the held-out set (view 0 apart from the rest).
// The loss at high t, where x_t holds almost nothing, is read against it. All -1 when there is no
// subset of N views. Also per element of each part of the ray (v, m, d).
struct BlindLoss {
    double total = -1, direction = -1, moment = -1, depth = -1;
};
BlindLoss blind_loss_diff(const std::vector<data::TrainingScene>& scenes, int n);

} // namespace gcray::train
