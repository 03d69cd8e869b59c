// `gcray render`: writes datasets in the on-disk layout of io/dataset.hpp (DESIGN.md section 7):
// procedural scenes from seeds, or scenes rendered from mesh files, each written to a temporary
// folder and renamed into place when complete, with a progress bar on a terminal.
#include "examples/gcray/commands.hpp"

#include "io/dataset.hpp"
#include "io/mesh_io.hpp"
#include "io/sdf_mesh.hpp"
#include "model/data/scene_source.hpp"
#include "model/geometry/mesh_normalize.hpp"
#include "model/render/device_mesh.hpp"
#include "model/render/renderer.hpp"
#include "model/scenes/camera_sampling.hpp"
#include "model/scenes/lighting.hpp"
#include "model/scenes/random.hpp"
#include "model/scenes/solid_texture.hpp"
#include "runtime/error.hpp"
#include "runtime/json.hpp"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <set>
#include <string>
#include <vector>

#include <unistd.h>

namespace gcray::cli {

namespace {

namespace fs = std::filesystem;

constexpr const char* kGenerator = "gcray render 1";

const char* kHelp =
    "usage: gcray render --out DIR (--procedural --seeds A:B | --mesh FILE... | --meshes-from "
    "DIR)\n"
    "                    [--views N] [--size PX] [--seed S] [--texture]\n"
    "                    [--gt-mesh-resolution G] [--overwrite] [--device SEL] [--json]\n"
    "       gcray render --check --out DIR\n\n"
    "Renders scenes into DIR, one folder per scene (images/NNN.png, masks/NNN.png,\n"
    "cameras.json, scene.json; object.json for procedural objects, mesh.ply for meshes),\n"
    "and lists them in DIR/dataset.json.\n\n"
    "  --procedural --seeds A:B  procedural objects of seeds A, A+1, ..., B-1 (folders "
    "proc_NNNNNN)\n"
    "  --mesh FILE...            meshes (PLY, OBJ, STL, OFF), normalised to the unit sphere;\n"
    "                            the folder is the file's stem; repeat or list several\n"
    "  --meshes-from DIR         every mesh file directly in DIR\n"
    "  --views N                 cameras per scene (default 8)\n"
    "  --size PX                 square image size (default 64)\n"
    "  --seed S                  camera rig and light seed offset (default 0: the rigs and\n"
    "                            lights of the training source, model/data/scene_source.hpp)\n"
    "  --texture                 a seeded solid texture (noise, marble, cells, dots or grid;\n"
    "                            model/scenes/solid_texture.hpp) on every mesh, and on every\n"
    "                            procedural object that would otherwise have a uniform colour;\n"
    "                            a mesh's is sample_solid_texture(camera_seed of scene.json)\n"
    "  --gt-mesh-resolution G    procedural scenes also get mesh.ply, marching cubes of the\n"
    "                            analytic SDF on a G^3 grid over [-1.05, 1.05]^3 (default 96;\n"
    "                            0: none). object.json holds the exact surface either way\n"
    "  --overwrite               replace existing scene folders (else they are an error)\n"
    "  --check                   load every scene listed in DIR/dataset.json and check it\n"
    "  --json                    print a JSON summary on stdout\n\n"
    "Each scene has its own light (scenes::sample_lighting): direction over the upper\n"
    "hemisphere, ambient and diffuse terms that keep every view lit.\n\n"
    "Exit codes: 0 ok, 1 usage, 2 bad input (missing mesh, existing scene, malformed scene),\n"
    "3 device error.\n";

struct Job {
    std::string name;
    bool procedural = true;
    std::uint64_t seed = 0; // procedural object seed
    fs::path mesh;          // mesh file
    std::uint64_t camera_seed = 0;
    std::uint64_t light_seed = 0; // of the light and of a mesh's texture
};

bool is_mesh_file(const fs::path& p) {
    std::string ext = p.extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    return ext == ".ply" || ext == ".obj" || ext == ".stl" || ext == ".off";
}

// "--mesh a b --mesh=c" -> {a, b, c}; the rest of the arguments go to the option parser, which
// keeps one value per option.
std::vector<std::string> take_meshes(std::vector<std::string>& args) {
    std::vector<std::string> meshes, rest;
    for (std::size_t i = 0; i < args.size(); ++i) {
        if (args[i].rfind("--mesh=", 0) == 0) {
            meshes.push_back(args[i].substr(7));
        } else if (args[i] == "--mesh") {
            const std::size_t before = meshes.size();
            while (i + 1 < args.size() && args[i + 1].rfind("--", 0) != 0)
                meshes.push_back(args[++i]);
            if (meshes.size() == before)
                throw UsageError("option --mesh needs at least one file");
        } else {
            rest.push_back(args[i]);
        }
    }
    args = rest;
    return meshes;
}

std::pair<std::uint64_t, std::uint64_t> parse_seeds(const std::string& text) {
    const std::size_t colon = text.find(':');
    auto number = [&](const std::string& s) {
        if (s.empty() || s.find_first_not_of("0123456789") != std::string::npos)
            throw UsageError("--seeds needs A:B with integers 0 <= A < B, got '" + text + "'");
        return static_cast<std::uint64_t>(std::stoull(s));
    };
    if (colon == std::string::npos)
        throw UsageError("--seeds needs A:B (seeds A .. B-1), got '" + text + "'");
    const std::uint64_t a = number(text.substr(0, colon)), b = number(text.substr(colon + 1));
    if (a >= b)
        throw UsageError("--seeds needs A < B, got '" + text + "'");
    return {a, b};
}

// Progress on stderr: a bar redrawn in place on a terminal, else a log line per 10%.
class Progress {
  public:
    explicit Progress(std::size_t total) : total_(total), tty_(::isatty(STDERR_FILENO) != 0) {}
    void step(std::size_t done, const std::string& name) {
        if (tty_) {
            const int width = 30;
            const int filled = static_cast<int>(width * done / total_);
            std::fprintf(stderr, "\r[%s%s] %zu/%zu %-24s",
                         std::string(static_cast<std::size_t>(filled), '#').c_str(),
                         std::string(static_cast<std::size_t>(width - filled), ' ').c_str(), done,
                         total_, name.c_str());
            if (done == total_)
                std::fprintf(stderr, "\n");
        } else {
            const std::size_t decile = 10 * done / total_;
            if (decile > last_decile_ || done == total_) {
                std::fprintf(stderr, "render: %zu/%zu scenes (%zu%%), last %s\n", done, total_,
                             100 * done / total_, name.c_str());
                last_decile_ = decile;
            }
        }
        std::fflush(stderr);
    }

