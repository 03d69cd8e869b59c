// bench_colmap_textures: do the solid textures carry correspondence (DESIGN.md section 7)? Renders
// dense captures (30 views, 256 x 256; the camera ranges and lights of `gcray render`, with the
// rig's azimuths and elevations spread evenly, CameraRanges::low_discrepancy) of textured
// procedural objects and of textured CGAL meshes with the library's renderer, runs COLMAP (CPU
// SIFT, exhaustive matching, mapper; one camera per view, as the rigs draw a field of view per
// view) on each, and prints per scene the views registered, the rotation accuracy @15 deg of the
// registered cameras against the ground truth (unregistered views count as misses, as in `gcray
// eval`) and the mean SIFT features per view. In the same run, --iid-rig adds the training rigs'
// independent draws (variant "solid/iid") and --baseline the colours used before the textures
// (uniform albedo; checker on procedural objects). Host + OpenCL; runs Debian's colmap.
//
// The mapper's inlier thresholds are lowered for these small images (kSmallImageMapper), and the
// matcher runs guided matching with 10 inliers a pair (kSmallImageMatcher), unless
// --default-mapper: COLMAP's defaults suit images of thousands of features, while a 256 x 256
// view of an object yields ~200-300, so that at the ~25 degrees between neighbouring views of a
// 30-view rig (any 30 views of the -10..60 degree band are about that far apart) too few of them
// survive as inliers for the default 30 (mapper) and 15 (matcher), and the capture falls apart
// into partial models. Guided matching re-matches each pair under its two-view geometry, which
// recovers the matches the ratio test drops on repetitive texture: on the thin CGAL meshes
// (armadillo, camel) it took registration from 10-12 to 24-30 of 30 views.
#include "bench/support/bench_util.hpp"
#include "io/cgal_data.hpp"
#include "io/colmap_runner.hpp"
#include "io/dataset.hpp"
#include "io/image_io.hpp"
#include "io/mesh_io.hpp"
#include "model/data/scene_source.hpp"
#include "model/eval/evaluation.hpp"
#include "model/geometry/mesh_normalize.hpp"
#include "model/render/device_mesh.hpp"
#include "model/render/renderer.hpp"
#include "model/scenes/camera_sampling.hpp"
#include "model/scenes/lighting.hpp"
#include "model/scenes/random.hpp"
#include "model/scenes/solid_texture.hpp"
#include "runtime/error.hpp"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <string>
#include <vector>

namespace fs = std::filesystem;
using namespace gcray;

