// bench_colmap_baseline: the COLMAP baseline on every scene folder under a root (the on-disk
// layout of DESIGN.md section 7: images/NNN.png, cameras.json), one line per scene: status,
// views registered, rotation @15 deg, translation @0.1 and aligned-centre @0.1 accuracy against
// cameras.json, scored by the rule gcray eval uses (unregistered views are misses), and wall time.
// Host only; runs Debian's colmap.
#include "bench/support/bench_util.hpp"
#include "io/cameras_json.hpp"
#include "io/colmap_runner.hpp"
#include "model/eval/evaluation.hpp"
#include "runtime/error.hpp"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace fs = std::filesystem;
using namespace gcray;

namespace {

const char* const kUsage =
    "bench_colmap_baseline: COLMAP (CPU SIFT, exhaustive matching, mapper) on scene folders\n"
    "usage: bench_colmap_baseline ROOT [--views N] [--timeout S] [--threads T] [--keep]\n"
    "                             [--mapper-arg ARG ...]\n"
    "  ROOT         a folder of scenes, each with images/NNN.png and optionally cameras.json\n"
    "  --views N    use the first N images of each scene (default: all)\n"
    "  --timeout S  wall-clock limit per colmap step in seconds (default 300)\n"
    "  --threads T  SIFT / matching / mapper threads (default 2)\n"
    "  --keep       keep each work dir (database, models, log) and print where it is\n"
    "  --mapper-arg ARG  pass ARG to colmap mapper (repeat; e.g. --mapper-arg\n"
    "               --Mapper.init_min_num_inliers --mapper-arg 15)\n";

struct Args {
    std::string root;
    int views = 0;
    double timeout_s = 300.0;
    int threads = 2;
    bool keep = false;
    std::vector<std::string> mapper_args;
};

Args parse(int argc, char** argv) {
    Args a;
    for (int i = 1; i < argc; ++i) {
        const std::string arg = argv[i];
        auto value = [&]() -> std::string {
            if (i + 1 >= argc)
                throw InvalidArgument(arg + " needs a value");
            return argv[++i];
        };
        auto number = [&]() -> double {
            const std::string v = value();
            size_t used = 0;
            double x = 0.0;
            try {
                x = std::stod(v, &used);
            } catch (const std::exception&) {
                used = 0;
            }
            if (used == 0 || used != v.size())
                throw InvalidArgument(arg + " needs a number, got '" + v + "'");
            return x;
        };
        if (arg == "--views")
            a.views = static_cast<int>(number());
        else if (arg == "--timeout")
            a.timeout_s = number();
        else if (arg == "--threads")
            a.threads = static_cast<int>(number());
        else if (arg == "--keep")
            a.keep = true;
        else if (arg == "--mapper-arg")
            a.mapper_args.push_back(value());
        else if (arg == "-h" || arg == "--help")
            throw InvalidArgument("");
        else if (a.root.empty() && arg.rfind("--", 0) != 0)
            a.root = arg;
        else
            throw InvalidArgument("unknown argument '" + arg + "'");
    }
    if (a.root.empty())
        throw InvalidArgument("no scene folder given");
    return a;
}

// View indices of images/NNN.png in a scene, ascending.
std::vector<int> scene_views(const fs::path& images) {
    std::vector<int> views;
    for (const auto& e : fs::directory_iterator(images)) {
        const std::string stem = e.path().stem().string();
        if (e.path().extension() == ".png" && !stem.empty() &&
            stem.find_first_not_of("0123456789") == std::string::npos)
            views.push_back(std::stoi(stem));
    }
    std::sort(views.begin(), views.end());
    return views;
}

// Ground-truth cameras by view index from cameras.json ("images/NNN.png" names).
std::map<int, geom::Camera> truth_by_view(const fs::path& scene) {
    std::map<int, geom::Camera> truth;
    const fs::path file = scene / "cameras.json";
    if (!fs::is_regular_file(file))
        return truth;
    for (const io::ViewCamera& v : io::read_cameras_json(file.string()).views)
        truth[std::stoi(fs::path(v.image).stem().string())] = v.camera;
    return truth;
}

// The rule `gcray eval` uses (model/eval/evaluation.hpp): unregistered views and failed runs
// are misses, never dropped.
eval::PartialScores score(const io::ColmapResult& r, const std::map<int, geom::Camera>& truth) {
    std::vector<std::optional<geom::Camera>> predicted;
    std::vector<geom::Camera> gt;
    for (std::size_t i = 0; i < r.views.size(); ++i) {
        const auto it = truth.find(r.views[i]);
        if (it == truth.end())
            throw InvalidArgument("cameras.json has no camera for view " +
                                  std::to_string(r.views[i]));
        gt.push_back(it->second);
        predicted.push_back(r.ok() ? r.cameras[i] : std::nullopt);
    }
    return eval::score_with_failures(predicted, gt, std::nullopt);
}

} // namespace

