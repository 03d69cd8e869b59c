// The COLMAP baseline (DESIGN.md section 9): give a scene's images to Debian's `colmap` (CPU SIFT,
// exhaustive matching, incremental mapper), read the largest model back into our cameras, and
// say per view whether COLMAP registered it. COLMAP crashing, failing or hanging is an outcome
// (a failed scene), never an exception: only bad arguments to run_colmap throw.
//
// Steps, each a separate `colmap` process with its own wall-clock limit, in a fresh work dir:
//   feature_extractor  --ImageReader.single_camera 1|0 --ImageReader.camera_model <model>
//                      --SiftExtraction.use_gpu 0 --SiftExtraction.num_threads <n>
//   exhaustive_matcher --SiftMatching.use_gpu 0 --SiftMatching.num_threads <n>
//   mapper             --Mapper.num_threads <n>
//   model_converter    --output_type TXT    (for every model the mapper wrote; the one with the
//                                            most registered images is kept)
// With use_gpu 0 COLMAP 3.8 needs no display (no OpenGL context for CPU SIFT); QT_QPA_PLATFORM
// is still set to "offscreen" so that a Qt that looks for one does not abort.
//
// The cameras are in COLMAP's own frame and scale (x_cam = R x_world + t, the convention of
// geom::Camera); callers compare them to ground truth with similarity-invariant metrics or
// after alignment. Images are copied into the work dir named by view index ("007.png"), which is
// how COLMAP's image names map back to views.
#pragma once

#include "model/geometry/camera.hpp"

#include <optional>
#include <string>
#include <vector>

namespace gcray::io {

struct ColmapOptions {
    std::string executable = "colmap"; // looked up on PATH unless it contains '/'
    double step_timeout_s = 300.0;     // wall-clock limit of each colmap step
    int num_threads = 2;               // SIFT extraction, matching and mapper threads
    // Intrinsics COLMAP estimates, one camera shared by all views (ours share one K).
    // SIMPLE_PINHOLE: f, cx, cy; PINHOLE: fx, fy, cx, cy.
    std::string camera_model = "SIMPLE_PINHOLE";
    // One camera (intrinsics) shared by all views, or one per view (for rigs whose views were
    // taken with different focal lengths, as the seeded rigs of model/scenes/camera_sampling.hpp).
    bool single_camera = true;
    // Folder in which the work dir "gcray-colmap-XXXXXX" is made; empty: the system temp dir.
    std::string work_root;
    bool keep_work_dir = false; // keep it (database, models, log) for inspection
    // Full log of every step (appended). Empty: the log lives in the work dir, and only its tail
    // survives (ColmapResult::log_tail) unless keep_work_dir is set.
    std::string log_path;
    // Extra arguments appended to each step, e.g. {"--Mapper.init_min_num_inliers", "50"}.
    std::vector<std::string> extractor_args, matcher_args, mapper_args;
};

enum class ColmapStatus {
    ok,          // a model was read; views it lacks are unregistered
    not_started, // the executable is missing or the work dir could not be made
    crashed,     // a step was killed by a signal
    exit_code,   // a step exited non-zero (other than the mapper finding no model)
    timed_out,   // a step ran past step_timeout_s (its process group was killed)
    no_model,    // the mapper wrote no model (too few matches to initialise)
    bad_model,   // the model COLMAP wrote could not be read back
};

// "ok", "not_started", "crashed", "exit_code", "timed_out", "no_model", "bad_model".
const char* colmap_status_name(ColmapStatus status);

struct ColmapResult {
    ColmapStatus status = ColmapStatus::not_started;
    std::string failed_step; // e.g. "mapper"; empty when ok
    std::string reason;      // one line: what happened, e.g. "mapper: killed by signal 11 (...)"
    std::vector<int> views;  // the view indices asked for, in the order given
    // Per entry of `views`: the camera COLMAP recovered, or nullopt if it did not register it.
    // All nullopt unless status is ok.
    std::vector<std::optional<geom::Camera>> cameras;
    std::vector<std::string> warnings; // from reading the model (e.g. dropped distortion)
    std::string log_path;              // the full log, if it still exists
    std::string log_tail;              // the last few KB of the log
    std::string work_dir;              // only if kept
    double wall_s = 0.0;

    bool ok() const { return status == ColmapStatus::ok; }
    int registered() const;
};

// Runs COLMAP on <scene_images_dir>/NNN.png for each NNN in `views` (zero-padded to 3 digits,
// the layout of DESIGN.md section 7). Throws InvalidArgument when fewer than 2 views are given,
// an index is negative or repeated, an image file is missing, or an option is unusable
// (non-positive timeout or thread count, a camera model other than SIMPLE_PINHOLE or PINHOLE).
ColmapResult run_colmap(const std::string& scene_images_dir, const std::vector<int>& views,
                        const ColmapOptions& options = {});

// The same for explicit image files; views[i] is the index reported for image_paths[i].
ColmapResult run_colmap_on_files(const std::vector<std::string>& image_paths,
                                 const std::vector<int>& views, const ColmapOptions& options = {});

} // namespace gcray::io
