// `gcray eval`: the evaluation protocol of DESIGN.md section 9 (model/eval/evaluation.hpp) on a
// dataset in the on-disk layout of io/dataset.hpp, for one or more pose sources; the paper's
// tables in Markdown on stdout, every per-subset value as JSON, progress on stderr.
#include "examples/gcray/commands.hpp"

#include "io/checkpoint.hpp"
#include "io/colmap_pose_source.hpp"
#include "io/dataset.hpp"
#include "io/eval_report.hpp"
#include "io/model_views.hpp"
#include "io/sdf_mesh.hpp"
#include "model/eval/evaluation.hpp"
#include "model/eval/pose_sources.hpp"
#include "model/infer/model_pose_source.hpp"
#include "model/infer/sdf_grid_evaluator.hpp"
#include "runtime/error.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace gcray::cli {

namespace {

namespace fs = std::filesystem;

const char* kHelp =
    "usage: gcray eval --data DIR --method M [--method M ...] [--views A:B] [--subsets K]\n"
    "                  [--seed S] [--out FILE.json] [--markdown FILE.md] [--colmap-timeout S]\n"
    "                  [--colmap-threads T] [--colmap-matcher-arg A ...]\n"
    "                  [--colmap-mapper-arg A ...] [--json]\n"
    "       gcray eval --merge A.json --merge B.json [...] [--out FILE.json] [--markdown FILE.md]\n"
    "                  [--json]\n\n"
    "Scores pose sources on the scenes listed in DIR/dataset.json (gcray render's layout):\n"
    "for each scene and each N in A..B, K ordered view subsets (subset 0 = views 0..N-1,\n"
    "the others seeded shuffles; the first view of a subset defines the normalised frame).\n"
    "Prints one Markdown table per metric (rows = methods, columns = N) on stdout.\n"
    "--merge joins the --out reports of separate runs of the same protocol (same scenes, N,\n"
    "subsets and seed; each method once) into one, e.g. one method per batch job.\n\n"
    "  --method gt-noise[:SIGMA]  ground truth with noise: each rotation turned by SIGMA degrees\n"
    "                             about a random axis, each centre moved by\n"
    "                             SIGMA*pi/180 * N(0, I) in the normalised frame (camera 0 at\n"
    "                             distance 1); gt-noise:R,T sets the two apart (default 0)\n"
    "  --method colmap            COLMAP (CPU SIFT, exhaustive matching, mapper) on the subset\n"
    "  --method floor             every camera at the training rig's mean relative pose\n"
    "  --method model[:WEIGHTS]   the trained model: WEIGHTS a weights file, a training\n"
    "                             checkpoint (its EMA) or a folder holding weights.safetensors\n"
    "                             (default $GCRAY_WEIGHTS, else the source tree's weights/);\n"
    "                             images cropped around their masks, the sampler (all T DDPM\n"
    "                             steps, or --ddim-steps K), rays -> cameras, and the SDF's mesh\n"
    "                             for the surface metrics. Rows are labelled as given, with\n"
    "                             the sampler: e.g. \"model:w (DDIM 20)\".\n"
    "  --ddim-steps K             the model's sampler: K deterministic DDIM steps (default 0 =\n"
    "                             DDPM)\n"
    "  --mesh-resolution G        the model's SDF lattice for its mesh (default 64; 0: no mesh,\n"
    "                             no surface metrics)\n"
    "  --surface-samples K        points sampled per mesh for the surface metrics (default\n"
    "                             100000)\n"
    "  --surface-subsets K        surface metrics on the first K subsets of each scene and N\n"
    "                             only (default 0: every subset; a mesh costs several\n"
    "                             sampler runs to score)\n"
    "  --device SEL               OpenCL device of the model\n"
    "  --views A:B                N from A to B inclusive (default 2:8; N > a scene's views is\n"
    "                             skipped for it)\n"
    "  --subsets K                subsets per scene and N (default 5)\n"
    "  --seed S                   subset and noise seed (default 0)\n"
    "  --out FILE                 JSON: every per-subset value and the aggregates\n"
    "  --markdown FILE            the tables also to FILE\n"
    "  --colmap-timeout S         wall-clock limit per COLMAP step in seconds (default 300)\n"
    "  --colmap-threads T         COLMAP threads (default 2)\n"
    "  --colmap-single-camera     one camera shared by all views (default: one per view, as\n"
    "                             gcray render's rigs draw a field of view per view)\n"
    "  --colmap-matcher-arg A     pass A on to `colmap exhaustive_matcher` (likewise, e.g.\n"
    "                             --colmap-matcher-arg --SiftMatching.guided_matching\n"
    "                             --colmap-matcher-arg 1)\n"
    "  --colmap-mapper-arg A      pass A on to `colmap mapper` (repeat it, one word each, e.g.\n"
    "                             --colmap-mapper-arg --Mapper.init_min_num_inliers\n"
    "                             --colmap-mapper-arg 15)\n"
    "  --json                     print the JSON report on stdout instead of the tables\n\n"
    "Metrics: rotation accuracy @15 deg over ordered pairs, translation accuracy @0.1 in the\n"
    "normalised frame (GT centre: the stored scene's origin, the object centre; predicted\n"
    "centre: the least-squares point nearest the predicted optical axes), Umeyama-aligned\n"
    "camera-centre accuracy @0.1. Unregistered views count as misses; a failed COLMAP run\n"
    "(crash, timeout, no model) makes all cameras of the subset misses. For methods with a\n"
    "mesh, on scenes with a GT surface (object.json or mesh.ply): CD-L1, Hausdorff, normal\n"
    "consistency, F-score@0.05 and @0.01 in the subset's normalised frame, both meshes scaled\n"
    "to fit the GT into [-0.5, 0.5]^3; an empty mesh is a miss (F 0).\n\n"
    "Exit codes: 0 ok, 1 usage (unknown method, bad option), 2 bad input (missing or\n"
    "malformed dataset, naming the file).\n";

// Removes every "--NAME VALUE" and "--NAME=VALUE" from args and returns the values in order.
// A value may start with "--" only where `dashed_values` (words passed on to another program).
std::vector<std::string> take_repeated(std::vector<std::string>& args, const std::string& name,
                                       bool dashed_values) {
    const std::string flag = "--" + name;
    std::vector<std::string> values, rest;
    for (std::size_t i = 0; i < args.size(); ++i) {
        if (args[i].rfind(flag + "=", 0) == 0) {
            values.push_back(args[i].substr(flag.size() + 1));
        } else if (args[i] == flag) {
            if (i + 1 >= args.size() || (!dashed_values && args[i + 1].rfind("--", 0) == 0))
                throw UsageError("option " + flag + " needs a value");
            values.push_back(args[++i]);
        } else {
            rest.push_back(args[i]);
        }
    }
    args = rest;
    return values;
}

std::pair<int, int> parse_views(const std::string& text) {
    const std::size_t colon = text.find(':');
    try {
        std::size_t used = 0;
        const std::string a = colon == std::string::npos ? text : text.substr(0, colon);
        const std::string b = colon == std::string::npos ? text : text.substr(colon + 1);
        const int lo = std::stoi(a, &used);
        if (used != a.size())
            throw std::invalid_argument(a);
        const int hi = std::stoi(b, &used);
        if (used != b.size())
            throw std::invalid_argument(b);
        if (lo < 2 || hi < lo)
            throw std::invalid_argument(text);
        return {lo, hi};
    } catch (const std::exception&) {
        throw UsageError("--views needs A:B with 2 <= A <= B (or one N), got '" + text + "'");
    }
}

// `--method model[:WEIGHTS]`: the trained model from a weights file (or a training checkpoint's
// EMA weights), on its own device context, fed by the one input path; with a mesh resolution,
// each prediction also carries the mesh of the SDF the subset's images gave.
struct ModelMethodOptions {
    std::string label, weights, device;
    int ddim_steps = 0;
    int mesh_resolution = 64;
};

class ModelMethod : public eval::PoseSource {
  public:
    explicit ModelMethod(const ModelMethodOptions& m)
        : ctx_(m.device), net_(ctx_, io::checkpoint_config(m.weights), net::Limits{1, 1, 1}) {
        io::load_trained_weights(ctx_, net_, m.weights); // a training checkpoint: its EMA
        if (m.mesh_resolution > 0)
            grid_ = std::make_unique<infer::SdfGridEvaluator>(ctx_, m.mesh_resolution,
                                                              net_.config().triplane.bound);
        data::CropSettings crop;
        crop.out_size = net_.config().image_size;
        infer::ModelPoseSourceOptions o;
        o.label = m.label;
        o.sampler.kind =
            m.ddim_steps > 0 ? diffusion::SamplerKind::ddim : diffusion::SamplerKind::ddpm;
        o.sampler.steps = m.ddim_steps;
        source_ =
            std::make_unique<infer::ModelPoseSource>(ctx_, net_, io::file_view_preparer(crop), o);
    }
    std::string name() const override { return source_->name(); }
    bool predicts_mesh() const override { return grid_ != nullptr; }
    eval::Prediction predict(const eval::EvalScene& scene, const std::vector<int>& views,
                             std::uint64_t seed, bool want_mesh) override {
        eval::Prediction p = source_->predict(scene, views, seed, false);
        // The planes still hold this subset's encode (ModelPoseSource::last_rays). A subset
        // whose surface is not scored (--surface-subsets) gets no mesh: it would cost more than
        // its poses.
        if (grid_ && want_mesh)
            p.mesh = io::sdf_mesh(ctx_, *grid_, net_,
                                  net::BatchSize{1, static_cast<int>(views.size()), 1, 1}, 0);
        return p;
    }

