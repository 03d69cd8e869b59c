// bench_reconstruct: `gcray reconstruct` stage by stage (issue 10; DESIGN.md section 8) at N = 2,
// 6, 8 photos of a rendered textured procedural object (256x256 PNGs on disk, with masks): read
// and crop, the network's set-up, the encoder, the denoising steps, rays -> cameras, the SDF
// lattice (near its surface; the dense lattice beside it), marching cubes, and writing the output
// folder (preview included). Median seconds over --reps repetitions per stage, the total against
// the 3 s target (6 photos, 100 steps, 128^3), and beside it the peer in the same run:
// COLMAP (CPU SIFT, exhaustive matching, mapper) on the same photos, which is what a user would
// otherwise run for the poses alone.
#include "bench/support/bench_util.hpp"
#include "io/checkpoint.hpp"
#include "io/colmap_runner.hpp"
#include "io/dataset.hpp"
#include "io/image_io.hpp"
#include "io/reconstruction.hpp"
#include "io/reconstruction_files.hpp"
#include "model/infer/sdf_grid_evaluator.hpp"
#include "model/net/config.hpp"
#include "model/render/renderer.hpp"
#include "model/scenes/camera_sampling.hpp"
#include "model/scenes/lighting.hpp"
#include "model/scenes/procedural.hpp"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <sstream>
#include <string>
#include <vector>

using namespace gcray;
using namespace gcray::bench;
namespace fs = std::filesystem;

namespace {

const char* kUsage =
    "bench_reconstruct [--config FILE] [--weights FILE] [--views 2,6,8] [--ddim K]\n"
    "                  [--mesh-resolution G] [--no-colmap] [--reps R] [--warmup W] [--csv FILE]\n"
    "  Times gcray reconstruct's stages on N rendered 256x256 photos (DDPM over all T steps,\n"
    "  or K DDIM steps; random weights unless --weights) and COLMAP on the same photos.";

double since(std::chrono::steady_clock::time_point t) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

} // namespace

