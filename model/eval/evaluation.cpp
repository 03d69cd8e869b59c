// The evaluation protocol (see evaluation.hpp).
#include "model/eval/evaluation.hpp"

#include "model/geometry/normalize.hpp"
#include "model/infer/surface_scores.hpp"
#include "model/metrics/pose_metrics.hpp"
#include "model/scenes/random.hpp"
#include "runtime/error.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <numeric>

namespace gcray::eval {

namespace {

constexpr double kRotationThresholdDeg = 15.0;
constexpr double kTranslationThreshold = 0.1;
constexpr double kCentreThreshold = 0.1;

double share(int hits, int total) {
    return total > 0 ? static_cast<double>(hits) / static_cast<double>(total) : 0.0;
}

// FNV-1a: a scene's subsets depend on its name, not on where it sits in the dataset.
std::uint64_t name_hash(const std::string& name) {
    std::uint64_t h = 0xCBF29CE484222325ull;
    for (unsigned char c : name) {
        h ^= c;
        h *= 0x100000001B3ull;
    }
    return h;
}

double scene_scale(const std::vector<geom::Camera>& cameras) {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const geom::Camera& c : cameras)
        mean += c.centre();
    mean /= static_cast<double>(cameras.size());
    double scale = 0.0;
    for (const geom::Camera& c : cameras)
        scale = std::max(scale, (c.centre() - mean).norm());
    return scale;
}

} // namespace

double PartialScores::rotation_accuracy() const {
    return share(rotation_hits, rotation_total);
}
double PartialScores::translation_accuracy() const {
    return share(translation_hits, translation_total);
}
double PartialScores::centre_accuracy() const {
    return share(centre_hits, centre_total);
}

PartialScores score_with_failures(const std::vector<std::optional<geom::Camera>>& predicted,
                                  const std::vector<geom::Camera>& ground_truth,
                                  const std::optional<Eigen::Vector3d>& gt_centre) {
    if (predicted.size() != ground_truth.size())
        throw InvalidArgument("score_with_failures: " + std::to_string(predicted.size()) +
                              " predicted cameras for " + std::to_string(ground_truth.size()) +
                              " ground-truth cameras");
    const int n = static_cast<int>(ground_truth.size());
    if (n < 2)
        throw InvalidArgument("score_with_failures: needs at least 2 cameras, got " +
                              std::to_string(n));
    PartialScores s;
    s.views = n;
    s.rotation_total = n * (n - 1);
    s.translation_total = n - 1;
    s.centre_total = n;
    const double scale = scene_scale(ground_truth);
    if (!(scale > 0.0))
        throw InvalidArgument("score_with_failures: the ground-truth camera centres coincide");

    std::vector<geom::Camera> pred, gt;
    std::vector<int> view_of; // the subset position of each registered camera
    for (int i = 0; i < n; ++i)
        if (predicted[static_cast<size_t>(i)]) {
            pred.push_back(*predicted[static_cast<size_t>(i)]);
            gt.push_back(ground_truth[static_cast<size_t>(i)]);
            view_of.push_back(i);
        }
    s.registered = static_cast<int>(pred.size());
    s.rotation_errors_deg.assign(static_cast<size_t>(s.rotation_total), 180.0);
    if (s.registered < 2)
        return s; // nothing to compare: every pair and camera misses

    const size_t m = pred.size();
    const metrics::RotationAccuracy rot =
        metrics::rotation_accuracy(pred, gt, kRotationThresholdDeg);
    for (size_t i = 0; i < m; ++i)
        for (size_t j = 0; j < m; ++j)
            if (i != j) {
                s.rotation_errors_deg[rotation_pair_index(view_of[i], view_of[j], n)] =
                    rot.angle_deg[i * m + j];
                if (rot.angle_deg[i * m + j] < kRotationThresholdDeg)
                    ++s.rotation_hits;
            }

    const metrics::TranslationAccuracy tr =
        metrics::translation_accuracy(pred, gt, kTranslationThreshold, std::nullopt, gt_centre);
    for (size_t i = 1; i < m; ++i)
        if (tr.centre_error[i] < kTranslationThreshold)
            ++s.translation_hits;

    std::vector<Eigen::Vector3d> from, to;
    for (size_t i = 0; i < m; ++i) {
        from.push_back(pred[i].centre());
        to.push_back(gt[i].centre());
    }
    const geom::SimilarityTransform S = metrics::umeyama_similarity(from, to);
    for (size_t i = 0; i < m; ++i)
        if ((S.apply(from[i]) - to[i]).norm() / scale < kCentreThreshold)
            ++s.centre_hits;
    return s;
}

