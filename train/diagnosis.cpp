// Where a trained model's poses fail: rows of predictions by noise level and sampler, pair
// errors by group (diagnosis.hpp).
#include "train/diagnosis.hpp"

#include "model/diffusion/sampler.hpp"
#include "model/eval/evaluation.hpp"
#include "model/eval/pose_sources.hpp"
#include "model/geometry/rotation.hpp"
#include "model/scenes/random.hpp"
#include "runtime/error.hpp"
#include "train/validation.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <ostream>
#include <sstream>
#include <tuple>

namespace gcray::train {

namespace {

// One way of predicting the cameras of a subset.
struct Row {
    std::string name;
    bool truth = false; // the GT rays themselves: what the rays -> cameras step can reach
    bool floor = false;
    diffusion::SamplerOptions sampler;
    int from_t = -1; // >= 0: the sampler starts from the GT rays noised to from_t
};

std::vector<Row> make_rows(const DiagnosisOptions& d, int T) {
    std::vector<Row> rows;
    Row truth;
    truth.name = "GT rays";
    truth.truth = true;
    rows.push_back(truth);
    for (const int t : d.one_step_t) {
        if (t < 0 || t >= T)
            throw InvalidArgument("diagnosis: timestep " + std::to_string(t) +
                                  " of T = " + std::to_string(T));
        Row r;
        r.name = "x0 from GT at t=" + std::to_string(t);
        r.sampler = {diffusion::SamplerKind::ddim, 1, 0, t};
        r.from_t = t;
        rows.push_back(r);
    }
    if (d.ddim_steps.empty())
        throw InvalidArgument("diagnosis: no DDIM step counts");
    const std::string ddim = "DDIM " + std::to_string(d.ddim_steps.front());
    for (const int t : d.ddim_from_t) {
        if (t < 0 || t >= T)
            throw InvalidArgument("diagnosis: timestep " + std::to_string(t) +
                                  " of T = " + std::to_string(T));
        Row r;
        r.name = ddim + " from GT at t=" + std::to_string(t);
        r.sampler = {diffusion::SamplerKind::ddim, d.ddim_steps.front(), 0, t};
        r.from_t = t;
        rows.push_back(r);
    }
    for (const int k : d.ddim_steps) {
        Row from_noise;
        from_noise.name = "DDIM " + std::to_string(k);
        from_noise.sampler = {diffusion::SamplerKind::ddim, k, 0};
        rows.push_back(from_noise);
    }
    if (d.ddpm) {
        Row r;
        r.name = "DDPM " + std::to_string(T);
        r.sampler = {diffusion::SamplerKind::ddpm, 0, 0};
        rows.push_back(r);
    }
    Row floor;
    floor.name = "floor";
    floor.floor = true;
    rows.push_back(floor);
    return rows;
}

std::string cell_text(const RotationSummary& s, bool with_pairs) {
    char buf[96];
    std::snprintf(buf, sizeof buf, "%.3f · %.3f · %.0f°", s.acc_15, s.acc_30, s.median_deg);
    std::string out = buf;
    if (with_pairs)
        out += " (" + std::to_string(s.pairs) + ")";
    return out;
}

} // namespace

const DiagnosisCell* Diagnosis::find(const std::string& row, const std::string& group,
                                     int n) const {
    for (const DiagnosisCell& c : cells)
        if (c.row == row && c.group == group && c.n == n)
            return &c;
    return nullptr;
}

std::string pair_angle_group(double angle_deg) {
    if (angle_deg < 45.0)
        return "pair angle 0-45";
    if (angle_deg < 90.0)
        return "pair angle 45-90";
    if (angle_deg < 135.0)
        return "pair angle 90-135";
    return "pair angle 135-180";
}

std::vector<std::string> object_groups(const data::TrainingScene& scene) {
    const bool uniform = scene.object.colour_mode == scenes::ColourMode::Uniform;
    return {uniform ? "uniform" : "textured", std::to_string(scene.object.parts.size()) + " parts"};
}

Diagnosis diagnose(Context& ctx, net::GCRayNet& net, const std::vector<data::TrainingScene>& scenes,
                   const TrainOptions& options, const DiagnosisOptions& diagnosis,
                   std::ostream& progress) {
    const net::ModelConfig& c = net.config();
    const int S = c.image_size / c.patch, L = S * S;
    const int max_b = net.limits().batch;
    const diffusion::Schedule& schedule = net.schedule();
    const std::vector<Row> rows = make_rows(diagnosis, schedule.steps);
    eval::FloorPoseSource floor;
    Diagnosis d;
    for (const Row& r : rows)
        d.rows.push_back(r.name);
    // errors[(row, group, n)]: the pair rotation errors in degrees.
    std::map<std::tuple<std::string, std::string, int>, std::vector<double>> errors;
    std::vector<std::string> group_order{"all"};
    auto note_group = [&](const std::string& g) {
        if (std::find(group_order.begin(), group_order.end(), g) == group_order.end())
            group_order.push_back(g);
    };
    for (const int n : options.val_views) {
        if (n > c.max_views || scenes.empty() || n > scenes.front().views)
            continue;
        d.ns.push_back(n);
        for (std::size_t first = 0; first < scenes.size();
             first += static_cast<std::size_t>(max_b)) {
            const std::size_t count =
                std::min(scenes.size() - first, static_cast<std::size_t>(max_b));
            std::vector<data::Example> examples;
            // groups[k][pair]: the groups of each ordered pair of example k.
            std::vector<std::vector<std::vector<std::string>>> groups(count);
            for (std::size_t k = 0; k < count; ++k) {
                const data::TrainingScene& scene = scenes[first + k];
                examples.push_back(validation_example(scene, n, fewest_samples()));
                const std::vector<std::string> kinds = object_groups(scene);
                groups[k].resize(static_cast<std::size_t>(n * (n - 1)));
                for (int i = 0; i < n; ++i)
                    for (int j = 0; j < n; ++j) {
                        if (i == j)
                            continue;
                        const double angle =
                            geom::rotation_angle_deg(examples[k].cameras[static_cast<size_t>(i)].R,
                                                     examples[k].cameras[static_cast<size_t>(j)].R);
                        std::vector<std::string>& g = groups[k][eval::rotation_pair_index(i, j, n)];
                        g = {"all", pair_angle_group(angle)};
                        g.insert(g.end(), kinds.begin(), kinds.end());
                    }
            }
            const std::size_t stride = static_cast<std::size_t>(n * L) * 7;
            const net::HostBatch batch = data::pack_batch(
                examples, std::vector<int>(count, 0), std::vector<float>(count * stride, 0.0f), c);
            net::upload_batch(ctx, net.inputs(batch.size), batch);
            // The noise of the rows that start from GT: one draw per batch and N for all t, so the
            // rows differ only in their noise level.
            std::vector<float> eps(count * stride);
            diffusion::NormalRng(scenes::derive_seed(diagnosis.seed ^ 0x44494147ull,
                                                     first * 16 + static_cast<std::size_t>(n)))
                .fill(eps);
            for (const Row& row : rows) {
                std::vector<eval::PartialScores> scores;
                if (row.truth) {
                    for (std::size_t k = 0; k < count; ++k)
                        scores.push_back(
                            score_rays(examples[k].rays, scenes[first + k], examples[k], S));
                } else if (row.floor) {
                    for (const data::Example& ex : examples)
                        scores.push_back(floor_example_scores(floor, ex));
                } else {
                    diffusion::SamplerOptions so = row.sampler;
                    // Validation's seed, so that the "DDIM K" row reproduces its numbers.
                    so.seed = scenes::derive_seed(options.seed,
                                                  0x56414cull + static_cast<std::uint64_t>(n));
                    std::vector<float> start;
                    if (row.from_t >= 0) {
                        const double a = schedule.abar[static_cast<std::size_t>(row.from_t)];
                        const float ca = static_cast<float>(std::sqrt(a)),
                                    ce = static_cast<float>(std::sqrt(1.0 - a));
                        start.resize(count * stride);
                        for (std::size_t k = 0; k < count; ++k)
                            for (std::size_t e = 0; e < stride; ++e)
                                start[k * stride + e] =
                                    ca * examples[k].rays[e] + ce * eps[k * stride + e];
                        so.start_rays = &start;
                    }
                    const std::vector<float> rays =
                        diffusion::sample_rays(ctx, net, batch.size, so);
                    for (std::size_t k = 0; k < count; ++k) {
                        const std::vector<float> one(
                            rays.begin() + static_cast<std::ptrdiff_t>(k * stride),
                            rays.begin() + static_cast<std::ptrdiff_t>((k + 1) * stride));
                        scores.push_back(score_rays(one, scenes[first + k], examples[k], S));
                    }
                }
                for (std::size_t k = 0; k < count; ++k)
                    for (std::size_t p = 0; p < groups[k].size(); ++p)
                        for (const std::string& g : groups[k][p]) {
                            note_group(g);
                            errors[{row.name, g, n}].push_back(scores[k].rotation_errors_deg[p]);
                        }
            }
        }
        progress << "diagnose: N=" << n << " done (" << scenes.size() << " scenes, " << rows.size()
                 << " rows)\n";
    }
    // Groups in a stable order: all, the angle bins ascending, the kinds, the part counts.
    auto rank = [](const std::string& g) {
        static const std::vector<std::string> fixed{"all",
                                                    pair_angle_group(0),
                                                    pair_angle_group(50),
                                                    pair_angle_group(100),
                                                    pair_angle_group(150),
                                                    "textured",
                                                    "uniform"};
        const auto it = std::find(fixed.begin(), fixed.end(), g);
        if (it != fixed.end())
            return static_cast<int>(it - fixed.begin());
        return 100 + std::atoi(g.c_str()); // "K parts"
    };
    std::sort(group_order.begin(), group_order.end(),
              [&](const std::string& a, const std::string& b) { return rank(a) < rank(b); });
    d.groups = group_order;
    for (const std::string& row : d.rows)
        for (const std::string& g : d.groups)
            for (const int n : d.ns) {
                const auto it = errors.find({row, g, n});
                if (it == errors.end())
                    continue;
                d.cells.push_back({row, g, n, summarize_rotation_errors(it->second)});
            }
    return d;
}

std::string diagnosis_markdown(const Diagnosis& d) {
    std::ostringstream o;
    auto header = [&](const std::string& first) {
        o << "| " << first << " |";
        for (const int n : d.ns)
            o << " N = " << n << " |";
        o << "\n|---|";
        for (std::size_t i = 0; i < d.ns.size(); ++i)
            o << "---|";
        o << "\n";
    };
    o << "Rotation acc@15 · acc@30 · median over all ordered pairs (a missing camera counts "
         "180°):\n\n";
    header("prediction");
    for (const std::string& row : d.rows) {
        o << "| " << row << " |";
        for (const int n : d.ns) {
            const DiagnosisCell* c = d.find(row, "all", n);
            o << " " << (c ? cell_text(c->rotation, false) : "–") << " |";
        }
        o << "\n";
    }
    // By group, for the first sampler from noise (validation's), the images alone (one step
    // from nearly pure noise) and the floor.
    std::vector<std::string> detailed;
    for (const std::string& row : d.rows)
        if (row.rfind("DDIM", 0) == 0 && row.find("from GT") == std::string::npos) {
            detailed.push_back(row);
            break;
        }
    for (auto it = d.rows.rbegin(); it != d.rows.rend(); ++it)
        if (it->rfind("x0 from GT", 0) == 0) {
            detailed.push_back(*it); // the highest t (the rows are in ascending t)
            break;
        }
    detailed.push_back("floor");
    for (const std::string& row : detailed) {
        o << "\n" << row << ", by group (pairs in brackets):\n\n";
        header("group");
        for (const std::string& g : d.groups) {
            o << "| " << g << " |";
            for (const int n : d.ns) {
                const DiagnosisCell* c = d.find(row, g, n);
                o << " " << (c ? cell_text(c->rotation, true) : "–") << " |";
            }
            o << "\n";
        }
    }
    return o.str();
}

nlohmann::json diagnosis_json(const Diagnosis& d) {
    nlohmann::json j;
    j["rows"] = d.rows;
    j["groups"] = d.groups;
    j["ns"] = d.ns;
    j["cells"] = nlohmann::json::array();
    for (const DiagnosisCell& c : d.cells)
        j["cells"].push_back({{"row", c.row},
                              {"group", c.group},
                              {"n", c.n},
                              {"pairs", c.rotation.pairs},
                              {"rotation_acc_15", c.rotation.acc_15},
                              {"rotation_acc_30", c.rotation.acc_30},
                              {"rotation_median_deg", c.rotation.median_deg}});
    return j;
}

} // namespace gcray::train
