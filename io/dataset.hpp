// Scenes and datasets on disk (DESIGN.md section 7). One folder per scene:
//
//   images/NNN.png   RGB views (the names are those cameras.json gives)
//   masks/NNN.png    optional: one single-channel mask per image, same name, same size
//   cameras.json     io/cameras_json.hpp, one camera per image, in view order
//   mesh.ply         optional: the GT surface (normalised mesh, or marching cubes of an SDF)
//   object.json      optional: a procedural object (its seed and flat float layout), so metrics
//                    can sample the exact analytic surface
//   scene.json       optional: where the scene came from (see SceneInfo)
//
// A dataset is a folder of scene folders plus dataset.json listing them:
//   { "format": "gcray.dataset", "version": 1, "scenes": ["proc_000000", ...] }
#pragma once

#include "io/camera_io.hpp"
#include "io/image_io.hpp"
#include "model/geometry/mesh.hpp"
#include "model/render/views.hpp"
#include "model/scenes/procedural.hpp"

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace gcray::io {

// scene.json: { "format": "gcray.scene", "version": 1, "source": "procedural" | "mesh" | ...,
//   "seed": 12, "mesh_file": "...", "camera_seed": 34, "views": 8, "width": 64, "height": 64,
//   "generator": "gcray render 1", "gt_surface": "object.json" | "mesh.ply" }
struct SceneInfo {
    std::string source;     // "procedural", "mesh", or anything a user's tool writes
    std::uint64_t seed = 0; // procedural object seed
    std::string mesh_file;  // the mesh file a mesh scene was rendered from
    std::uint64_t camera_seed = 0;
    int views = 0, width = 0, height = 0;
    std::string generator;  // program and version that wrote the scene
    std::string gt_surface; // which file holds the GT surface ("" for none)
};

// A scene in memory. masks is empty or has one mask per image.
struct Scene {
    std::vector<ViewCamera> cameras; // image names relative to the scene folder
    std::vector<Image> images;       // RGB, one per camera
    std::vector<Image> masks;        // single-channel, named masks/<image file name>
    std::optional<scenes::ProceduralObject> object;
    std::uint64_t object_seed = 0;          // written with the object
    std::optional<geom::TriangleMesh> mesh; // written as mesh.ply
    std::optional<SceneInfo> info;
};

// The conventional image name of view i: "images/NNN.png" (three digits, more when needed).
std::string image_name(int view);

// 8-bit RGB images and masks (mask > 0.5 -> 255) of rendered views, rounding to nearest.
std::vector<Image> rgb_images(const render::Views& views);
std::vector<Image> mask_images(const render::Views& views);

// Writes the scene's files into `folder` (created if missing; existing files are replaced).
// Throws InvalidArgument naming the file for an inconsistent scene (counts, sizes) or a failed
// write.
void write_scene_files(const std::filesystem::path& folder, const Scene& scene);

// Writes the scene into a temporary sibling folder and renames it to `folder` once complete,
// so a failure leaves nothing under the final name. An existing `folder` is an error
// (InvalidArgument) unless `overwrite`; then it is replaced only after the new one is complete.
void write_scene(const std::filesystem::path& folder, const Scene& scene, bool overwrite = false);

struct LoadOptions {
    bool read_images = true; // false: check that the files exist, do not decode them
    bool read_mesh = false;  // read mesh.ply through io/mesh_io when present
};

struct LoadedScene {
    std::filesystem::path folder;
    Scene scene; // images/masks empty when not read; mesh only when asked
    bool has_masks = false;
    bool has_mesh = false; // mesh.ply exists
};

// Loads and checks a scene folder. Throws InvalidArgument naming the file for: no cameras.json
// or a malformed one (NaN, non-rotations: see cameras_json.hpp), no cameras, an image that is
// missing, unreadable or of a size other than its camera's, files in images/ that no camera names
// (or masks/ that do not match images one to one), a mask of the wrong size, a malformed
// object.json or scene.json, or a scene.json whose views/size disagree with the cameras.
LoadedScene load_scene(const std::filesystem::path& folder, const LoadOptions& options = {});

// dataset.json: writes (atomically) the sorted list of scene folder names, or reads it back.
void write_dataset_index(const std::filesystem::path& dataset, std::vector<std::string> scenes);
// The listed scene folders (absolute or relative to the dataset as given). Throws
// InvalidArgument naming dataset.json when it is missing or malformed or a listed folder does
// not exist.
std::vector<std::filesystem::path> read_dataset_index(const std::filesystem::path& dataset);

} // namespace gcray::io
