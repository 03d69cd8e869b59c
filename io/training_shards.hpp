// Pre-rendered training data (issue 9, DESIGN.md section 7): scenes of data::SceneSource stored in
// safetensors shards, so a training step only copies bytes and never waits on the renderer.
//
// A split is a folder of shards plus manifest.json:
//   { "format": "gcray.training_data", "version": 1, "split": "train", "first_seed": 0,
//     "scenes": 30000, "shard_size": 500, "options": {...SceneSourceOptions...},
//     "shards": ["shard_000000.safetensors", ...] }
// Shard k holds scenes first_seed + k * shard_size ... (fewer in the last one), each with all
// `views` views. Tensors (S scenes, V views, I image side, L = (I / patch)^2, P near samples):
//   seeds          I64 [S]
//   rgb            U8  [S, V, I, I, 3]     mask  U8 [S, V, I, I]
//   cameras        F64 [S, V, 16]          R (9, row-major), t (3), fx, fy, cx, cy of the crop
//   boxes          F64 [S, V, 3]           crop box x0, y0, side in render pixels
//   hits           F32 [S, V, L]           < 0 for a miss
//   near_points    F32 [S, P, 3]           near_distances F32 [S, P]
//   object         F32 [S, F]              flat layout (model/scenes/procedural.hpp), zero-padded
//   object_floats  I32 [S]                 used length of each row of `object`
// Metadata: "format" = "gcray.training_shard", "version" = "1", "first_seed", "options" (JSON).
#pragma once

#include "model/data/scene_source.hpp"

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace gcray::io {

// The options as JSON (the manifest records what the data were made with) and back.
std::string scene_source_options_json(const data::SceneSourceOptions& options);

// Writes scenes (all with the same views, sizes and pool size) as one shard, atomically.
void write_training_shard(const std::string& path, const std::vector<data::TrainingScene>& scenes,
                          const data::SceneSourceOptions& options);
// Reads and checks a shard; errors name the file and the tensor.
std::vector<data::TrainingScene> read_training_shard(const std::string& path);

struct PrepareOptions {
    std::string split = "train";
    std::uint64_t first_seed = 0;
    int scenes = 1000;
    int shard_size = 500;
    int views = 8;
    data::SceneSourceOptions source;
    // Render only shards k with k % workers == worker: several processes can share a split
    // (each writes the same manifest; shards are written atomically).
    int worker = 0, workers = 1;
    // Called after each shard: shards done, shards in all, scenes per second.
    std::function<void(int, int, double)> progress;
};

// Renders the split into `folder` (created if missing). Shards already there are kept, so an
// interrupted preparation resumes; a folder with more scenes serves a smaller request as its
// prefix, and one made of whole shards grows to a larger one. A manifest made with other
// options is an error naming the first difference (delete the folder to re-render).
void prepare_training_data(Context& ctx, const std::filesystem::path& folder,
                           const PrepareOptions& options);

struct TrainingData {
    std::string split;
    std::uint64_t first_seed = 0;
    std::vector<data::TrainingScene> scenes;
};
// The shards of a split folder in seed order: all of them, or the first max_scenes scenes.
// Errors name the folder or the file (also when it holds fewer than max_scenes).
TrainingData load_training_data(const std::filesystem::path& folder, int max_scenes = -1);

} // namespace gcray::io
