// `gcray reconstruct`: unposed photos in, cameras and a mesh out (DESIGN.md section 8), through
// io/reconstruction.hpp (inputs checked and cropped before the device is touched) and
// io/reconstruction_files.hpp (the output folder written all or nothing).
#include "examples/gcray/commands.hpp"

#include "io/atomic_file.hpp"
#include "io/camera_io.hpp"
#include "io/cameras_json.hpp"
#include "io/checkpoint.hpp"
#include "io/reconstruction.hpp"
#include "io/reconstruction_files.hpp"
#include "model/eval/evaluation.hpp"
#include "model/net/config.hpp"
#include "runtime/error.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <set>
#include <string>
#include <vector>

#include <unistd.h>

namespace gcray::cli {

namespace {

namespace fs = std::filesystem;

const char* kHelp =
    "usage: gcray reconstruct IMAGE IMAGE [IMAGE ...] --out DIR [--masks DIR] [--weights PATH]\n"
    "                         [--steps K] [--seed S] [--focal F | --intrinsics FILE]\n"
    "                         [--mesh-resolution G] [--dense-sdf] [--background-tolerance T]\n"
    "                         [--overwrite] [--truth cameras.json] [--device SEL]\n"
    "                         [--profile trace.json] [--json]\n\n"
    "Recovers the cameras of 2 to 8 unposed photos of one object and its surface. Each photo is\n"
    "cut to a square around the object's mask (15% margin) and resampled to the model's 64x64;\n"
    "the SDF-conditioned ray diffusion samples every patch's ray, cameras are fitted to the rays\n"
    "and mapped back to the photo's pixels, and the SDF's zero level set becomes the mesh.\n\n"
    "  --out DIR              output folder (written complete or not at all): mesh.ply,\n"
    "                         cameras.json, colmap/{cameras,images,points3D}.txt,\n"
    "                         transforms.json, preview.png, reconstruction.json\n"
    "  --masks DIR            masks named like the photos (DIR/<photo file name>, or its stem\n"
    "                         with .png); without one a photo's alpha channel is the mask, else\n"
    "                         the pixels that differ from the border's colour (plain backdrop)\n"
    "  --weights PATH         weights.safetensors, a training checkpoint (its EMA) or a folder\n"
    "                         holding weights.safetensors (default $GCRAY_WEIGHTS, else the\n"
    "                         source tree's weights/)\n"
    "  --steps K              K deterministic DDIM steps (default 0: all T ancestral steps)\n"
    "  --seed S               the sampler's noise (default 0)\n"
    "  --focal F              known focal length in pixels, the same for every photo\n"
    "                         (principal point at each photo's centre)\n"
    "  --intrinsics FILE      known K per photo: a cameras.json whose entries name the photos'\n"
    "                         file names (only K is used)\n"
    "  --mesh-resolution G    the SDF lattice for marching cubes (default 128)\n"
    "  --dense-sdf            evaluate the SDF at every lattice point (default: only near its\n"
    "                         surface, the same mesh where |grad SDF| <= 2, about 3x faster)\n"
    "  --background-tolerance T  0..255 colour difference of the background rule (default 24)\n"
    "  --overwrite            replace an existing --out folder\n"
    "  --truth FILE           known cameras (a cameras.json naming the photos' file names):\n"
    "                         print the pose errors (DESIGN.md section 9's metrics)\n"
    "  --device SEL           OpenCL device (index or name substring)\n"
    "  --profile FILE         a Chrome trace of every kernel (opens in Perfetto)\n"
    "  --json                 print reconstruction.json on stdout\n\n"
    "Cameras are in the frame of the first photo (R = I, at distance 1 from the object centre).\n"
    "Exit codes: 0 ok, 1 usage, 2 bad input (naming the file; nothing is written), 3 device.\n";

const std::vector<std::string> kFlags = {"overwrite", "json", "help", "dense-sdf"};
const std::vector<std::string> kValued = {"out",
                                          "masks",
                                          "weights",
                                          "steps",
                                          "seed",
                                          "focal",
                                          "intrinsics",
                                          "device",
                                          "profile",
                                          "mesh-resolution",
                                          "background-tolerance",
                                          "truth"};

// Photos are the arguments that are neither options nor their values.
std::vector<std::string> take_positional(std::vector<std::string>& args) {
    std::vector<std::string> photos, rest;
    for (std::size_t i = 0; i < args.size(); ++i) {
        const std::string& a = args[i];
        if (a.rfind("--", 0) != 0) {
            photos.push_back(a);
            continue;
        }
        rest.push_back(a);
        const std::string name = a.substr(2);
        bool valued = false;
        for (const std::string& v : kValued)
            valued = valued || v == name;
        if (valued && i + 1 < args.size())
            rest.push_back(args[++i]);
    }
    args = rest;
    return photos;
}

std::string mask_for(const std::string& masks_dir, const std::string& image) {
    if (masks_dir.empty())
        return "";
    const fs::path name = fs::path(image).filename();
    const fs::path same = fs::path(masks_dir) / name;
    if (fs::exists(same))
        return same.string();
    const fs::path png = fs::path(masks_dir) / name.stem().concat(".png");
    if (fs::exists(png))
        return png.string();
    throw InvalidArgument(same.string() + ": no mask for " + image + " in --masks " + masks_dir);
}

// The cameras of `file` for the photos, matched by file name (the known poses of --truth or the
// known intrinsics of --intrinsics). Throws InvalidArgument naming the file for a photo it lacks
// or a camera whose size is not the photo's.
std::vector<geom::Camera> cameras_for_photos(const std::string& file,
                                             const std::vector<io::PreparedPhoto>& photos) {
    const io::CameraSet set = io::read_cameras_json(file);
    std::vector<geom::Camera> out;
    for (const io::PreparedPhoto& p : photos) {
        const std::string name = fs::path(p.image).filename().string();
        const io::ViewCamera* found = nullptr;
        for (const io::ViewCamera& v : set.views)
            if (fs::path(v.image).filename().string() == name)
                found = &v;
        if (!found)
            throw InvalidArgument(file + ": no camera for " + name);
        if (found->camera.width != p.view.source_width ||
            found->camera.height != p.view.source_height)
            throw InvalidArgument(
                file + ": the camera of " + name + " is " + std::to_string(found->camera.width) +
                "x" + std::to_string(found->camera.height) + ", the photo " +
                std::to_string(p.view.source_width) + "x" + std::to_string(p.view.source_height));
        out.push_back(found->camera);
    }
    return out;
}

// Known K per photo: from --focal (principal point at the centre) or --intrinsics FILE.
std::vector<Eigen::Matrix3d> known_intrinsics(const Options& opt,
                                              const std::vector<io::PreparedPhoto>& photos) {
    std::vector<Eigen::Matrix3d> out;
    if (opt.has("focal")) {
        const double f = opt.get_double("focal", 0.0);
        if (!(f > 0.0) || !std::isfinite(f))
            throw UsageError("--focal must be a positive number of pixels");
        for (const io::PreparedPhoto& p : photos) {
            Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
            K(0, 0) = K(1, 1) = f;
            K(0, 2) = 0.5 * p.view.source_width;
            K(1, 2) = 0.5 * p.view.source_height;
            out.push_back(K);
        }
    } else if (opt.has("intrinsics")) {
        for (const geom::Camera& c : cameras_for_photos(opt.get("intrinsics"), photos))
            out.push_back(c.K);
    }
    return out;
}

// Stage progress on stderr: one rewritten line on a terminal, else a line per stage.
class StageProgress {
  public:
    explicit StageProgress(int stages) : stages_(stages), tty_(::isatty(STDERR_FILENO) != 0) {}
    void begin(const std::string& stage) {
        ++done_;
        if (tty_)
            std::fprintf(stderr, "\r[%d/%d] %-28s", done_, stages_, stage.c_str());
        else
            std::fprintf(stderr, "reconstruct: [%d/%d] %s\n", done_, stages_, stage.c_str());
        std::fflush(stderr);
    }
    void finish() {
        if (tty_)
            std::fprintf(stderr, "\r%-40s\r", "");
    }

