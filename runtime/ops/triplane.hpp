// Triplane bilinear lookup (DESIGN.md §1/§5): features of 3D points gathered from three
// axis-aligned feature planes, forward and a deterministic backward (no float atomics,
// bit-identical run to run).
//
// Conventions:
//  * planes: f32 [3, R, R, C], channel-last. Plane 0 = xy, 1 = xz, 2 = yz. For plane (a, b)
//    (xy: a = x, b = y) the texel is [row = b][col = a].
//  * points: f32 [P, 3] (x, y, z) in [-B, B]^3. Continuous texel coordinate
//    u = (a / B + 1) / 2 * (R - 1) ("align_corners"), clamped to [0, R - 1]; outside the cube the
//    coordinate is clamped and the gradient wrt the point along that axis is zero.
//  * reduce = sum: features [P, C] = sum of the three bilinear lookups;
//    reduce = concat: features [P, 3C] = the three lookups in plane order.
//
// Backward scheme (deterministic): each (point, plane, corner) contribution is bucketed by its
// texel with a stable counting sort (per-block integer histograms, a fixed-order exclusive scan,
// a stable scatter in point order); then one work-item per (texel, channel group) sums its
// contributions in ascending point order and adds the sum to d_planes. The result depends only on
// the inputs, never on scheduling.
#pragma once

#include "runtime/context.hpp"

#include <cstddef>

namespace gcray::ops {

enum class TriplaneReduce { sum, concat };

struct TriplaneDesc {
    int channels = 0;   // C >= 1
    int resolution = 0; // R >= 2
    float bound = 1.f;  // B > 0: the cube is [-B, B]^3
    TriplaneReduce reduce = TriplaneReduce::sum;
};

// Feature width of one point: C (sum) or 3C (concat).
int triplane_feature_width(const TriplaneDesc& d);

// features[p, :] = lookup(planes, points[p])    (points: [P, 3]; features: [P, C] or [P, 3C])
void triplane_forward(Context& ctx, const TriplaneDesc& d, const Tensor& planes,
                      const Tensor& points, int P, const Tensor& features);

// Device scratch of the backward, owned by the caller across calls; the op sizes and
// (re)allocates it on first use and when P or R grows. Do not share one workspace between
// backward calls that are in flight at the same time on different queues.
struct TriplaneWorkspace {
    Tensor block_counts; // i32 [blocks * 3 * R * R]: per-block texel histograms, then offsets
    Tensor texel_start;  // i32 [3 * R * R + 1]: first sorted entry of each texel
    Tensor sorted;       // i32 [12 * P]: packed (point, corner) entries sorted by texel
    std::size_t points_capacity = 0;
    int resolution = 0;
};

// Backward of the lookup. d_planes ([3, R, R, C]) is ACCUMULATED (+=), deterministically (no float
// atomics, bit-identical run to run). d_points ([P, 3]) is ASSIGNED when non-null.
// d_features: [P, C] (sum) or [P, 3C] (concat).
void triplane_backward(Context& ctx, const TriplaneDesc& d, const Tensor& planes,
                       const Tensor& points, int P, const Tensor& d_features,
                       const Tensor& d_planes, const Tensor* d_points, TriplaneWorkspace& ws);

} // namespace gcray::ops