  private:
    Context ctx_;
    net::GCRayNet net_;
    std::unique_ptr<infer::SdfGridEvaluator> grid_;
    std::unique_ptr<infer::ModelPoseSource> source_;
};

std::unique_ptr<eval::PoseSource>
make_method(const std::string& spec, const io::ColmapOptions& colmap, ModelMethodOptions model) {
    if (spec == "model" || spec.rfind("model:", 0) == 0) {
        if (spec == "model:")
            throw UsageError("--method model:WEIGHTS needs a weights path");
        // The sampler is part of the row's name: the same weights with two samplers are two
        // methods (two reports of them can be merged).
        model.label =
            spec + (model.ddim_steps > 0 ? " (DDIM " + std::to_string(model.ddim_steps) + ")"
                                         : std::string(" (DDPM)"));
        model.weights =
            io::trained_weights_file(weights_path(spec.size() > 6 ? spec.substr(6) : ""));
        return std::make_unique<ModelMethod>(model);
    }
    if (spec == "gt-noise" || spec.rfind("gt-noise:", 0) == 0) {
        const std::string sigma = spec.size() > 9 ? spec.substr(9) : "";
        try {
            return std::make_unique<eval::GtNoisePoseSource>(eval::parse_gt_noise(sigma), spec);
        } catch (const InvalidArgument& e) {
            throw UsageError(e.what());
        }
    }
    if (spec == "colmap")
        return std::make_unique<io::ColmapPoseSource>(colmap);
    if (spec == "floor")
        return std::make_unique<eval::FloorPoseSource>();
    throw UsageError("unknown method '" + spec +
                     "' (gt-noise[:SIGMA], colmap, floor, model[:WEIGHTS])");
}

// Scenes of gcray render keep the object centre at the origin; for others the GT centre is the
// least-squares point nearest the GT axes. With `surface`, the GT surface too: the procedural
// object's (marching cubes of its exact SDF, finer than the models' lattices) or mesh.ply.
eval::EvalScene load_eval_scene(const fs::path& folder, bool surface) {
    io::LoadOptions load;
    load.read_images = false;
    load.read_mesh = surface; // mesh.ply: the GT surface of a scene rendered from a mesh
    const io::LoadedScene loaded = io::load_scene(folder, load);
    eval::EvalScene s;
    s.name = folder.filename().string();
    for (const io::ViewCamera& v : loaded.scene.cameras) {
        s.cameras.push_back(v.camera);
        s.images.push_back((folder / v.image).string());
    }
    const bool ours = loaded.scene.object.has_value() ||
                      (loaded.scene.info && loaded.scene.info->generator.rfind("gcray", 0) == 0);
    if (!ours)
        s.centre = std::nullopt;
    if (surface && loaded.scene.object)
        s.surface =
            std::make_shared<const geom::TriangleMesh>(io::procedural_mesh(*loaded.scene.object));
    else if (surface && loaded.scene.mesh)
        s.surface = std::make_shared<const geom::TriangleMesh>(*loaded.scene.mesh);
    return s;
}

// --out, --markdown, and the tables (or --json) on stdout.
void write_reports(const Options& opt, const eval::EvalResult& result) {
    if (opt.has("out"))
        io::write_eval_json(opt.get("out"), result);
    if (opt.has("markdown"))
        io::write_eval_markdown(opt.get("markdown"), result);
    if (opt.has("json"))
        std::fputs(io::eval_json(result).c_str(), stdout);
    else
        std::fputs(io::eval_markdown(result).c_str(), stdout);
}

} // namespace

