// run_colmap: the work dir, the four colmap steps through run_subprocess, and reading the largest
// model back through read_colmap_text. Every failure after the arguments are checked becomes a
// ColmapStatus, so a scene COLMAP cannot do is a row in a table, not the end of an evaluation.
#include "io/colmap_runner.hpp"

#include "io/colmap_text.hpp"
#include "io/subprocess.hpp"
#include "runtime/error.hpp"

#include <stdlib.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

namespace gcray::io {
namespace {

namespace fs = std::filesystem;

constexpr size_t kLogTailBytes = 4096;

std::string view_name(int view) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%03d", view);
    return buf;
}

std::string read_tail(const std::string& path, size_t bytes) {
    std::ifstream in(path, std::ios::binary);
    if (!in)
        return {};
    in.seekg(0, std::ios::end);
    const std::streamoff size = in.tellg();
    const std::streamoff from =
        size > static_cast<std::streamoff>(bytes) ? size - static_cast<std::streamoff>(bytes) : 0;
    in.seekg(from);
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
}

// The view index an image name stands for ("007.png" -> 7), or -1 if it is not one of ours.
int view_of_name(const std::string& name) {
    const std::string stem = fs::path(name).stem().string();
    if (stem.empty() || stem.find_first_not_of("0123456789") != std::string::npos ||
        stem.size() > 9)
        return -1;
    return std::stoi(stem);
}

void check_options(const ColmapOptions& o) {
    if (!(o.step_timeout_s > 0.0) || !std::isfinite(o.step_timeout_s))
        throw InvalidArgument("run_colmap: step_timeout_s must be positive and finite, got " +
                              std::to_string(o.step_timeout_s));
    if (o.num_threads < 1)
        throw InvalidArgument("run_colmap: num_threads must be >= 1, got " +
                              std::to_string(o.num_threads));
    if (o.camera_model != "SIMPLE_PINHOLE" && o.camera_model != "PINHOLE")
        throw InvalidArgument("run_colmap: camera_model must be SIMPLE_PINHOLE or PINHOLE, got '" +
                              o.camera_model + "'");
    if (o.executable.empty())
        throw InvalidArgument("run_colmap: empty executable name");
    if (!o.work_root.empty() && !fs::is_directory(o.work_root))
        throw InvalidArgument("run_colmap: work_root '" + o.work_root + "' is not a directory");
}

void check_views(const std::vector<std::string>& paths, const std::vector<int>& views) {
    if (paths.size() != views.size())
        throw InvalidArgument("run_colmap: " + std::to_string(paths.size()) + " images but " +
                              std::to_string(views.size()) + " view indices");
    if (views.size() < 2)
        throw InvalidArgument("run_colmap: needs at least 2 views, got " +
                              std::to_string(views.size()));
    std::set<int> seen;
    for (size_t i = 0; i < views.size(); ++i) {
        if (views[i] < 0 || views[i] > 999999999)
            throw InvalidArgument("run_colmap: view index " + std::to_string(views[i]) +
                                  " out of range");
        if (!seen.insert(views[i]).second)
            throw InvalidArgument("run_colmap: view index " + std::to_string(views[i]) +
                                  " given twice");
        if (!fs::is_regular_file(paths[i]))
            throw InvalidArgument("run_colmap: image '" + paths[i] + "' (view " +
                                  std::to_string(views[i]) + ") does not exist");
    }
}

// One run: owns the work dir and removes it at the end unless asked to keep it.
class ColmapRun {
  public:
    ColmapRun(const ColmapOptions& options, ColmapResult& result)
        : options_(options), result_(result) {}
    ~ColmapRun() {
        if (!work_.empty() && !options_.keep_work_dir) {
            std::error_code ec;
            fs::remove_all(work_, ec);
        }
    }
    ColmapRun(const ColmapRun&) = delete;
    ColmapRun& operator=(const ColmapRun&) = delete;