std::uint64_t subset_seed(std::uint64_t seed, const std::string& scene_name, int n, int subset) {
    std::uint64_t s = scenes::derive_seed(seed, name_hash(scene_name));
    s = scenes::derive_seed(s, static_cast<std::uint64_t>(n));
    return scenes::derive_seed(s, static_cast<std::uint64_t>(subset));
}

std::vector<std::vector<int>> view_subsets(int num_views, int n, int count, std::uint64_t seed,
                                           const std::string& scene_name) {
    if (n < 2 || n > num_views || count < 1)
        throw InvalidArgument("view_subsets: " + scene_name + ": cannot draw " +
                              std::to_string(count) + " subsets of " + std::to_string(n) +
                              " views from " + std::to_string(num_views));
    std::vector<std::vector<int>> subsets;
    std::vector<int> first(static_cast<size_t>(n));
    std::iota(first.begin(), first.end(), 0);
    subsets.push_back(first);
    for (int k = 1; k < count; ++k) {
        std::vector<int> all(static_cast<size_t>(num_views));
        std::iota(all.begin(), all.end(), 0);
        // Our own Fisher-Yates: std::shuffle's order is implementation-defined.
        scenes::SplitMix64 rng(subset_seed(seed, scene_name, n, k) ^ 0x5ABE75ull);
        for (size_t i = all.size() - 1; i > 0; --i)
            std::swap(all[i], all[static_cast<size_t>(rng.below(i + 1))]);
        all.resize(static_cast<size_t>(n));
        subsets.push_back(all);
    }
    return subsets;
}

namespace {

// The surface scores of one subset's predicted mesh (see the top of evaluation.hpp).
void score_subset_surface(const geom::TriangleMesh& predicted, const geom::TriangleMesh& truth,
                          const std::vector<geom::Camera>& gt_cameras,
                          const std::optional<Eigen::Vector3d>& gt_centre, std::size_t samples,
                          SubsetResult& r) {
    geom::NormalizeOptions frame;
    frame.centre = gt_centre;
    infer::SurfaceScoreOptions so;
    so.samples = samples;
    so.thresholds = {0.05, 0.01};
    const metrics::SurfaceScores sc =
        infer::score_surface(predicted, truth, geom::normalizing_transform(gt_cameras, frame), so);
    r.surface = true;
    r.surface_empty = predicted.faces.empty();
    r.chamfer_l1 = sc.chamfer_l1;
    r.hausdorff = sc.hausdorff;
    r.normal_consistency = sc.normal_consistency;
    r.f_score_05 = sc.f_scores[0].f;
    r.f_score_01 = sc.f_scores[1].f;
}

} // namespace

RotationSummary summarize_rotation_errors(std::vector<double> errors) {
    RotationSummary s;
    s.pairs = static_cast<int>(errors.size());
    if (errors.empty())
        return s;
    std::size_t under_15 = 0, under_30 = 0;
    for (const double e : errors) {
        under_15 += e < 15.0 ? 1 : 0;
        under_30 += e < 30.0 ? 1 : 0;
    }
    s.acc_15 = static_cast<double>(under_15) / static_cast<double>(errors.size());
    s.acc_30 = static_cast<double>(under_30) / static_cast<double>(errors.size());
    // The upper median (the element at size / 2).
    const auto mid = errors.begin() + static_cast<std::ptrdiff_t>(errors.size() / 2);
    std::nth_element(errors.begin(), mid, errors.end());
    s.median_deg = *mid;
    return s;
}

