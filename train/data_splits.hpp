// The run's two data splits under options.data_dir (train/ and val/), rendered by
// io::prepare_training_data on first use and loaded whole: seeds 0..train_scenes-1 for training,
// val_first_seed.. for validation, never overlapping (TrainOptions::validate checks it).
#pragma once

#include "io/training_shards.hpp"
#include "train/options.hpp"

#include <iosfwd>
#include <string>

namespace gcray::train {

// split: "train" or "val". Progress lines go to `out`.
io::TrainingData load_split(Context& ctx, const TrainOptions& options,
                            const net::ModelConfig& config, const std::string& split,
                            std::ostream& out);

// Renders this worker's share of a split (shards k with k % workers == worker) without loading.
void prepare_split(Context& ctx, const TrainOptions& options, const net::ModelConfig& config,
                   const std::string& split, std::ostream& out, int worker = 0, int workers = 1);

} // namespace gcray::train
