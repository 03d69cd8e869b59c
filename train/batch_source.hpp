// Training batches (issue 9, DESIGN.md section 6): batch k is a pure function of the run's seed
// and k, so a resumed run draws exactly the batches an uninterrupted one would, and the data
// position a checkpoint needs is the step number alone. Per batch: one N uniform in
// [n_min, n_max]; per example a scene uniform over the split, N of its views in random order (the
// first defines the frame), t uniform in [0, T), Gaussian noise, SDF and eikonal samples.
#pragma once

#include "model/data/example.hpp"
#include "model/data/scene_source.hpp"
#include "model/net/batch.hpp"
#include "train/options.hpp"

#include <cstdint>
#include <vector>

namespace gcray::train {

class BatchSource {
  public:
    // `scenes` must outlive the source. Throws InvalidArgument for an empty split or scenes with
    // fewer views than n_max or another image size than the config's.
    BatchSource(const std::vector<data::TrainingScene>& scenes, const TrainOptions& options,
                const net::ModelConfig& config);

    // Safe to call from another thread while the caller trains (reads only).
    net::HostBatch batch(std::int64_t step) const;
    net::BatchSize size_of(std::int64_t step) const; // without building it

  private:
    const std::vector<data::TrainingScene>& scenes_;
    TrainOptions options_;
    net::ModelConfig config_;
};

} // namespace gcray::train