std::vector<Aggregate> aggregate(const std::vector<SubsetResult>& subsets,
                                 const std::vector<std::string>& methods,
                                 const std::vector<int>& ns) {
    std::vector<Aggregate> out;
    for (const std::string& method : methods)
        for (int n : ns) {
            Aggregate a;
            a.method = method;
            a.n = n;
            std::vector<double> pair_errors;
            bool all_pairs = true;
            for (const SubsetResult& r : subsets) {
                if (r.method != method || r.n != n)
                    continue;
                ++a.subsets;
                all_pairs = all_pairs && !r.rotation_errors_deg.empty();
                pair_errors.insert(pair_errors.end(), r.rotation_errors_deg.begin(),
                                   r.rotation_errors_deg.end());
                a.failed += r.status == "ok" ? 0 : 1;
                a.cameras += r.n;
                a.registered += r.registered;
                a.rotation_accuracy += r.rotation_accuracy;
                a.translation_accuracy += r.translation_accuracy;
                a.centre_accuracy += r.centre_accuracy;
                if (r.surface) {
                    ++a.surfaces;
                    a.empty_surfaces += r.surface_empty ? 1 : 0;
                    a.normal_consistency += r.normal_consistency;
                    a.f_score_05 += r.f_score_05;
                    a.f_score_01 += r.f_score_01;
                    if (!r.surface_empty) {
                        a.chamfer_l1 += r.chamfer_l1;
                        a.hausdorff += r.hausdorff;
                    }
                }
            }
            if (all_pairs)
                a.rotation_pairs = summarize_rotation_errors(std::move(pair_errors));
            if (a.subsets > 0) {
                const double k = static_cast<double>(a.subsets);
                a.rotation_accuracy /= k;
                a.translation_accuracy /= k;
                a.centre_accuracy /= k;
            }
            if (a.surfaces > 0) {
                const double k = static_cast<double>(a.surfaces);
                a.normal_consistency /= k;
                a.f_score_05 /= k;
                a.f_score_01 /= k;
            }
            if (a.surfaces > a.empty_surfaces) {
                const double k = static_cast<double>(a.surfaces - a.empty_surfaces);
                a.chamfer_l1 /= k;
                a.hausdorff /= k;
            }
            out.push_back(a);
        }
    return out;
}

EvalResult evaluate(const std::vector<EvalScene>& scenes, const std::vector<PoseSource*>& methods,
                    const EvalOptions& options) {
    if (scenes.empty())
        throw InvalidArgument("evaluate: no scenes");
    if (methods.empty())
        throw InvalidArgument("evaluate: no methods");
    if (options.n_min < 2 || options.n_max < options.n_min)
        throw InvalidArgument("evaluate: bad view range " + std::to_string(options.n_min) + ":" +
                              std::to_string(options.n_max) + " (need 2 <= min <= max)");
    if (options.subsets < 1)
        throw InvalidArgument("evaluate: the subset count must be at least 1");
    if (options.surface_subsets < 0)
        throw InvalidArgument("evaluate: the surface subset count must be 0 (all) or more");

    EvalResult result;
    result.subsets_per_n = options.subsets;
    result.seed = options.seed;
    for (PoseSource* m : methods)
        result.methods.push_back(m->name());
    for (int n = options.n_min; n <= options.n_max; ++n)
        result.ns.push_back(n);
    for (const EvalScene& s : scenes)
        result.scenes.push_back(s.name);

    for (size_t si = 0; si < scenes.size(); ++si) {
        const EvalScene& scene = scenes[si];
        const int views = static_cast<int>(scene.cameras.size());
        if (views < options.n_max)
            result.notes.push_back(scene.name + " has " + std::to_string(views) +
                                   " views: larger N skipped for it");
        for (PoseSource* method : methods) {
            const auto start = std::chrono::steady_clock::now();
            int done = 0, failed = 0;
            for (int n = options.n_min; n <= std::min(options.n_max, views); ++n) {
                const auto subsets =
                    view_subsets(views, n, options.subsets, options.seed, scene.name);
                for (size_t k = 0; k < subsets.size(); ++k) {
                    SubsetResult r;
                    r.method = method->name();
                    r.scene = scene.name;
                    r.n = n;
                    r.subset = static_cast<int>(k);
                    r.views = subsets[k];
                    std::vector<geom::Camera> gt;
                    for (int v : r.views)
                        gt.push_back(scene.cameras[static_cast<size_t>(v)]);
                    const bool score_surface = options.surface_subsets == 0 ||
                                               static_cast<int>(k) < options.surface_subsets;
                    Prediction p;
                    try {
                        p = method->predict(
                            scene, r.views,
                            subset_seed(options.seed, scene.name, n, static_cast<int>(k)),
                            score_surface && scene.surface != nullptr);
                        if (p.cameras.size() != r.views.size())
                            throw InvalidArgument(
                                r.method + " returned " + std::to_string(p.cameras.size()) +
                                " cameras for " + std::to_string(r.views.size()) + " views");
                    } catch (const std::exception& e) {
                        p = Prediction{};
                        p.cameras.assign(r.views.size(), std::nullopt);
                        p.failed = true;
                        p.status = "error";
                        p.reason = e.what();
                    }
                    if (p.failed)
                        p.cameras.assign(r.views.size(), std::nullopt);
                    r.status = p.failed && p.status == "ok" ? "failed" : p.status;
                    r.reason = p.reason;
                    r.wall_s = p.wall_s;
                    const PartialScores s = score_with_failures(p.cameras, gt, scene.centre);
                    r.registered = s.registered;
                    r.rotation_accuracy = s.rotation_accuracy();
                    r.translation_accuracy = s.translation_accuracy();
                    r.centre_accuracy = s.centre_accuracy();
                    r.rotation_errors_deg = s.rotation_errors_deg;
                    // A method with meshes whose prediction failed or threw scores an empty
                    // mesh: a miss, never a subset dropped from its surface means.
                    if (score_surface && scene.surface && (p.mesh || method->predicts_mesh()))
                        score_subset_surface(p.mesh ? *p.mesh : geom::TriangleMesh{},
                                             *scene.surface, gt, scene.centre,
                                             options.surface_samples, r);
                    failed += r.status == "ok" ? 0 : 1;
                    ++done;
                    result.subsets.push_back(std::move(r));
                }
            }
            if (options.progress) {
                const double secs =
                    std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
                char line[256];
                std::snprintf(line, sizeof line, "[%zu/%zu] %s %s: %d subsets, %d failed, %.1f s",
                              si + 1, scenes.size(), scene.name.c_str(), method->name().c_str(),
                              done, failed, secs);
                options.progress(line);
            }
        }
    }
    result.aggregates = aggregate(result.subsets, result.methods, result.ns);
    bool any_mesh = false;
    for (PoseSource* m : methods) {
        any_mesh = any_mesh || m->predicts_mesh();
        if (!m->predicts_mesh())
            result.notes.push_back(m->name() + " predicts no mesh: no surface metrics for it");
    }
    if (any_mesh && options.surface_subsets > 0 && options.surface_subsets < options.subsets)
        result.notes.push_back("surface metrics on the first " +
                               std::to_string(options.surface_subsets) +
                               " subset(s) of each scene and N (subset 0 = views 0..N-1)");
    return result;
}

