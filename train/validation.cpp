// Validation on the held-out split: sampler -> rays -> cameras -> eval metrics (validation.hpp).
#include "train/validation.hpp"

#include "io/sdf_mesh.hpp"
#include "model/diffusion/sampler.hpp"
#include "model/eval/evaluation.hpp"
#include "model/eval/pose_sources.hpp"
#include "model/infer/cameras_from_rays.hpp"
#include "model/infer/procedural_truth.hpp"
#include "model/infer/sdf_grid_evaluator.hpp"
#include "model/infer/surface_scores.hpp"
#include "model/scenes/random.hpp"
#include "runtime/error.hpp"
#include "train/data_splits.hpp"
#include "train/stop_signal.hpp"

#include <algorithm>
#include <iostream>
#include <iterator>
#include <memory>
#include <optional>
#include <utility>
#include <vector>

namespace gcray::train {

namespace {

// Lattice of the GT meshes: fine enough that CSG edges round off by less than F@0.01's radius.
constexpr int kGtMeshResolution = 96;
// Timesteps of the held-out losses (of T = 100: little, half and nearly all noise).
constexpr int kLossTimesteps[] = {10, 50, 90};

// The principal points of the subset's crops (known without any pose: each crop box moves the
// renders' image centre), for the focal-only camera fit.
std::vector<Eigen::Vector2d> principal_points(const data::TrainingScene& scene,
                                              const std::vector<int>& views) {
    std::vector<Eigen::Vector2d> out;
    for (const int v : views) {
        const Eigen::Matrix3d& K = scene.cameras[static_cast<std::size_t>(v)].K;
        out.emplace_back(K(0, 2), K(1, 2));
    }
    return out;
}

// Pair rotation errors of one N over its subsets, for the accuracy at 30 degrees and the median.
struct RotationTally {
    std::vector<double> errors;
    void add(const eval::PartialScores& p) {
        errors.insert(errors.end(), p.rotation_errors_deg.begin(), p.rotation_errors_deg.end());
    }
    void fill(ValAtN& v) {
        if (errors.empty())
            return;
        const RotationSummary s = summarize_rotation_errors(std::move(errors));
        v.rotation_30 = s.acc_30;
        v.rotation_median_deg = s.median_deg;
    }
};

} // namespace

eval::PartialScores score_rays(const std::vector<float>& rays, const data::TrainingScene& scene,
                               const data::Example& example, int S) {
    infer::CameraFromRaysOptions co;
    co.principal_points = principal_points(scene, example.view_ids);
    const infer::CamerasFromRays predicted =
        infer::cameras_from_rays(rays, example.views, S, scene.image_size, co);
    return eval::score_with_failures(predicted.cameras, example.cameras,
                                     example.to_normalized.apply(Eigen::Vector3d::Zero()));
}

std::vector<int> validation_views(const data::TrainingScene& scene, int n) {
    scenes::SplitMix64 rng(
        scenes::derive_seed(scene.seed, 0x76616cull + static_cast<std::uint64_t>(n)));
    return data::random_views(scene.views, n, rng);
}

// The validation, the floor, the image-blind loss and the diagnosis all score these same
// subsets.
data::Example validation_example(const data::TrainingScene& scene, int n,
                                 const data::ExampleOptions& options) {
    scenes::SplitMix64 rng(scenes::derive_seed(scene.seed, 7));
    return data::make_example(scene, validation_views(scene, n), options, rng);
}

data::ExampleOptions fewest_samples() {
    data::ExampleOptions eo;
    eo.sdf_near = eo.eik_near = 1;
    eo.sdf_uniform = eo.eik_uniform = 0;
    return eo;
}

ValRecord validate_scenes(Context& ctx, net::GCRayNet& net,
                          const std::vector<data::TrainingScene>& scenes,
                          const std::vector<geom::TriangleMesh>& surface,
                          const TrainOptions& options) {
    const net::ModelConfig& c = net.config();
    const int S = c.image_size / c.patch, L = S * S;
    const int max_b = net.limits().batch;
    const data::ExampleOptions eo = example_options(options, c);
    ValRecord record;
    // Surfaces: at the middle N of val_views, for the scenes whose GT meshes were given.
    const int surface_n = options.val_views[options.val_views.size() / 2];
    infer::SdfGridEvaluator grid(ctx, options.val_grid, c.triplane.bound);
    double sdf_l1 = 0, f05 = 0, f01 = 0, chamfer = 0;
    double loss_diff = 0, loss_sdf = 0, loss_weight = 0;
    std::vector<double> loss_diff_t(std::size(kLossTimesteps), 0.0);
    int surfaces = 0;
    for (const int n : options.val_views) {
        if (n > c.max_views || scenes.empty() || n > scenes.front().views)
            continue; // the network takes no more views, or the scenes have fewer
        int subsets = 0;
        double rot = 0, trans = 0, centre = 0;
        RotationTally tally;
        for (std::size_t first = 0; first < scenes.size();
             first += static_cast<std::size_t>(max_b)) {
            if (stop_requested())
                return record;
            const std::size_t count =
                std::min(scenes.size() - first, static_cast<std::size_t>(max_b));
            std::vector<data::Example> examples;
            for (std::size_t k = 0; k < count; ++k) {
                examples.push_back(validation_example(scenes[first + k], n, eo));
            }
            // Held-out losses at fixed timesteps and noise: a smoother signal than accuracies
            // early in a run (and the one that shows over- or under-fitting).
            if (n == surface_n) {
                std::vector<float> noise(count * static_cast<std::size_t>(n * L) * 7);
                std::size_t t_index = 0;
                for (const int t_fixed : kLossTimesteps) {
                    diffusion::NormalRng normal(
                        scenes::derive_seed(first, 0x4c4f5353ull + t_fixed));
                    normal.fill(noise);
                    const int t_val = std::min(t_fixed, c.diffusion.steps - 1);
                    const net::HostBatch lb =
                        data::pack_batch(examples, std::vector<int>(count, t_val), noise, c);
                    net::upload_batch(ctx, net.inputs(lb.size), lb);
                    net.forward(ctx, lb.size);
                    std::vector<float> l(net::kLossCount);
                    ctx.read(net.losses(), l.data(), l.size() * sizeof(float));
                    loss_diff += l[net::kLossDiff] * static_cast<double>(count);
                    loss_diff_t[t_index] += l[net::kLossDiff] * static_cast<double>(count);
                    ++t_index;
                    loss_sdf += l[net::kLossSdf] * static_cast<double>(count);
                    loss_weight += static_cast<double>(count);
                }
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
            // The surface of the first scenes at the surface N, from the planes of this encode.
            for (std::size_t k = 0; n == surface_n && k < count; ++k) {
                const std::size_t i = first + k;
                if (i >= surface.size())
                    break;
                const std::vector<float> values =
                    grid.evaluate(ctx, net, batch.size, static_cast<int>(k));
                const geom::SimilarityTransform& T = examples[k].to_normalized;
                sdf_l1 += infer::sdf_l1(values, infer::procedural_sdf_grid(scenes[i].object, T,
                                                                           grid.resolution(),
                                                                           grid.bound()));
                infer::SurfaceScoreOptions so2;
                so2.samples = 20000;
                const metrics::SurfaceScores sc =
                    io::score_sdf_grid(values, grid.resolution(), grid.bound(), surface[i], T, so2);
                f05 += sc.f_scores[0].f;
                f01 += sc.f_scores[1].f;
                chamfer += sc.chamfer_l1;
                ++surfaces;
            }
            for (std::size_t k = 0; k < count; ++k) {
                const data::Example& ex = examples[k];
                const std::size_t stride = static_cast<std::size_t>(n * L) * 7;
                const std::vector<float> one(rays.begin() + static_cast<std::ptrdiff_t>(k * stride),
                                             rays.begin() +
                                                 static_cast<std::ptrdiff_t>((k + 1) * stride));
                const eval::PartialScores p = score_rays(one, scenes[first + k], ex, S);
                tally.add(p);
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
        tally.fill(v);
        record.per_n.push_back(v);
    }
    if (loss_weight > 0) {
        record.loss_diff = loss_diff / loss_weight;
        record.loss_sdf = loss_sdf / loss_weight;
        // Each timestep's share of the weight is a third of the total.
        for (std::size_t i = 0; i < loss_diff_t.size(); ++i)
            record.loss_diff_t.push_back(
                {kLossTimesteps[i],
                 loss_diff_t[i] * static_cast<double>(loss_diff_t.size()) / loss_weight});
    }
    if (surfaces > 0) {
        record.sdf_l1 = sdf_l1 / surfaces;
        record.f_score_05 = f05 / surfaces;
        record.f_score_01 = f01 / surfaces;
        record.chamfer_l1 = chamfer / surfaces;
    }
    return record;
}

eval::PartialScores floor_example_scores(eval::FloorPoseSource& floor, const data::Example& ex) {
    eval::EvalScene es;
    es.cameras = ex.cameras; // only sizes and K are read
    std::vector<int> order(static_cast<std::size_t>(ex.views));
    for (int i = 0; i < ex.views; ++i)
        order[static_cast<std::size_t>(i)] = i;
    const eval::Prediction p = floor.predict(es, order, 0, false);
    return eval::score_with_failures(p.cameras, ex.cameras,
                                     ex.to_normalized.apply(Eigen::Vector3d::Zero()));
}

ValRecord floor_scores(const std::vector<data::TrainingScene>& scenes, const TrainOptions& options,
                       int max_views) {
    eval::FloorPoseSource floor;
    ValRecord record;
    for (const int n : options.val_views) {
        if (n > max_views || scenes.empty() || n > scenes.front().views)
            continue;
        ValAtN v;
        v.n = n;
        RotationTally tally;
        for (const data::TrainingScene& scene : scenes) {
            const eval::PartialScores sc =
                floor_example_scores(floor, validation_example(scene, n, fewest_samples()));
            tally.add(sc);
            v.rotation += sc.rotation_accuracy();
            v.translation += sc.translation_accuracy();
            v.centre += sc.centre_accuracy();
            ++v.subsets;
        }
        tally.fill(v);
        v.rotation /= v.subsets;
        v.translation /= v.subsets;
        v.centre /= v.subsets;
        record.per_n.push_back(v);
    }
    return record;
}

BlindLoss blind_loss_diff(const std::vector<data::TrainingScene>& scenes, int n) {
    BlindLoss out;
    if (scenes.empty() || n < 1 || n > scenes.front().views)
        return out;
    // Per (view 0 or a later view, token, component): sums for the mean and the variance. Later
    // views are exchangeable (random subsets in random order), so they share one mean.
    const int L = scenes.front().rays_per_view();
    const std::size_t cells = static_cast<std::size_t>(2 * L) * 7;
    std::vector<double> sum(cells, 0.0), sum_sq(cells, 0.0), count(cells, 0.0);
    const std::size_t per_view = static_cast<std::size_t>(L);
    for (const data::TrainingScene& scene : scenes) {
        const data::Example ex = validation_example(scene, n, fewest_samples());
        for (std::size_t i = 0; i < ex.rays.size(); ++i) {
            const std::size_t token = i / 7, view = token / per_view;
            const std::size_t position = (view == 0 ? 0 : per_view) + token % per_view;
            const std::size_t cell = position * 7 + i % 7;
            sum[cell] += ex.rays[i];
            sum_sq[cell] += static_cast<double>(ex.rays[i]) * ex.rays[i];
            count[cell] += 1;
        }
    }
    // Mean squared deviation from the cell's mean, weighted by how many elements each cell holds,
    // which is L_diff's plain average over [M, 7].
    // Components 0-2 are v, 3-5 m, 6 the depth d.
    double squared[3] = {0, 0, 0}, elements[3] = {0, 0, 0};
    for (std::size_t c = 0; c < cells; ++c) {
        const int group = c % 7 < 3 ? 0 : c % 7 < 6 ? 1 : 2;
        squared[group] += sum_sq[c] - (count[c] > 0 ? sum[c] * sum[c] / count[c] : 0.0);
        elements[group] += count[c];
    }
    out.total = (squared[0] + squared[1] + squared[2]) / (elements[0] + elements[1] + elements[2]);
    out.direction = squared[0] / elements[0];
    out.moment = squared[1] / elements[1];
    out.depth = squared[2] / elements[2];
    return out;
}

ValidateFn make_validation(Context& ctx, const net::ModelConfig& config,
                           const TrainOptions& options) {
    struct Held {
        io::TrainingData data;
        std::vector<geom::TriangleMesh> meshes; // GT of the first val_surface_scenes scenes
    };
    auto held = std::make_shared<Held>();
    held->data = load_split(ctx, options, config, "val", std::cerr);
    const std::size_t count =
        std::min(held->data.scenes.size(), static_cast<std::size_t>(options.val_surface_scenes));
    for (std::size_t i = 0; i < count; ++i)
        held->meshes.push_back(io::procedural_mesh(held->data.scenes[i].object, kGtMeshResolution));
    // The floor on the same subsets, for reading the curves.
    const ValRecord floor = floor_scores(held->data.scenes, options, config.max_views);
    std::cerr << "val: " << held->data.scenes.size() << " held-out scenes; floor (training rig's "
              << "mean relative pose):";
    for (const ValAtN& v : floor.per_n)
        std::cerr << " N=" << v.n << " rot@15 " << v.rotation << " rot@30 " << v.rotation_30
                  << " median " << v.rotation_median_deg << " deg trans@0.1 " << v.translation;
    const int loss_n = options.val_views[options.val_views.size() / 2];
    std::cerr << "; image-blind L_diff (each ray at its position's held-out mean, x0) at N="
              << loss_n << " ";
    const BlindLoss blind = blind_loss_diff(held->data.scenes, loss_n);
    std::cerr << blind.total << " (per element: v " << blind.direction << ", m " << blind.moment
              << ", d " << blind.depth << ")\n";
    return [held, options](Context& c, net::GCRayNet& net) {
        return validate_scenes(c, net, held->data.scenes, held->meshes, options);
    };
}

} // namespace gcray::train
