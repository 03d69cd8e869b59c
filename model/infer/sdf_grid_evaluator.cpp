// The SDF lattice of one scene from the network's planes (sdf_grid_evaluator.hpp).
#include "model/infer/sdf_grid_evaluator.hpp"

#include "runtime/error.hpp"
#include "runtime/ops/sdf.hpp"

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>

namespace gcray::infer {

SdfGridEvaluator::SdfGridEvaluator(Context& ctx, int resolution, double bound)
    : resolution_(resolution), bound_(bound) {
    if (resolution < 2 || resolution > ops::kSdfMaxGrid)
        throw InvalidArgument("SdfGridEvaluator: resolution " + std::to_string(resolution) +
                              " not in [2, " + std::to_string(ops::kSdfMaxGrid) + "]");
    if (!(std::isfinite(bound) && bound > 0.0))
        throw InvalidArgument("SdfGridEvaluator: bound must be finite and > 0, got " +
                              std::to_string(bound));
    const std::int64_t G = resolution;
    const std::uint64_t bytes = static_cast<std::uint64_t>(G * G * G) * sizeof(float);
    // The kernel writes one scene's lattice as one buffer; a device that cannot hold it would
    // fail later with an OpenCL error naming nothing the caller chose.
    if (ctx.device().max_alloc_bytes != 0 && bytes > ctx.device().max_alloc_bytes)
        throw InvalidArgument("SdfGridEvaluator: a " + std::to_string(resolution) + "^3 grid (" +
                              std::to_string(bytes >> 20) +
                              " MiB) exceeds the device's largest "
                              "buffer (" +
                              std::to_string(ctx.device().max_alloc_bytes >> 20) + " MiB)");
    grid_ = ctx.tensor({G, G, G}, DType::f32, "infer.sdf_grid");
}

void SdfGridEvaluator::evaluate(Context& ctx, net::GCRayNet& net, const net::BatchSize& s,
                                int scene_b, std::vector<float>& values) {
    if (scene_b < 0 || scene_b >= s.B)
        throw InvalidArgument("SdfGridEvaluator: scene " + std::to_string(scene_b) +
                              " of a batch of " + std::to_string(s.B));
    const Tensor planes = net.planes(s);
    const std::size_t per_scene = planes.numel() / static_cast<std::size_t>(s.B);
    const Tensor scene =
        planes.slice(static_cast<std::size_t>(scene_b) * per_scene,
                     {1, planes.dim(1), planes.dim(2), planes.dim(3), planes.dim(4)});
    ops::sdf_grid(ctx, net.sdf().desc(1), grid_, scene, net.sdf().params(), resolution_,
                  static_cast<float>(bound_));
    values.resize(grid_.numel());
    ctx.read(grid_, values.data(), values.size() * sizeof(float));
}

std::vector<float> SdfGridEvaluator::evaluate(Context& ctx, net::GCRayNet& net,
                                              const net::BatchSize& s, int scene_b) {
    std::vector<float> values;
    evaluate(ctx, net, s, scene_b, values);
    return values;
}

std::vector<float> sdf_grid_values(Context& ctx, net::GCRayNet& net, const net::BatchSize& s,
                                   int scene_b, int resolution, double bound) {
    return SdfGridEvaluator(ctx, resolution, bound).evaluate(ctx, net, s, scene_b);
}

} // namespace gcray::infer