int main(int argc, char** argv) {
    BenchOptions opt = parse_options(argc, argv, kUsage);
    std::string config_path = "configs/default.toml", weights;
    std::vector<int> views{2, 6, 8};
    int ddim = 0, resolution = 128;
    bool colmap = true;
    for (std::size_t i = 0; i < opt.rest.size(); ++i) {
        const std::string& a = opt.rest[i];
        const auto value = [&]() -> std::string {
            if (i + 1 >= opt.rest.size())
                throw std::runtime_error(a + " needs a value");
            return opt.rest[++i];
        };
        if (a == "--config")
            config_path = value();
        else if (a == "--weights")
            weights = value();
        else if (a == "--views") {
            views.clear();
            std::stringstream in(value());
            std::string item;
            while (std::getline(in, item, ','))
                views.push_back(std::stoi(item));
        } else if (a == "--ddim")
            ddim = std::stoi(value());
        else if (a == "--mesh-resolution")
            resolution = std::stoi(value());
        else if (a == "--no-colmap")
            colmap = false;
        else {
            std::fprintf(stderr, "unknown option %s\n%s\n", a.c_str(), kUsage);
            return 1;
        }
    }
    if (opt.quick) {
        views = {2};
        resolution = 64;
        opt.reps = 1;
    }

    // The set-up stage is timed on a fresh context, as a new process meets it.
    const auto t_setup = std::chrono::steady_clock::now();
    Context ctx(opt.device);
    const net::ModelConfig config =
        weights.empty() ? net::load_config_toml(config_path) : io::checkpoint_config(weights);
    net::GCRayNet net(ctx, config, net::Limits{1, 1, 1});
    if (weights.empty())
        net.initialize(1);
    else
        io::load_trained_weights(ctx, net, weights);
    ctx.finish();
    const double setup_s = since(t_setup);
    print_banner(ctx, "gcray reconstruct, stage by stage");
    std::printf("config %s, %s, sampler %s, mesh %d^3, photos 256x256 PNG with masks; set-up "
                "(context, network, weights) %.3f s\n",
                config.name.c_str(), weights.empty() ? "random weights" : weights.c_str(),
                ddim > 0 ? ("DDIM " + std::to_string(ddim)).c_str()
                         : ("DDPM " + std::to_string(config.diffusion.steps)).c_str(),
                resolution, setup_s);

    // One textured object, eight views, written as a user would have them.
    const fs::path work =
        fs::temp_directory_path() / ("gcray-bench-reconstruct-" + std::to_string(::getpid()));
    fs::create_directories(work / "masks");
    const std::uint64_t seed = 12345;
    const scenes::ProceduralObject object = scenes::ProceduralObject::generate(seed);
    const std::vector<geom::Camera> cameras = scenes::sample_cameras(seed, 8, 256, 256);
    render::Renderer renderer(ctx);
    const render::Views rendered =
        renderer.render(object, cameras, scenes::with_scene_lighting({}, seed));
    const std::vector<io::Image> rgb = io::rgb_images(rendered), masks = io::mask_images(rendered);
    std::vector<io::PhotoInput> all;
    for (int v = 0; v < 8; ++v) {
        const std::string name = "view" + std::to_string(v) + ".png";
        io::write_png((work / name).string(), rgb[static_cast<std::size_t>(v)]);
        io::write_png((work / "masks" / name).string(), masks[static_cast<std::size_t>(v)]);
        all.push_back({(work / name).string(), (work / "masks" / name).string()});
    }

    Csv csv(opt.csv, "N,steps,mesh,read_s,encode_s,denoise_s,cameras_s,sdf_grid_s,sdf_evaluations,"
                     "march_s,write_s,total_s,setup_s,dense_sdf_grid_s,colmap_s,colmap_registered");
    std::printf("\n%-3s %10s %10s %10s %12s %10s %10s %9s %10s %10s %10s | %10s %10s %s\n", "N",
                "read+crop", "encoder", "denoise", "per step", "cameras", "sdf_grid", "(evals)",
                "march", "write", "total", "dense sdf", "colmap", "(colmap registered)");
    for (const int n : views) {
        if (n < 2 || n > config.max_views || n > 8)
            continue;
        const std::vector<io::PhotoInput> photos(all.begin(), all.begin() + n);
        std::map<std::string, std::vector<double>> t;
        data::CropSettings crop;
        crop.out_size = config.image_size;
        io::ReconstructOptions ro;
        ro.sampler.kind = ddim > 0 ? diffusion::SamplerKind::ddim : diffusion::SamplerKind::ddpm;
        ro.sampler.steps = ddim;
        ro.mesh_resolution = resolution;
        const int steps = ddim > 0 ? ddim : config.diffusion.steps;
        infer::SdfGridEvaluator dense(ctx, resolution, config.triplane.bound);
        std::vector<float> dense_values;
        std::size_t evaluations = 0;
        for (int rep = 0; rep < opt.warmup + opt.reps; ++rep) {
            auto t0 = std::chrono::steady_clock::now();
            const std::vector<io::PreparedPhoto> prepared = io::prepare_photos(photos, crop);
            const double read_s = since(t0);
            // The encoder alone, on the same upload, to split the sampler's time.
            t0 = std::chrono::steady_clock::now();
            std::vector<float> images;
            for (const io::PreparedPhoto& p : prepared)
                for (float x : p.view.rgb)
                    images.push_back(2.f * x - 1.f);
            const net::BatchSize s{1, n, 1, 1};
            ctx.write(net.inputs(s).images, images);
            net.encode(ctx, s);
            ctx.finish();
            const double encode_s = since(t0);
            const io::Reconstruction r = io::reconstruct(ctx, net, prepared, ro);
            t0 = std::chrono::steady_clock::now();
            io::write_reconstruction(ctx, work / "out", true, prepared, r, {});
            const double write_s = since(t0);
            // The peer of the near-surface lattice: every lattice point, on the planes the run
            // left in the network (not part of the total).
            t0 = std::chrono::steady_clock::now();
            dense.evaluate(ctx, net, net::BatchSize{1, n, 1, 1}, 0, dense_values);
            const double dense_s = since(t0);
            if (rep < opt.warmup)
                continue;
            std::map<std::string, double> stage;
            for (const io::StageTime& st : r.stages)
                stage[st.stage] = st.seconds;
            t["read"].push_back(read_s);
            t["encode"].push_back(encode_s);
            t["denoise"].push_back(std::max(0.0, stage["sample"] - encode_s));
            t["cameras"].push_back(stage["cameras"]);
            t["sdf_grid"].push_back(stage["sdf_grid"]);
            t["march"].push_back(stage["marching_cubes"]);
            t["write"].push_back(write_s);
            t["dense"].push_back(dense_s);
            evaluations = r.sdf_stats.evaluated;
            t["total"].push_back(read_s + stage["sample"] + stage["cameras"] + stage["sdf_grid"] +
                                 stage["marching_cubes"] + write_s);
        }
        double colmap_s = -1;
        int registered = 0;
        if (colmap) {
            std::vector<std::string> paths;
            std::vector<int> order;
            for (int v = 0; v < n; ++v) {
                paths.push_back(photos[static_cast<std::size_t>(v)].image);
                order.push_back(v);
            }
            const io::ColmapResult c = io::run_colmap_on_files(paths, order);
            colmap_s = c.wall_s;
            registered = c.registered();
        }
        const double denoise = median(t["denoise"]);
        std::printf(
            "%-3d %10.3f %10.3f %10.3f %12.4f %10.3f %10.3f %9zu %10.3f %10.3f %10.3f | %10.3f "
            "%10.2f (%d of %d)\n",
            n, median(t["read"]), median(t["encode"]), denoise, denoise / steps,
            median(t["cameras"]), median(t["sdf_grid"]), evaluations, median(t["march"]),
            median(t["write"]), median(t["total"]), median(t["dense"]), colmap_s, registered, n);
        csv.row({std::to_string(n), std::to_string(steps), std::to_string(resolution),
                 fmt(median(t["read"]), 4), fmt(median(t["encode"]), 4), fmt(denoise, 4),
                 fmt(median(t["cameras"]), 4), fmt(median(t["sdf_grid"]), 4),
                 std::to_string(evaluations), fmt(median(t["march"]), 4),
                 fmt(median(t["write"]), 4), fmt(median(t["total"]), 4), fmt(setup_s, 4),
                 fmt(median(t["dense"]), 4), fmt(colmap_s, 3), std::to_string(registered)});
    }
    std::printf("\ntotal = read+crop + encoder + denoise + cameras + sdf_grid + march + write; the "
                "target (issue 10) is <= 3 s at N = 6 with 100 steps and 128^3, set-up (%.3f s "
                "here) included. sdf_grid evaluates the SDF near its surface (evals: network "
                "evaluations of the lattice); dense sdf: every lattice point, the peer, not in the "
                "total. COLMAP: wall time for poses only, default settings.\n",
                setup_s);
    std::error_code ec;
    fs::remove_all(work, ec);
    return 0;
}