namespace {

const char* const kUsage =
    "bench_colmap_textures: COLMAP on dense captures of textured procedural objects and meshes\n"
    "usage: bench_colmap_textures [--objects N] [--meshes a,b,...] [--views N] [--size PX]\n"
    "                             [--iid-rig] [--baseline] [--threads T] [--timeout S]\n"
    "                             [--work DIR] [--default-mapper]\n"
    "  --objects N   the first N procedural seeds whose object is textured (default 10)\n"
    "  --meshes L    CGAL meshes from /usr/share/doc/libcgal-dev/data.tar.gz (Debian\n"
    "                libcgal-demo), data/meshes/<name>.off (default\n"
    "                bunny00,armadillo,cow,elephant,camel)\n"
    "  --views N     views per capture (default 30)     --size PX  image size (default 256)\n"
    "  --iid-rig     also the rigs of independent draws (gcray render's, the training rigs')\n"
    "  --baseline    also the pre-texture colours: uniform, and checker for procedural objects\n"
    "  --threads T   COLMAP threads (default 2)\n"
    "  --timeout S   per colmap step (default 600)\n"
    "  --work DIR    keep the images and COLMAP logs there (default: a temporary folder)\n"
    "  --default-mapper  COLMAP's own matcher and mapper thresholds (default: set for small\n"
    "                images, and guided matching)\n";

// Mapper thresholds for ~300 features per view (COLMAP's defaults: 30, 0.25, 100).
const std::vector<std::string> kSmallImageMapper = {"--Mapper.abs_pose_min_num_inliers",  "15",
                                                    "--Mapper.abs_pose_min_inlier_ratio", "0.15",
                                                    "--Mapper.init_min_num_inliers",      "50"};
// Matcher settings for the same images (COLMAP's defaults: guided matching off, 15 inliers).
const std::vector<std::string> kSmallImageMatcher = {"--SiftMatching.guided_matching", "1",
                                                     "--SiftMatching.min_num_inliers", "10"};

struct Args {
    int objects = 10, views = 30, size = 256, threads = 2;
    double timeout_s = 600.0;
    std::vector<std::string> meshes{"bunny00", "armadillo", "cow", "elephant", "camel"};
    bool baseline = false, iid_rig = false, default_mapper = false;
    std::string work;
};

std::vector<std::string> split(const std::string& text) {
    std::vector<std::string> out;
    std::size_t start = 0;
    while (start <= text.size()) {
        const std::size_t comma = text.find(',', start);
        const std::string item = text.substr(start, comma - start);
        if (!item.empty())
            out.push_back(item);
        if (comma == std::string::npos)
            break;
        start = comma + 1;
    }
    return out;
}

// The program's own options (bench::parse_options has taken --help and --device).
Args parse(const std::vector<std::string>& rest) {
    Args a;
    for (std::size_t i = 0; i < rest.size(); ++i) {
        const std::string& arg = rest[i];
        auto value = [&]() -> std::string {
            if (i + 1 >= rest.size())
                throw InvalidArgument(arg + " needs a value");
            return rest[++i];
        };
        auto integer = [&]() {
            const std::string v = value();
            if (v.empty() || v.find_first_not_of("0123456789") != std::string::npos)
                throw InvalidArgument(arg + " needs a positive integer, got '" + v + "'");
            return std::stoi(v);
        };
        if (arg == "--objects")
            a.objects = integer();
        else if (arg == "--views")
            a.views = integer();
        else if (arg == "--size")
            a.size = integer();
        else if (arg == "--threads")
            a.threads = integer();
        else if (arg == "--timeout")
            a.timeout_s = integer();
        else if (arg == "--meshes")
            a.meshes = split(value());
        else if (arg == "--baseline")
            a.baseline = true;
        else if (arg == "--iid-rig")
            a.iid_rig = true;
        else if (arg == "--default-mapper")
            a.default_mapper = true;
        else if (arg == "--work")
            a.work = value();
        else
            throw InvalidArgument("unknown argument '" + arg + "'");
    }
    if (a.views < 3 || a.size < 32 || a.threads < 1)
        throw InvalidArgument("need --views >= 3, --size >= 32, --threads >= 1");
    return a;
}

// Mean of the "Features: N" lines COLMAP's feature_extractor logs per image (0 if none).
double mean_features(const std::string& log_path) {
    std::ifstream in(log_path);
    std::string line;
    double sum = 0.0;
    int images = 0;
    while (std::getline(in, line)) {
        const std::size_t at = line.find("Features:");
        if (at == std::string::npos)
            continue;
        sum += std::atof(line.c_str() + at + 9);
        ++images;
    }
    return images ? sum / images : 0.0;
}

struct Totals {
    int scenes = 0, registered = 0, views = 0;
    double rotation = 0.0, features = 0.0;
};

// One capture: write the views' images, run COLMAP, print a row and add it to the totals.
void run_capture(const std::string& name, const std::string& variant, const render::Views& views,
                 const std::vector<geom::Camera>& cameras, const fs::path& work, const Args& args,
                 Totals& totals) {
    std::string folder = name + "_" + variant;
    std::replace(folder.begin(), folder.end(), '/', '_');
    const fs::path dir = work / folder;
    fs::create_directories(dir);
    std::vector<std::string> files;
    std::vector<int> indices;
    const std::vector<io::Image> images = io::rgb_images(views);
    for (std::size_t i = 0; i < images.size(); ++i) {
        // COLMAP's image names map back to views by index ("007.png").
        files.push_back((dir / fs::path(io::image_name(static_cast<int>(i))).filename()).string());
        indices.push_back(static_cast<int>(i));
        io::write_png(files.back(), images[i]);
    }
    io::ColmapOptions options;
    options.num_threads = args.threads;
    options.step_timeout_s = args.timeout_s;
    options.single_camera = false; // the rigs draw a field of view per view
    if (!args.default_mapper) {
        options.mapper_args = kSmallImageMapper;
        options.matcher_args = kSmallImageMatcher;
    }
    options.log_path = (dir / "colmap.log").string();
    fs::remove(options.log_path);
    const io::ColmapResult r = io::run_colmap_on_files(files, indices, options);
    std::vector<std::optional<geom::Camera>> predicted(cameras.size());
    if (r.ok())
        for (std::size_t i = 0; i < r.views.size(); ++i)
            predicted[static_cast<std::size_t>(r.views[i])] = r.cameras[i];
    const eval::PartialScores scores = eval::score_with_failures(predicted, cameras, std::nullopt);
    const double features = mean_features(options.log_path);
    std::printf("%-16s %-10s %-10s %3d/%-3zu %8.3f %9.0f %8.1f  %s\n", name.c_str(),
                variant.c_str(), io::colmap_status_name(r.status), r.registered(), cameras.size(),
                scores.rotation_accuracy(), features, r.wall_s, r.reason.c_str());
    std::fflush(stdout);
    ++totals.scenes;
    totals.registered += r.registered();
    totals.views += static_cast<int>(cameras.size());
    totals.rotation += scores.rotation_accuracy();
    totals.features += features;
}

} // namespace