int main(int argc, char** argv) {
    Args args;
    try {
        args = parse(argc, argv);
    } catch (const std::exception& e) {
        if (e.what()[0] != '\0')
            std::fprintf(stderr, "bench_colmap_baseline: %s\n", e.what());
        std::fputs(kUsage, stderr);
        return 2;
    }
    if (!fs::is_directory(args.root)) {
        std::fprintf(stderr, "bench_colmap_baseline: '%s' is not a folder\n", args.root.c_str());
        return 1;
    }
    std::vector<fs::path> scenes;
    for (const auto& e : fs::directory_iterator(args.root))
        if (fs::is_directory(e.path() / "images"))
            scenes.push_back(e.path());
    std::sort(scenes.begin(), scenes.end());
    if (scenes.empty()) {
        std::fprintf(stderr, "bench_colmap_baseline: no scene folders with images/ in '%s'\n",
                     args.root.c_str());
        return 1;
    }

    io::ColmapOptions options;
    options.step_timeout_s = args.timeout_s;
    options.num_threads = args.threads;
    options.keep_work_dir = args.keep;
    options.mapper_args = args.mapper_args;

    std::printf("%-24s %3s %-12s %5s %8s %8s %8s %8s  %s\n", "scene", "N", "status", "reg",
                "rot@15", "trans@.1", "ctr@.1", "wall_s", "reason");
    int ok = 0, registered = 0, total_views = 0;
    double rot_sum = 0.0, trans_sum = 0.0, centre_sum = 0.0, wall_sum = 0.0;
    int scored = 0;
    for (const fs::path& scene : scenes) {
        const std::string name = scene.filename().string();
        try {
            std::vector<int> views = scene_views(scene / "images");
            if (args.views > 0 && static_cast<int>(views.size()) > args.views)
                views.resize(static_cast<size_t>(args.views));
            const std::map<int, geom::Camera> truth = truth_by_view(scene);
            const io::ColmapResult r = io::run_colmap((scene / "images").string(), views, options);
            std::string rot = "-", trans = "-", centre = "-";
            if (!truth.empty()) {
                const eval::PartialScores sc = score(r, truth);
                rot_sum += sc.rotation_accuracy();
                trans_sum += sc.translation_accuracy();
                centre_sum += sc.centre_accuracy();
                ++scored;
                rot = bench::fmt(sc.rotation_accuracy(), 3);
                trans = bench::fmt(sc.translation_accuracy(), 3);
                centre = bench::fmt(sc.centre_accuracy(), 3);
            }
            ok += r.ok() ? 1 : 0;
            registered += r.registered();
            total_views += static_cast<int>(views.size());
            wall_sum += r.wall_s;
            const std::string kept = r.work_dir.empty() ? "" : " [" + r.work_dir + "]";
            std::printf("%-24s %3zu %-12s %2d/%-2zu %8s %8s %8s %8.2f  %s%s\n", name.c_str(),
                        views.size(), io::colmap_status_name(r.status), r.registered(),
                        views.size(), rot.c_str(), trans.c_str(), centre.c_str(), r.wall_s,
                        r.reason.c_str(), kept.c_str());
        } catch (const std::exception& e) {
            std::printf("%-24s error: %s\n", name.c_str(), e.what());
        }
        std::fflush(stdout);
    }
    const auto mean = [&](double sum) { return scored ? bench::fmt(sum / scored, 3) : "-"; };
    std::printf("\n%zu scenes: %d with a model, %d/%d views registered, mean rot@15 %s, "
                "trans@0.1 %s, centre@0.1 %s, %.1f s in all\n",
                scenes.size(), ok, registered, total_views, mean(rot_sum).c_str(),
                mean(trans_sum).c_str(), mean(centre_sum).c_str(), wall_sum);
    return 0;
}
