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

// The curriculum's limit on the views' spread at `step` (degrees; 180 = none).
double view_spread_limit_deg(const TrainOptions& options, std::int64_t step);

// N views of `scene`: the first at random, the others at random among those within limit_deg of
// it (angle between camera directions from the origin, the object centre), topped up with the
// nearest ones when too few are that close; the others in random order after the first.
std::vector<int> views_within(const data::TrainingScene& scene, int n, double limit_deg,
                              scenes::SplitMix64& rng);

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