    void run(const std::vector<std::string>& paths) {
        if (!setup(paths))
            return;
        const std::string db = (work_ / "database.db").string();
        const std::string images = (work_ / "images").string();
        const std::string threads = std::to_string(options_.num_threads);
        std::vector<std::string> extract = {"feature_extractor",
                                            "--database_path",
                                            db,
                                            "--image_path",
                                            images,
                                            "--ImageReader.single_camera",
                                            options_.single_camera ? "1" : "0",
                                            "--ImageReader.camera_model",
                                            options_.camera_model,
                                            "--SiftExtraction.use_gpu",
                                            "0",
                                            "--SiftExtraction.num_threads",
                                            threads};
        extract.insert(extract.end(), options_.extractor_args.begin(),
                       options_.extractor_args.end());
        if (!step("feature_extractor", extract))
            return;
        std::vector<std::string> match = {"exhaustive_matcher",
                                          "--database_path",
                                          db,
                                          "--SiftMatching.use_gpu",
                                          "0",
                                          "--SiftMatching.num_threads",
                                          threads};
        match.insert(match.end(), options_.matcher_args.begin(), options_.matcher_args.end());
        if (!step("exhaustive_matcher", match))
            return;
        const fs::path sparse = work_ / "sparse";
        fs::create_directories(sparse);
        std::vector<std::string> map = {"mapper",
                                        "--database_path",
                                        db,
                                        "--image_path",
                                        images,
                                        "--output_path",
                                        sparse.string(),
                                        "--Mapper.num_threads",
                                        threads};
        map.insert(map.end(), options_.mapper_args.begin(), options_.mapper_args.end());
        const bool mapper_ok = step("mapper", map, /*report=*/false);
        const std::vector<fs::path> models = model_dirs(sparse);
        if (models.empty()) {
            // COLMAP 3.8's mapper exits 1 with "failed to create sparse model" when nothing
            // initialises; a crash or timeout is still reported as such.
            if (mapper_ok || last_.kind == ExitKind::exited)
                fail(ColmapStatus::no_model, "mapper",
                     "mapper wrote no model (" + last_.describe() + ")");
            else
                fail_step("mapper");
            return;
        }
        if (!mapper_ok) {
            fail_step("mapper");
            return;
        }
        read_largest(models);
    }

  private:
    bool setup(const std::vector<std::string>& paths) {
        if (find_executable(options_.executable).empty()) {
            fail(ColmapStatus::not_started, "setup",
                 "colmap executable '" + options_.executable + "' not found" +
                     (options_.executable.find('/') == std::string::npos ? " on PATH" : ""));
            return false;
        }
        const fs::path root =
            options_.work_root.empty() ? fs::temp_directory_path() : fs::path(options_.work_root);
        std::string templ = (root / "gcray-colmap-XXXXXX").string();
        if (::mkdtemp(templ.data()) == nullptr) {
            fail(ColmapStatus::not_started, "setup",
                 "cannot make a work dir under '" + root.string() + "'");
            return false;
        }
        work_ = templ;
        if (options_.keep_work_dir)
            result_.work_dir = work_.string();
        log_ = options_.log_path.empty() ? (work_ / "colmap.log").string() : options_.log_path;
        result_.log_path = log_;
        try {
            fs::create_directories(work_ / "images");
            for (size_t i = 0; i < paths.size(); ++i)
                fs::copy_file(paths[i], work_ / "images" /
                                            (view_name(result_.views[i]) +
                                             fs::path(paths[i]).extension().string()));
        } catch (const std::exception& e) {
            fail(ColmapStatus::not_started, "setup",
                 std::string("cannot copy the images into the work dir: ") + e.what());
            return false;
        }
        return true;
    }

    // Runs one colmap command; on failure records it (unless report is false) and returns false.
    bool step(const std::string& name, const std::vector<std::string>& args, bool report = true) {
        SubprocessOptions so;
        so.working_dir = work_.string();
        so.timeout_s = options_.step_timeout_s;
        so.log_path = log_;
        so.env = {{"QT_QPA_PLATFORM", "offscreen"}};
        last_ = run_subprocess(options_.executable, args, so);
        if (last_.ok())
            return true;
        if (report)
            fail_step(name);
        return false;
    }

    void fail_step(const std::string& name) {
        ColmapStatus status = ColmapStatus::exit_code;
        if (last_.kind == ExitKind::signaled)
            status = ColmapStatus::crashed;
        else if (last_.kind == ExitKind::timed_out)
            status = ColmapStatus::timed_out;
        else if (last_.kind == ExitKind::failed_to_start)
            status = ColmapStatus::not_started;
        fail(status, name, name + ": " + last_.describe());
    }

    void fail(ColmapStatus status, const std::string& step_name, const std::string& reason) {
        result_.status = status;
        result_.failed_step = step_name;
        result_.reason = reason;
    }