EvalResult merge_results(const std::vector<EvalResult>& parts,
                         const std::vector<std::string>& names) {
    if (parts.empty())
        throw InvalidArgument("merge_results: no reports");
    if (names.size() != parts.size())
        throw InvalidArgument("merge_results: " + std::to_string(names.size()) + " names for " +
                              std::to_string(parts.size()) + " reports");
    EvalResult m;
    const EvalResult& first = parts.front();
    m.ns = first.ns;
    m.scenes = first.scenes;
    m.subsets_per_n = first.subsets_per_n;
    m.seed = first.seed;
    for (std::size_t i = 0; i < parts.size(); ++i) {
        const EvalResult& p = parts[i];
        const std::string against = " than " + names.front();
        if (p.scenes != first.scenes)
            throw InvalidArgument(names[i] + ": other scenes" + against);
        if (p.ns != first.ns)
            throw InvalidArgument(names[i] + ": other N" + against);
        if (p.subsets_per_n != first.subsets_per_n)
            throw InvalidArgument(names[i] + ": " + std::to_string(p.subsets_per_n) +
                                  " subsets per N against " + std::to_string(first.subsets_per_n) +
                                  " in " + names.front());
        if (p.seed != first.seed)
            throw InvalidArgument(names[i] + ": seed " + std::to_string(p.seed) + " against " +
                                  std::to_string(first.seed) + " in " + names.front());
        for (const std::string& method : p.methods) {
            if (std::find(m.methods.begin(), m.methods.end(), method) != m.methods.end())
                throw InvalidArgument(names[i] + ": method " + method +
                                      " is in an earlier report too");
            m.methods.push_back(method);
        }
        m.subsets.insert(m.subsets.end(), p.subsets.begin(), p.subsets.end());
        for (const std::string& note : p.notes)
            if (std::find(m.notes.begin(), m.notes.end(), note) == m.notes.end())
                m.notes.push_back(note);
    }
    m.aggregates = aggregate(m.subsets, m.methods, m.ns);
    return m;
}

} // namespace gcray::eval
