// Training checkpoints (DESIGN.md §6, docs/model.md "Training checkpoints"): everything
// `gcray train --resume DIR` needs to continue a run exactly, in one safetensors file per save,
// DIR/checkpoints/step_00001234.safetensors. The weights keep save_weights' names (so PyTorch and
// load_weights read the file as a weights file), beside them the EMA weights ("ema."), the AdamW
// moments ("optimizer.m.", "optimizer.v."), and in the metadata the model config, the trainer's
// own state as opaque JSON, the step, the format, its version and a checksum of all of it.
#pragma once

#include "io/safetensors.hpp"
#include "model/net/gcray_net.hpp"

#include <cstdint>
#include <filesystem>
#include <iostream>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace gcray::io {

inline constexpr const char* kTrainCheckpointFormat = "gcray.train_checkpoint";
inline constexpr int kTrainCheckpointVersion = 1;

// What the trainer keeps beside the tensors. train_json: its settings, RNG states, data position,
// best metrics... as one JSON value; this layer checks that it is JSON and returns it unchanged.
struct TrainCheckpoint {
    std::int64_t step = 0; // >= 0; names the file
    std::string train_json;
};

// DIR/checkpoints and the file of one step in it.
std::filesystem::path train_checkpoint_dir(const std::filesystem::path& run_dir);
std::filesystem::path train_checkpoint_path(const std::filesystem::path& run_dir,
                                            std::int64_t step);

// Writes the network's weights and AdamW moments, `ema_params` (a tensor laid out as
// store().params_flat()) and `state` to train_checkpoint_path(run_dir, state.step), creating the
// folders. Atomic: a temporary file in the same folder, fsync, rename, fsync of the folder; the
// previous checkpoints stay until the new one is in place. Then only the newest `keep_last` (>= 1)
// of the checkpoints up to this step are kept (later steps, from a run this one branched off,
// are left alone), and temporary files of interrupted saves are removed. Returns the path written.
std::filesystem::path save_train_checkpoint(Context& ctx, const net::GCRayNet& net,
                                            const Tensor& ema_params, const TrainCheckpoint& state,
                                            const std::filesystem::path& run_dir, int keep_last);

// Restores the weights, the AdamW moments and `ema_params` from a checkpoint and returns the
// trainer's state. All or nothing: the file is checked whole before anything is written. Throws
// InvalidArgument naming the file and the problem: unreadable, truncated or damaged (checksum),
// not a training checkpoint (a save_weights file holds no optimizer state), another version, a
// config that differs from the network's ("config mismatch: denoiser.width is 64 in the
// checkpoint, 128 in this run"), missing, extra or misshapen tensors.
TrainCheckpoint load_train_checkpoint(Context& ctx, net::GCRayNet& net, const Tensor& ema_params,
                                      const std::filesystem::path& path);

// The checkpoint to resume from: the highest step whose file is complete and intact (checked as
// load_train_checkpoint does, short of the network). Unusable newer files are skipped, each with a
// line on `warnings`, so a damaged newest file costs the steps since the previous one instead of
// the resume. nullopt when DIR/checkpoints holds no checkpoint file; throws InvalidArgument when
// it holds some and none is usable (starting afresh over them would hide the damage).
std::optional<std::filesystem::path> latest_train_checkpoint(const std::filesystem::path& run_dir,
                                                             std::ostream& warnings = std::cerr);

// The metadata checks of a training checkpoint on a parsed file (format, version, the keys, the
// checksum, step, config and train JSON); returns its step and trainer state. Throws
// InvalidArgument naming the file and the problem.
TrainCheckpoint check_train_checkpoint(const SafeTensorsFile& file);

// The "checksum" metadata of a file with these metadata (their "checksum" left out) and tensors:
// FNV-1a over the metadata and every tensor's name, dtype, shape and bytes, in name order, so that
// a tool that rewrites the header in another order keeps the file valid. It catches the damage
// that still parses: a flipped digit of an RNG state in "train", a flipped bit of a moment.
// Exposed for tools and tests that edit checkpoints.
std::string train_checkpoint_checksum(const std::map<std::string, std::string>& metadata,
                                      std::vector<SafeTensorOut> tensors);

} // namespace gcray::io