int run_eval(const std::vector<std::string>& raw_args) {
    std::vector<std::string> args = raw_args;
    for (const std::string& a : args)
        if (a == "--help" || a == "-h") {
            std::fputs(kHelp, stdout);
            return kExitOk;
        }
    const std::vector<std::string> method_specs = take_repeated(args, "method", false);
    const std::vector<std::string> merge = take_repeated(args, "merge", false);
    const std::vector<std::string> matcher_args = take_repeated(args, "colmap-matcher-arg", true);
    const std::vector<std::string> mapper_args = take_repeated(args, "colmap-mapper-arg", true);
    const Options opt(args, {"help", "json", "colmap-single-camera"},
                      {"data", "views", "subsets", "seed", "out", "markdown", "colmap-timeout",
                       "colmap-threads", "device", "ddim-steps", "mesh-resolution",
                       "surface-samples", "surface-subsets"});
    if (!merge.empty()) {
        if (!method_specs.empty() || opt.has("data"))
            throw UsageError("--merge combines finished reports: no --data or --method with it");
        std::vector<eval::EvalResult> parts;
        for (const std::string& file : merge)
            parts.push_back(io::read_eval_json(file));
        const eval::EvalResult result = eval::merge_results(parts, merge);
        write_reports(opt, result);
        std::fprintf(stderr, "eval: merged %zu reports, %zu methods\n", parts.size(),
                     result.methods.size());
        return kExitOk;
    }
    if (!opt.has("data"))
        throw UsageError("--data DIR is required");
    if (method_specs.empty())
        throw UsageError("give at least one --method (gt-noise[:SIGMA], colmap, floor, "
                         "model[:WEIGHTS])");

    eval::EvalOptions options;
    std::tie(options.n_min, options.n_max) = parse_views(opt.get("views", "2:8"));
    const long subsets = opt.get_int("subsets", 5);
    if (subsets < 1 || subsets > 1000)
        throw UsageError("--subsets needs 1 .. 1000");
    options.subsets = static_cast<int>(subsets);
    const long seed = opt.get_int("seed", 0);
    if (seed < 0)
        throw UsageError("--seed needs an integer >= 0");
    options.seed = static_cast<std::uint64_t>(seed);

    io::ColmapOptions colmap;
    colmap.step_timeout_s = opt.get_double("colmap-timeout", 300.0);
    if (!(colmap.step_timeout_s > 0.0) || !std::isfinite(colmap.step_timeout_s))
        throw UsageError("--colmap-timeout needs seconds > 0, got '" + opt.get("colmap-timeout") +
                         "'");
    const long threads = opt.get_int("colmap-threads", 2);
    if (threads < 1 || threads > 256)
        throw UsageError("--colmap-threads needs 1 .. 256");
    colmap.num_threads = static_cast<int>(threads);
    colmap.matcher_args = matcher_args;
    colmap.mapper_args = mapper_args;
    // gcray render's rigs draw a field of view per view, so by default COLMAP estimates one
    // camera per image, as for photos of unknown zoom; one shared camera would be a wrong model.
    colmap.single_camera = opt.has("colmap-single-camera");

    ModelMethodOptions model;
    model.device = opt.get("device");
    const long ddim = opt.get_int("ddim-steps", 0);
    if (ddim < 0 || ddim > 100000)
        throw UsageError("--ddim-steps needs 0 .. 100000");
    model.ddim_steps = static_cast<int>(ddim);
    const long mesh_res = opt.get_int("mesh-resolution", 64);
    if (mesh_res != 0 && (mesh_res < 8 || mesh_res > 512))
        throw UsageError("--mesh-resolution needs 0 or 8 .. 512");
    model.mesh_resolution = static_cast<int>(mesh_res);
    const long samples = opt.get_int("surface-samples", 100000);
    if (samples < 100 || samples > 10000000)
        throw UsageError("--surface-samples needs 100 .. 10000000");
    options.surface_samples = static_cast<std::size_t>(samples);
    const long surface_subsets = opt.get_int("surface-subsets", 0);
    if (surface_subsets < 0 || surface_subsets > 1000)
        throw UsageError("--surface-subsets needs 0 (every subset) .. 1000");
    options.surface_subsets = static_cast<int>(surface_subsets);

    std::vector<std::unique_ptr<eval::PoseSource>> owned;
    std::vector<eval::PoseSource*> methods;
    bool meshes = false;
    for (const std::string& spec : method_specs) {
        owned.push_back(make_method(spec, colmap, model));
        methods.push_back(owned.back().get());
        meshes = meshes || owned.back()->predicts_mesh();
    }

    const fs::path data = opt.get("data");
    std::vector<eval::EvalScene> scenes;
    for (const fs::path& folder : io::read_dataset_index(data))
        scenes.push_back(load_eval_scene(folder, meshes));
    if (scenes.empty())
        throw InvalidArgument((data / "dataset.json").string() + ": lists no scenes");

    options.progress = [](const std::string& line) {
        std::fprintf(stderr, "eval: %s\n", line.c_str());
        std::fflush(stderr);
    };
    const auto start = std::chrono::steady_clock::now();
    const eval::EvalResult result = eval::evaluate(scenes, methods, options);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

    write_reports(opt, result);
    std::fprintf(stderr, "eval: %zu scenes, %zu methods, %zu subsets scored in %.1f s\n",
                 scenes.size(), methods.size(), result.subsets.size(), seconds);
    return kExitOk;
}

} // namespace gcray::cli