  private:
    std::size_t total_;
    bool tty_;
    std::size_t last_decile_ = 0;
};

int check_dataset(const fs::path& out, bool json) {
    const std::vector<fs::path> scenes = io::read_dataset_index(out);
    std::size_t views = 0;
    for (const fs::path& s : scenes)
        views += io::load_scene(s).scene.cameras.size(); // throws naming the file
    if (json)
        std::printf("{\"dataset\": %s, \"scenes\": %zu, \"views\": %zu, \"ok\": true}\n",
                    json_quote(out.string()).c_str(), scenes.size(), views);
    else
        std::printf("%s: %zu scenes, %zu views, all load\n", out.string().c_str(), scenes.size(),
                    views);
    return kExitOk;
}

} // namespace

int run_render(const std::vector<std::string>& raw_args) {
    std::vector<std::string> args = raw_args;
    const std::vector<std::string> mesh_args = take_meshes(args);
    Options opt(
        args, {"help", "json", "procedural", "overwrite", "check", "texture"},
        {"out", "seeds", "meshes-from", "views", "size", "seed", "device", "gt-mesh-resolution"});
    if (opt.has("help")) {
        std::printf("%s", kHelp);
        return kExitOk;
    }
    if (!opt.has("out"))
        throw UsageError("--out DIR is required");
    const fs::path out = opt.get("out");
    const bool json = opt.has("json");
    if (opt.has("check"))
        return check_dataset(out, json);

    const int sources = (opt.has("procedural") ? 1 : 0) + (mesh_args.empty() ? 0 : 1) +
                        (opt.has("meshes-from") ? 1 : 0);
    if (sources != 1)
        throw UsageError("give exactly one of --procedural --seeds A:B, --mesh FILE..., "
                         "--meshes-from DIR");
    if (opt.has("procedural") != opt.has("seeds"))
        throw UsageError("--procedural and --seeds A:B go together");
    const long views = opt.get_int("views", 8), size = opt.get_int("size", 64);
    const long seed_offset = opt.get_int("seed", 0);
    const long gt_res = opt.get_int("gt-mesh-resolution", 96);
    if (views < 1 || views > 1000)
        throw UsageError("--views must be in [1, 1000]");
    if (size < 8 || size > 4096)
        throw UsageError("--size must be in [8, 4096]");
    if (seed_offset < 0)
        throw UsageError("--seed must be >= 0");
    if (gt_res != 0 && (gt_res < 8 || gt_res > 512))
        throw UsageError("--gt-mesh-resolution must be 0 or in [8, 512]");
    const auto camera_seed = [&](std::uint64_t base) {
        return seed_offset == 0
                   ? base
                   : scenes::derive_seed(base, static_cast<std::uint64_t>(seed_offset));
    };

    std::vector<Job> jobs;
    if (opt.has("procedural")) {
        const auto [a, b] = parse_seeds(opt.get("seeds"));
        for (std::uint64_t s = a; s < b; ++s) {
            char name[40];
            std::snprintf(name, sizeof name, "proc_%06llu", static_cast<unsigned long long>(s));
            // The light of SceneSource's scene s is sample_lighting(s).
            jobs.push_back({name, true, s, {}, camera_seed(data::rig_seed(s)), camera_seed(s)});
        }
    } else {
        std::vector<fs::path> files(mesh_args.begin(), mesh_args.end());
        if (opt.has("meshes-from")) {
            const fs::path dir = opt.get("meshes-from");
            if (!fs::is_directory(dir))
                throw InvalidArgument(dir.string() + ": not a directory (--meshes-from)");
            for (const auto& e : fs::directory_iterator(dir))
                if (e.is_regular_file() && is_mesh_file(e.path()))
                    files.push_back(e.path());
            std::sort(files.begin(), files.end());
            if (files.empty())
                throw InvalidArgument(dir.string() + ": no .ply, .obj, .stl or .off files");
        }
        std::set<std::string> names;
        for (std::size_t i = 0; i < files.size(); ++i) {
            if (!fs::is_regular_file(files[i]))
                throw InvalidArgument(files[i].string() + ": mesh file does not exist");
            const std::string name = files[i].stem().string();
            if (!names.insert(name).second)
                throw InvalidArgument(files[i].string() + ": a second mesh named '" + name +
                                      "' (scene folders are named by the file's stem)");
            const std::uint64_t rig = camera_seed(scenes::derive_seed(0x6d657368ull, i));
            jobs.push_back({name, false, 0, files[i], rig, rig});
        }
    }
    // Refuse before rendering anything, so an existing dataset is left as it was.
    if (!opt.has("overwrite"))
        for (const Job& job : jobs)
            if (fs::exists(out / job.name))
                throw InvalidArgument((out / job.name).string() +
                                      ": scene folder already exists (use --overwrite)");
    std::error_code ec;
    fs::create_directories(out, ec);
    if (ec)
        throw InvalidArgument(out.string() + ": cannot create output folder: " + ec.message());

    Context ctx(opt.get("device"));
    render::Renderer renderer(ctx);
    Progress progress(jobs.size());
    const auto start = std::chrono::steady_clock::now();
    const int w = static_cast<int>(size), n_views = static_cast<int>(views);
    const bool texture = opt.has("texture");
    for (std::size_t j = 0; j < jobs.size(); ++j) {
        const Job& job = jobs[j];
        io::Scene scene;
        io::SceneInfo info;
        const std::vector<geom::Camera> cameras =
            scenes::sample_cameras(job.camera_seed, n_views, w, w);
        render::Views rendered;
        render::RenderSettings settings = scenes::with_scene_lighting({}, job.light_seed);
        if (job.procedural) {
            scene.object = scenes::ProceduralObject::generate(job.seed);
            scene.object_seed = job.seed;
            if (texture && scene.object->colour_mode != scenes::ColourMode::Solid) {
                scene.object->colour_mode = scenes::ColourMode::Solid;
                scene.object->texture = scenes::sample_solid_texture(job.seed);
            }
            rendered = renderer.render(*scene.object, cameras, settings);
            info.source = "procedural";
            info.seed = job.seed;
            info.gt_surface = "object.json"; // exact; mesh.ply is approximate
            if (gt_res > 0)
                scene.mesh = io::procedural_mesh(*scene.object, static_cast<int>(gt_res));
        } else {
            geom::TriangleMesh mesh = io::read_mesh(job.mesh);
            geom::normalize_to_unit_sphere(mesh);
            const render::DeviceMesh device_mesh(ctx, mesh);
            if (texture)
                settings.mesh_texture = scenes::sample_solid_texture(job.light_seed);
            rendered = renderer.render(device_mesh, cameras, settings);
            scene.mesh = std::move(mesh);
            info.source = "mesh";
            info.mesh_file = fs::absolute(job.mesh).string();
            info.gt_surface = "mesh.ply";
        }
        scene.images = io::rgb_images(rendered);
        scene.masks = io::mask_images(rendered);
        for (int i = 0; i < n_views; ++i)
            scene.cameras.push_back({io::image_name(i), cameras[static_cast<std::size_t>(i)]});
        info.camera_seed = job.camera_seed;
        info.views = n_views;
        info.width = info.height = w;
        info.generator = kGenerator;
        scene.info = info;
        io::write_scene(out / job.name, scene, opt.has("overwrite"));
        progress.step(j + 1, job.name);
    }
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

    // The index lists every scene of the folder: earlier runs' and this one's.
    std::vector<std::string> names;
    if (fs::exists(out / "dataset.json"))
        for (const fs::path& p : io::read_dataset_index(out))
            names.push_back(p.filename().string());
    for (const Job& job : jobs)
        names.push_back(job.name);
    io::write_dataset_index(out, names);

    if (json) {
        std::printf("{\"out\": %s, \"scenes\": [", json_quote(out.string()).c_str());
        for (std::size_t j = 0; j < jobs.size(); ++j)
            std::printf("%s%s", j ? ", " : "", json_quote(jobs[j].name).c_str());
        std::printf("], \"views\": %d, \"size\": %d, \"seconds\": %.3f, \"device\": %s}\n", n_views,
                    w, seconds, json_quote(ctx.device().name).c_str());
    } else {
        std::printf("wrote %zu scenes (%d views of %dx%d) to %s in %.2f s (%.1f scenes/s) on %s\n",
                    jobs.size(), n_views, w, w, out.string().c_str(), seconds,
                    static_cast<double>(jobs.size()) / std::max(seconds, 1e-9),
                    ctx.device().name.c_str());
    }
    return kExitOk;
}

} // namespace gcray::cli