int main(int argc, char** argv) {
    const bench::BenchOptions common = bench::parse_options(argc, argv, kUsage);
    try {
        const Args args = parse(common.rest);
        const bool temporary = args.work.empty();
        const fs::path work =
            temporary ? fs::temp_directory_path() / "gcray-colmap-textures" : fs::path(args.work);
        fs::create_directories(work);
        Context ctx(common.device);
        bench::print_banner(ctx, "COLMAP on dense captures of solid-textured scenes");
        std::printf("%d views of %dx%d per capture, COLMAP %d threads, mapper thresholds %s\n\n",
                    args.views, args.size, args.size, args.threads,
                    args.default_mapper ? "COLMAP's defaults"
                                        : "for small images (and guided matching)");
        std::printf("%-16s %-10s %-10s %7s %8s %9s %8s  %s\n", "scene", "variant", "status", "reg",
                    "rot@15", "features", "wall_s", "reason");
        render::Renderer renderer(ctx);
        std::map<std::string, Totals> totals;
        auto capture = [&](const std::string& name, const std::string& variant,
                           const std::function<render::Views()>& render,
                           const std::vector<geom::Camera>& cameras) {
            run_capture(name, variant, render(), cameras, work, args, totals[variant]);
        };
        // The dense rig of `seed`, and the independent one when asked for.
        auto rigs = [&](std::uint64_t seed) {
            scenes::CameraRanges dense;
            dense.low_discrepancy = true;
            std::vector<std::pair<std::string, std::vector<geom::Camera>>> out = {
                {"", scenes::sample_cameras(seed, args.views, args.size, args.size, dense)}};
            if (args.iid_rig)
                out.push_back(
                    {"/iid", scenes::sample_cameras(seed, args.views, args.size, args.size)});
            return out;
        };

        // Procedural objects: the rig, light and object of SceneSource's / gcray render's scene.
        int found = 0;
        for (std::uint64_t seed = 0; found < args.objects; ++seed) {
            scenes::ProceduralObject object = scenes::ProceduralObject::generate(seed);
            if (object.colour_mode != scenes::ColourMode::Solid)
                continue;
            ++found;
            const render::RenderSettings settings = scenes::with_scene_lighting({}, seed);
            const std::string name = "proc_" + std::to_string(seed) + "_" +
                                     scenes::texture_kind_name(object.texture.kind);
            const auto rig = rigs(data::rig_seed(seed));
            for (const auto& [suffix, cams] : rig)
                capture(
                    name, "solid" + suffix, [&] { return renderer.render(object, cams, settings); },
                    cams);
            if (!args.baseline)
                continue;
            const std::vector<geom::Camera>& cameras = rig[0].second;
            for (scenes::ColourMode mode :
                 {scenes::ColourMode::Uniform, scenes::ColourMode::Checker}) {
                scenes::ProceduralObject old = object;
                old.colour_mode = mode;
                capture(
                    name, mode == scenes::ColourMode::Uniform ? "uniform" : "checker",
                    [&] { return renderer.render(old, cameras, settings); }, cameras);
            }
        }

        // CGAL meshes, normalised to the unit sphere, with gcray render --texture's texture.
        const fs::path meshes = work / "meshes";
        fs::create_directories(meshes);
        const std::string archive = io::cgal_data_archive().value_or("").string();
        for (std::size_t i = 0; i < args.meshes.size(); ++i) {
            const std::string member = "data/meshes/" + args.meshes[i] + ".off";
            const std::string cmd = "tar -xzf '" + archive + "' -C '" + meshes.string() + "' '" +
                                    member + "' 2>/dev/null";
            if (archive.empty() || std::system(cmd.c_str()) != 0) {
                std::printf("%-12s cannot extract %s from the CGAL data archive '%s' (Debian "
                            "package libcgal-demo)\n",
                            args.meshes[i].c_str(), member.c_str(), archive.c_str());
                continue;
            }
            geom::TriangleMesh mesh = io::read_mesh(meshes / member);
            geom::normalize_to_unit_sphere(mesh);
            const render::DeviceMesh device_mesh(ctx, mesh);
            const std::uint64_t rig_seed = scenes::derive_seed(0x6d657368ull, i);
            render::RenderSettings settings = scenes::with_scene_lighting({}, rig_seed);
            settings.mesh_texture = scenes::sample_solid_texture(rig_seed);
            const std::string name =
                args.meshes[i] + "_" + scenes::texture_kind_name(settings.mesh_texture->kind);
            const auto rig = rigs(rig_seed);
            for (const auto& [suffix, cams] : rig)
                capture(
                    name, "solid" + suffix,
                    [&] { return renderer.render(device_mesh, cams, settings); }, cams);
            const std::vector<geom::Camera>& cameras = rig[0].second;
            if (args.baseline) {
                settings.mesh_texture.reset();
                capture(
                    name, "uniform",
                    [&] { return renderer.render(device_mesh, cameras, settings); }, cameras);
            }
        }

        std::printf("\n");
        for (const auto& [variant, t] : totals)
            std::printf("%-10s %2d scenes: %d/%d views registered (%.1f%%), mean rot@15 %.3f, "
                        "mean %.0f features per view\n",
                        variant.c_str(), t.scenes, t.registered, t.views,
                        100.0 * t.registered / std::max(t.views, 1),
                        t.rotation / std::max(t.scenes, 1), t.features / std::max(t.scenes, 1));
        if (temporary)
            fs::remove_all(work);
        return 0;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "bench_colmap_textures: %s\n%s", e.what(), kUsage);
        return 1;
    }
}