  private:
    int stages_, done_ = 0;
    bool tty_;
};

} // namespace

int run_reconstruct(const std::vector<std::string>& raw) {
    std::vector<std::string> args = raw;
    const std::vector<std::string> images = take_positional(args);
    const Options opt(args, kFlags, kValued);
    if (opt.has("help")) {
        std::fputs(kHelp, stdout);
        return kExitOk;
    }
    if (!opt.has("out"))
        throw UsageError("--out DIR is required (see --help)");
    if (opt.has("focal") && opt.has("intrinsics"))
        throw UsageError("--focal and --intrinsics exclude each other");
    const long steps = opt.get_int("steps", 0), resolution = opt.get_int("mesh-resolution", 128);
    const long tolerance = opt.get_int("background-tolerance", 24);
    if (steps < 0)
        throw UsageError("--steps must be >= 0");
    if (tolerance < 0 || tolerance > 255)
        throw UsageError("--background-tolerance must be in 0..255");
    const fs::path out = opt.get("out");
    if (fs::exists(out) && !opt.has("overwrite"))
        throw UsageError(out.string() + " exists (pass --overwrite to replace it)");
    std::set<std::string> names;
    for (const std::string& image : images)
        if (!names.insert(io::colmap_image_name(image)).second)
            throw InvalidArgument(image + ": two photos share the file name " +
                                  io::colmap_image_name(image) +
                                  " (the camera files name photos by it)");

    StageProgress progress(7);
    const auto t0 = std::chrono::steady_clock::now();
    progress.begin("load weights");
    const std::string weights = io::trained_weights_file(weights_path(opt.get("weights")));
    const net::ModelConfig config = io::checkpoint_config(weights);
    if (images.size() < 2)
        throw InvalidArgument(std::to_string(images.size()) +
                              " photo(s): poses need at least 2 views of the object");
    if (static_cast<int>(images.size()) > config.max_views)
        throw InvalidArgument(std::to_string(images.size()) + " photos: the model (" + weights +
                              ") takes at most " + std::to_string(config.max_views));

    progress.begin("read and crop photos");
    data::CropSettings crop;
    crop.out_size = config.image_size;
    io::BackgroundMaskSettings background;
    background.tolerance = static_cast<int>(tolerance);
    std::vector<io::PhotoInput> inputs;
    for (const std::string& image : images)
        inputs.push_back({image, mask_for(opt.get("masks"), image)});
    const std::vector<io::PreparedPhoto> photos = io::prepare_photos(inputs, crop, background);
    const std::vector<geom::Camera> truth = opt.has("truth")
                                                ? cameras_for_photos(opt.get("truth"), photos)
                                                : std::vector<geom::Camera>{};
    io::ReconstructOptions ro;
    ro.intrinsics = known_intrinsics(opt, photos);
    ro.mesh_resolution = static_cast<int>(resolution);
    ro.dense_sdf = opt.has("dense-sdf");
    ro.sampler.kind = steps > 0 ? diffusion::SamplerKind::ddim : diffusion::SamplerKind::ddpm;
    ro.sampler.steps = static_cast<int>(steps);
    ro.sampler.seed = static_cast<std::uint64_t>(opt.get_int("seed", 0));
    const auto t_load = std::chrono::steady_clock::now();

    Context ctx(opt.get("device"));
    const std::string profile = opt.get("profile");
    ctx.profiler().set_enabled(!profile.empty());
    net::GCRayNet net(ctx, config, net::Limits{1, 1, 1});
    io::load_trained_weights(ctx, net, weights);
    const auto t_net = std::chrono::steady_clock::now();

    const io::Reconstruction r = io::reconstruct(
        ctx, net, photos, ro, [&](const std::string& stage) { progress.begin(stage); });

    io::ReconstructionRecord record;
    const auto seconds = [](auto a, auto b) {
        return std::chrono::duration<double>(b - a).count();
    };
    record.extra_stages = {{"load", seconds(t0, t_load)},
                           {"device+weights", seconds(t_load, t_net)}};
    record.settings = {
        {"weights", weights},
        {"device", ctx.device().name},
        {"sampler", steps > 0 ? "ddim " + std::to_string(steps) + " steps"
                              : "ddpm " + std::to_string(config.diffusion.steps) + " steps"},
        {"seed", opt.get("seed", "0")},
        {"intrinsics", opt.has("focal")        ? "focal " + opt.get("focal")
                       : opt.has("intrinsics") ? "from " + opt.get("intrinsics")
                                               : "estimated (focal only)"}};
    std::string truth_line;
    if (!truth.empty()) {
        // The metrics of gcray eval on this one subset (the first photo defines both frames).
        const eval::PartialScores sc = eval::score_with_failures(r.cameras, truth, std::nullopt);
        std::vector<double> errors = sc.rotation_errors_deg;
        const auto mid = errors.begin() + static_cast<std::ptrdiff_t>(errors.size() / 2);
        std::nth_element(errors.begin(), mid, errors.end());
        char buf[320];
        std::snprintf(buf, sizeof buf,
                      "pose errors against %s: rotation acc@15 %.3f (median error %.1f deg), "
                      "translation acc@0.1 %.3f, aligned centre acc@0.1 %.3f",
                      opt.get("truth").c_str(), sc.rotation_accuracy(), *mid,
                      sc.translation_accuracy(), sc.centre_accuracy());
        truth_line = buf;
    }
    if (!truth_line.empty())
        record.settings.push_back({"pose errors", truth_line});
    progress.begin("write " + out.string());
    io::write_reconstruction(ctx, out, opt.has("overwrite"), photos, r, record);
    progress.finish();
    if (!profile.empty()) {
        ctx.profiler().collect();
        ctx.profiler().write_chrome_trace(profile);
    }

    int recovered = 0;
    for (const auto& c : r.cameras)
        recovered += c ? 1 : 0;
    if (opt.has("json")) {
        std::cout << io::read_file_bytes((out / "reconstruction.json").string());
    } else {
        std::fprintf(stderr, "cameras: %d of %zu recovered\n", recovered, photos.size());
        for (std::size_t i = 0; i < photos.size(); ++i)
            std::fprintf(stderr, "  %zu %s (mask: %s)%s%s\n", i, photos[i].image.c_str(),
                         io::mask_origin_name(photos[i].mask_origin),
                         r.cameras[i] ? "" : ": no camera, ", r.reasons[i].c_str());
        if (!truth_line.empty())
            std::fprintf(stderr, "%s\n", truth_line.c_str());
        std::fprintf(stderr, "mesh: %s (%zu faces)\npreview: %s\ntotal %.2f s\n",
                     r.mesh.empty() ? "none (the SDF has no zero level set)"
                                    : (out / "mesh.ply").string().c_str(),
                     r.mesh.faces.size(), (out / "preview.png").string().c_str(),
                     seconds(t0, std::chrono::steady_clock::now()));
    }
    return kExitOk;
}

} // namespace gcray::cli
