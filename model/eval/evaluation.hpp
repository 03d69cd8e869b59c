// The evaluation protocol of DESIGN.md section 9 (`gcray eval`): for each scene and each N a
// fixed, seeded set of ordered view subsets; every pose source predicts cameras for each subset;
// each prediction is scored with the pose metrics (model/metrics/pose_metrics.hpp, paper
// thresholds, the metrics' default scene centres) and the scores are averaged per method and N.
//
// Subsets: subset 0 of each N is views 0, 1, ..., N-1 in order (so it always holds view 0, and a
// run with one subset is "the first N images"); subset k >= 1 is the first N views of a seeded
// Fisher-Yates shuffle of all views, fixed by (seed, scene name, N, k). Subsets may repeat the
// same set in another order. The first view of a subset defines the normalised frame. N larger
// than a scene's view count is skipped for that scene.
//
// Unregistered views (score_with_failures) are failures, never dropped: a pair with an
// unregistered view is a rotation miss, an unregistered camera is a translation and an aligned-
// centre miss, and with fewer than two registered cameras everything misses.
//
// Surfaces: a prediction with a mesh, on a scene with a GT surface, is scored by
// infer::score_surface (the predicted mesh in its own normalised frame against the GT moved into
// the subset's GT normalised frame, both scaled to fit the GT into [-0.5, 0.5]^3; CD-L1, HD, NC,
// F@0.05, F@0.01). An empty predicted mesh is a miss: F-scores and NC 0, and it is counted apart
// from the distance means, which would otherwise be infinite. A source that predicts meshes but
// failed or threw on a subset scores as an empty mesh there.
#pragma once

#include "model/eval/pose_sources.hpp"
#include "model/geometry/camera.hpp"

#include <Eigen/Core>

#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace gcray::eval {

struct PartialScores {
    int views = 0;      // N
    int registered = 0; // cameras predicted
    // hits / total for each metric; totals are N(N-1) ordered pairs, N-1 cameras other than the
    // frame camera, N cameras.
    int rotation_hits = 0, rotation_total = 0;
    int translation_hits = 0, translation_total = 0;
    int centre_hits = 0, centre_total = 0;
    // The angle of every ordered pair i != j in degrees, 180 for a pair with a camera missing
    // (rotation_total of them, at rotation_pair_index(i, j, N)): for accuracies at other
    // thresholds, medians and breakdowns by pair, smoother signals than acc@15 while a model is
    // far from it.
    std::vector<double> rotation_errors_deg;
    double rotation_accuracy() const;
    double translation_accuracy() const;
    double centre_accuracy() const;
};

// Pair rotation errors (degrees) summarised: acc@15, acc@30 and the upper median (the element at
// size / 2); all zero for none.
struct RotationSummary {
    int pairs = 0;
    double acc_15 = 0, acc_30 = 0, median_deg = 0;
};
RotationSummary summarize_rotation_errors(std::vector<double> errors);

// Scores a prediction in which some cameras may be missing (nullopt), against the ground truth of
// the same subset in the same order. The registered cameras are scored with
// metrics::rotation_accuracy, metrics::translation_accuracy (frame = the first registered camera
// in both sets; GT centre `gt_centre`, predicted centre the least-squares point nearest the
// predicted axes) and a Umeyama alignment of the registered centres, with the scene scale of all
// N GT centres. With every camera registered this equals metrics::pose_scores. Thresholds are
// the paper's: 15 degrees, 0.1, 0.1. Throws InvalidArgument for sizes that differ, N < 2, or
// unusable ground truth.
// Where the ordered pair (i, j), i != j, of N views sits in PartialScores::rotation_errors_deg:
// row-major over i, then j, with the diagonal left out.
inline std::size_t rotation_pair_index(int i, int j, int n) {
    return static_cast<std::size_t>(i * (n - 1) + (j < i ? j : j - 1));
}

PartialScores score_with_failures(const std::vector<std::optional<geom::Camera>>& predicted,
                                  const std::vector<geom::Camera>& ground_truth,
                                  const std::optional<Eigen::Vector3d>& gt_centre);

// The ordered view subsets of one scene and N (see the top of this file). Throws InvalidArgument
// when n < 2, n > num_views or count < 1.
std::vector<std::vector<int>> view_subsets(int num_views, int n, int count, std::uint64_t seed,
                                           const std::string& scene_name);