    static std::vector<fs::path> model_dirs(const fs::path& sparse) {
        std::vector<fs::path> dirs;
        std::error_code ec;
        for (const auto& e : fs::directory_iterator(sparse, ec))
            if (e.is_directory())
                dirs.push_back(e.path());
        std::sort(dirs.begin(), dirs.end());
        return dirs;
    }

    void read_largest(const std::vector<fs::path>& models) {
        std::optional<ColmapModel> best;
        std::string read_error;
        for (size_t k = 0; k < models.size(); ++k) {
            const fs::path text = work_ / "text" / models[k].filename();
            fs::create_directories(text);
            if (!step("model_converter", {"model_converter", "--input_path", models[k].string(),
                                          "--output_path", text.string(), "--output_type", "TXT"}))
                return;
            try {
                // An image the mapper left with a degenerate camera counts as unregistered.
                ColmapReadOptions read;
                read.drop_invalid_cameras = true;
                ColmapModel m = read_colmap_text(text.string(), read);
                if (!best || m.cameras.views.size() > best->cameras.views.size())
                    best = std::move(m);
            } catch (const std::exception& e) {
                read_error = e.what();
            }
        }
        if (!best) {
            fail(ColmapStatus::bad_model, "read", "cannot read COLMAP's model: " + read_error);
            return;
        }
        result_.warnings = best->cameras.warnings;
        for (const ViewCamera& v : best->cameras.views) {
            const int view = view_of_name(v.image);
            bool placed = false;
            for (size_t i = 0; i < result_.views.size(); ++i)
                if (result_.views[i] == view && !result_.cameras[i]) {
                    result_.cameras[i] = v.camera;
                    placed = true;
                }
            if (!placed)
                result_.warnings.push_back("model has an image '" + v.image +
                                           "' that is not one of the views; ignored");
        }
        result_.status = ColmapStatus::ok;
        result_.failed_step.clear();
        result_.reason = std::to_string(result_.registered()) + " of " +
                         std::to_string(result_.views.size()) + " views registered";
    }

    const ColmapOptions& options_;
    ColmapResult& result_;
    fs::path work_;
    std::string log_;
    SubprocessResult last_;
};

} // namespace

const char* colmap_status_name(ColmapStatus status) {
    switch (status) {
    case ColmapStatus::ok:
        return "ok";
    case ColmapStatus::not_started:
        return "not_started";
    case ColmapStatus::crashed:
        return "crashed";
    case ColmapStatus::exit_code:
        return "exit_code";
    case ColmapStatus::timed_out:
        return "timed_out";
    case ColmapStatus::no_model:
        return "no_model";
    case ColmapStatus::bad_model:
        return "bad_model";
    }
    return "unknown";
}

int ColmapResult::registered() const {
    int n = 0;
    for (const auto& c : cameras)
        n += c.has_value() ? 1 : 0;
    return n;
}

ColmapResult run_colmap_on_files(const std::vector<std::string>& image_paths,
                                 const std::vector<int>& views, const ColmapOptions& options) {
    check_options(options);
    check_views(image_paths, views);
    const auto start = std::chrono::steady_clock::now();
    ColmapResult result;
    result.views = views;
    result.cameras.assign(views.size(), std::nullopt);
    {
        ColmapRun run(options, result);
        try {
            run.run(image_paths);
        } catch (const std::exception& e) {
            // Filesystem trouble in the work dir (disk full, removed under us): a failed scene.
            result.status = ColmapStatus::not_started;
            result.failed_step = "setup";
            result.reason = std::string("work dir: ") + e.what();
        }
        if (!result.ok())
            result.cameras.assign(views.size(), std::nullopt);
        result.log_tail = read_tail(result.log_path, kLogTailBytes);
    } // the work dir goes here unless kept
    if (!options.keep_work_dir && options.log_path.empty())
        result.log_path.clear();
    result.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return result;
}

ColmapResult run_colmap(const std::string& scene_images_dir, const std::vector<int>& views,
                        const ColmapOptions& options) {
    std::vector<std::string> paths;
    for (int v : views)
        paths.push_back((fs::path(scene_images_dir) / (view_name(v) + ".png")).string());
    return run_colmap_on_files(paths, views, options);
}

} // namespace gcray::io
