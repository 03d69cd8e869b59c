// The SDF lattice of one scene from the network's planes (sdf_grid_evaluator.hpp).
#include "model/infer/sdf_grid_evaluator.hpp"

#include "runtime/error.hpp"
#include "runtime/ops/sdf.hpp"

#include <algorithm>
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
}

Tensor SdfGridEvaluator::scene_planes(net::GCRayNet& net, const net::BatchSize& s,
                                      int scene_b) const {
    if (scene_b < 0 || scene_b >= s.B)
        throw InvalidArgument("SdfGridEvaluator: scene " + std::to_string(scene_b) +
                              " of a batch of " + std::to_string(s.B));
    const Tensor planes = net.planes(s);
    const std::size_t per_scene = planes.numel() / static_cast<std::size_t>(s.B);
    return planes.slice(static_cast<std::size_t>(scene_b) * per_scene,
                        {1, planes.dim(1), planes.dim(2), planes.dim(3), planes.dim(4)});
}

void SdfGridEvaluator::evaluate(Context& ctx, net::GCRayNet& net, const net::BatchSize& s,
                                int scene_b, std::vector<float>& values) {
    const Tensor scene = scene_planes(net, s, scene_b);
    if (!grid_) { // on first use: the near-surface mode never needs the whole lattice on device
        const std::int64_t G = resolution_;
        grid_ = ctx.tensor({G, G, G}, DType::f32, "infer.sdf_grid");
    }
    ops::sdf_grid(ctx, net.sdf().desc(1), grid_, scene, net.sdf().params(), resolution_,
                  static_cast<float>(bound_));
    values.resize(grid_.numel());
    ctx.read(grid_, values.data(), values.size() * sizeof(float));
}

std::vector<float> SdfGridEvaluator::evaluate_near_surface(Context& ctx, net::GCRayNet& net,
                                                           const net::BatchSize& s, int scene_b,
                                                           const NearSurfaceOptions& options,
                                                           NearSurfaceStats* stats) {
    const Tensor scene = scene_planes(net, s, scene_b);
    const int G = resolution_;
    const float L = static_cast<float>(bound_);
    // The lattice coordinates exactly as the sdf_grid kernel rounds them: fma(i, step, -L).
    const float step = 2.f * L / static_cast<float>(G - 1);
    std::vector<float> xyz;
    const auto evaluate_points = [&](const std::vector<std::uint32_t>& indices,
                                     std::vector<float>& out) {
        const std::size_t n = indices.size();
        if (n > capacity_) {
            capacity_ = std::max(n, capacity_ * 2);
            points_ = ctx.tensor({static_cast<std::int64_t>(capacity_), 3}, DType::f32,
                                 "infer.sdf_points");
            values_ =
                ctx.tensor({static_cast<std::int64_t>(capacity_)}, DType::f32, "infer.sdf_values");
        }
        xyz.resize(3 * n);
        const std::uint32_t g = static_cast<std::uint32_t>(G);
        for (std::size_t k = 0; k < n; ++k) {
            const std::uint32_t i = indices[k];
            xyz[3 * k + 0] = std::fma(static_cast<float>(i % g), step, -L);
            xyz[3 * k + 1] = std::fma(static_cast<float>((i / g) % g), step, -L);
            xyz[3 * k + 2] = std::fma(static_cast<float>(i / (g * g)), step, -L);
        }
        // The first n rows of the buffers, which may be larger (kept from a bigger pass or an
        // earlier scene): reads and writes must match the tensor's size.
        const auto rows = static_cast<std::int64_t>(n);
        const Tensor points = points_.slice(0, {rows, 3});
        const Tensor values = values_.slice(0, {rows});
        ctx.write(points, xyz.data(), xyz.size() * sizeof(float));
        ops::sdf_forward(ctx, net.sdf().desc(1), values, nullptr, points, scene, net.sdf().params(),
                         static_cast<int>(n));
        ctx.read(values, out.data(), n * sizeof(float));
    };
    return near_surface_lattice(G, static_cast<double>(step), evaluate_points, options, stats);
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