// The seed given to a pose source for one subset.
std::uint64_t subset_seed(std::uint64_t seed, const std::string& scene_name, int n, int subset);

struct EvalOptions {
    int n_min = 2, n_max = 8;
    int subsets = 5; // per scene and N
    std::uint64_t seed = 0;
    // Called after each scene and method with a one-line summary (progress on stderr).
    std::function<void(const std::string&)> progress;
    std::size_t surface_samples = 100000; // per mesh, for the surface metrics
    // Surface metrics on the first K subsets of each scene and N only (0: on every subset).
    // Scoring a mesh costs several times a DDIM sampler run, and the surface of one subset says
    // about as much as five; the pose metrics always cover every subset.
    int surface_subsets = 0;
};

struct SubsetResult {
    std::string method, scene;
    int n = 0, subset = 0;
    std::vector<int> views;
    std::string status = "ok"; // the pose source's status; "error" when it threw
    std::string reason;
    int registered = 0;
    double rotation_accuracy = 0.0, translation_accuracy = 0.0, centre_accuracy = 0.0;
    // PartialScores::rotation_errors_deg (N(N-1) angles; empty in reports written before they
    // were kept), for medians and the worst scenes while a method is far from acc@15.
    std::vector<double> rotation_errors_deg;
    double wall_s = 0.0;
    // Surface scores, when the method predicted a mesh and the scene has a GT surface.
    bool surface = false;
    bool surface_empty = false; // the predicted mesh was empty (distances +inf, F 0)
    double chamfer_l1 = 0.0, hausdorff = 0.0, normal_consistency = 0.0;
    double f_score_05 = 0.0, f_score_01 = 0.0;
};

// Means over all subsets of all scenes (each subset weighs the same) for one method and N.
struct Aggregate {
    std::string method;
    int n = 0;
    int subsets = 0;    // subsets scored
    int failed = 0;     // subsets whose prediction failed as a whole
    int cameras = 0;    // cameras asked for
    int registered = 0; // cameras predicted
    double rotation_accuracy = 0.0, translation_accuracy = 0.0, centre_accuracy = 0.0;
    // Over the pairs of all subsets (summarize_rotation_errors); pairs = 0 when a subset lacks
    // its angles (an older report), so a median is never of part of the subsets.
    RotationSummary rotation_pairs;
    // Surfaces: `surfaces` subsets scored, `empty_surfaces` of them with an empty mesh. F-scores
    // and NC are means over all scored subsets (an empty mesh counts 0); CD-L1 and HD over the
    // non-empty ones.
    int surfaces = 0, empty_surfaces = 0;
    double chamfer_l1 = 0.0, hausdorff = 0.0, normal_consistency = 0.0;
    double f_score_05 = 0.0, f_score_01 = 0.0;
};

struct EvalResult {
    std::vector<std::string> methods; // row order
    std::vector<int> ns;              // column order
    std::vector<std::string> scenes;
    int subsets_per_n = 0;
    std::uint64_t seed = 0;
    std::vector<SubsetResult> subsets;
    std::vector<Aggregate> aggregates; // methods x ns, method-major; subsets == 0 where none
    std::vector<std::string> notes;
};

// Runs every method on every subset. A pose source that throws is recorded as a failed subset
// (status "error", the message as reason), never propagated. Throws InvalidArgument for no
// scenes, no methods, a bad N range or subset count.
EvalResult evaluate(const std::vector<EvalScene>& scenes, const std::vector<PoseSource*>& methods,
                    const EvalOptions& options);

// Reports of the same protocol run apart (one method per batch job, or a method added later)
// as one: the methods in the order given, their subsets, aggregates recomputed, notes once each.
// Throws InvalidArgument, naming the report (`names`, e.g. the files), unless every part has the
// same scenes, N, subsets per N and seed, and no method appears twice.
EvalResult merge_results(const std::vector<EvalResult>& parts,
                         const std::vector<std::string>& names);

// The per-(method, N) means of `subsets`, in methods x ns order.
std::vector<Aggregate> aggregate(const std::vector<SubsetResult>& subsets,
                                 const std::vector<std::string>& methods,
                                 const std::vector<int>& ns);

} // namespace gcray::eval
