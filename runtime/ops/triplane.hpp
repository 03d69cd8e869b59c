// Triplane bilinear lookup (DESIGN.md §1/§5): features of 3D points gathered from three
// axis-aligned feature planes, forward and a deterministic backward (no float atomics,
// bit-identical run to run).
//
// Conventions:
//  * planes: f32 [3, R, R, C], channel-last. Plane 0 = xy, 1 = xz, 2 = yz. For plane (a, b)
//    (xy: a = x, b = y) the texel is [row = b][col = a].
//  * points: f32 [P, 3] (x, y, z) in [-B, B]^3. Continuous texel coordinate
//    u = (a / B + 1) / 2 * (R - 1) ("align_corners"), clamped to [0, R - 1]; outside the cube the
//    coordinate is clamped and the gradient wrt the point along that axis is zero. NaN reads as
//    the cube's lower face (it can never index outside the planes).
//  * reduce = sum: features [P, C] = sum of the three bilinear lookups;
//    reduce = concat: features [P, 3C] = the three lookups in plane order.
//
// Backward into the planes, two deterministic schemes (both bit-identical run to run, not to each
// other; the device default is the one measured or expected faster there):
//  * stream (CPU default): the points are cut into at most one block per compute unit; one
//    work-item per block streams its points in ascending order and adds their contributions to its
//    own copy of the planes (block 0 straight into d_planes, the others into zeroed partial copies
//    that are then added in block order). d_points is computed in the same pass. Scratch:
//    (blocks - 1) plane copies, capped at 128 MiB. Measured 4-10x faster than sort on PoCL (2
//    cores).
//  * sort (GPU default, not yet measured on a GPU): each (point, plane) is bucketed by its bilinear
//    cell with a stable counting sort (per-block integer histograms, a column scan, a scan of the
//    totals, a stable scatter in point order); then one work-item per (texel, channel vector) sums
//    the contributions of its four neighbouring cells in fixed order; d_points in a separate
//    per-point kernel. Scratch: 3P ints + blocks x 3R^2 ints (at most 64 MiB of histograms).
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
// (re)allocates it on first use and on growth. One workspace must not serve two backward calls
// in flight on different queues at the same time.
struct TriplaneWorkspace {
    Tensor partial;    // f32: plane copies of the stream scheme
    Tensor counts;     // i32: per-block cell histograms, then scatter cursors (sort scheme)
    Tensor cell_start; // i32 [3 R R + 1]: first sorted entry of each cell (sort scheme)
    Tensor sorted;     // i32 [3 P]: point indices bucketed by cell (sort scheme)
};

enum class TriplaneScheme { device_default, stream, sort };

// Backward of the lookup. d_planes ([3, R, R, C]) is ACCUMULATED (+=), deterministically (no float
// atomics, bit-identical run to run). d_points ([P, 3]) is ASSIGNED when non-null.
// d_features: [P, C] (sum) or [P, 3C] (concat).
void triplane_backward(Context& ctx, const TriplaneDesc& d, const Tensor& planes,
                       const Tensor& points, int P, const Tensor& d_features,
                       const Tensor& d_planes, const Tensor* d_points, TriplaneWorkspace& ws);
// The same with the plane-gradient scheme chosen explicitly (tests, benchmarks).
void triplane_backward(Context& ctx, const TriplaneDesc& d, const Tensor& planes,
                       const Tensor& points, int P, const Tensor& d_features,
                       const Tensor& d_planes, const Tensor* d_points, TriplaneWorkspace& ws,
                       TriplaneScheme scheme);

} // namespace gcray::ops
