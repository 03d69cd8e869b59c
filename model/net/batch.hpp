// A training batch on the host (docs/model.md "Inputs of a batch") and its upload into the
// network's input slots; plus a synthetic batch of random values for tests and benchmarks (its
// rays are valid Plücker rays, its numbers have the ranges of real data, its content is noise).
#pragma once

#include "model/net/gcray_net.hpp"
#include "runtime/step_io.hpp"

#include <cstdint>
#include <vector>

namespace gcray::net {

struct HostBatch {
    BatchSize size;
    std::vector<float> images;     // [B N, I, I, 3] in [-1, 1]
    std::vector<float> rays;       // [B M, 7]
    std::vector<float> fg;         // [B M]
    std::vector<std::int32_t> t;   // [B]
    std::vector<float> noise;      // [B M, 7]
    std::vector<float> sdf_points; // [B, Q, 3]
    std::vector<float> sdf_values; // [B, Q]
    std::vector<float> eik_points; // [B, E, 3]
};

// Throws InvalidArgument naming the field when a vector's length does not match the sizes.
void check_batch(const HostBatch& b, const ModelConfig& c);

// Random values of the right shapes and ranges from `seed`.
HostBatch synthetic_batch(const ModelConfig& c, const BatchSize& s, std::uint64_t seed);

// Stages the batch's uploads in `io` (non-blocking; the caller's StepIO waits once per step).
void stage_batch(StepIO& io, const BatchTensors& dst, const HostBatch& b);
// Blocking upload (tests, tools).
void upload_batch(Context& ctx, const BatchTensors& dst, const HostBatch& b);

} // namespace gcray::net
