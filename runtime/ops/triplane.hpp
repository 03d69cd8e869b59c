// Triplane bilinear lookup (DESIGN.md §1/§5): features of 3D points gathered from three
// axis-aligned feature planes, forward and a deterministic backward (no float atomics,
// bit-identical run to run).
//
// Conventions:
//  * A batch of B scenes (TriplaneDesc::batch) is one launch: planes f32 [B, 3, R, R, C], points
//    [B, P, 3], features [B, P, W], all tight (scene b's points read scene b's planes). B = 1 is
//    the unbatched op, bit for bit.
//  * planes: per scene [3, R, R, C], channel-last. Plane 0 = xy, 1 = xz, 2 = yz. For plane (a, b)
//    (xy: a = x, b = y) the texel is [row = b][col = a].
//  * points: (x, y, z) in [-B, B]^3. Continuous texel coordinate
//    u = (a / B + 1) / 2 * (R - 1) ("align_corners"), clamped to [0, R - 1]; outside the cube the
//    coordinate is clamped and the gradient wrt the point along that axis is zero. NaN reads as
//    the cube's lower face (it can never index outside the planes).
//  * reduce = sum: features [P, C] = sum of the three bilinear lookups;
//    reduce = concat: features [P, 3C] = the three lookups in plane order.
//  * Argument order (runtime/ops/CONVENTIONS.md): outputs first; points are the input, the planes
//    rank as the parameters (another network produces them, but they are read like weights).
//
// Backward into the planes, two deterministic schemes (both bit-identical run to run, not to each
// other; the device default is the one measured or expected faster there):
//  * stream (CPU default): each scene's points are cut into at most ceil(blocks per device / B)
//    blocks; one work-item per (scene, block) streams its points in ascending order and adds their
//    contributions to its own copy of that scene's planes (block 0 straight into d_planes, the
//    others into zeroed partial copies that are then added in block order). d_points is computed
//    in the same pass. Workspace: B x (blocks - 1) plane copies, capped at 128 MiB. Measured
//    4-10x faster than sort on PoCL (2 cores). With B >= compute units there is one block per
//    scene and no partial copy at all.
//  * sort (GPU default, not yet measured on a GPU): each (point, plane) is bucketed by its bilinear
//    cell, cells numbered across the batch (scene-major), with a stable counting sort (per-block
//    integer histograms, a column scan, a scan of the totals, a stable scatter in point order);
//    then one work-item per (texel, channel vector) sums the contributions of its four
//    neighbouring cells in fixed order; d_points in a separate per-point kernel. Workspace (as
//    i32): 3BP + blocks x 3BR^2 + 3BR^2 + 1 ints (at most 64 MiB of histograms).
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
    int batch = 1; // scenes in one call (>= 1): planes [batch, 3, R, R, C], points [batch, P, 3]
};

// Feature width of one point: C (sum) or 3C (concat).
int triplane_feature_width(const TriplaneDesc& d);
// Elements of one scene's planes, 3 R^2 C (the batch stride of planes and d_planes).
std::size_t triplane_plane_elements(const TriplaneDesc& d);

// features[b, p, :] = lookup(planes[b], points[b, p])
//   features [B, P, C] or [B, P, 3C]; points [B, P, 3]; planes [B, 3, R, R, C]; P points per scene
void triplane_forward(Context& ctx, const TriplaneDesc& d, const Tensor& features,
                      const Tensor& points, const Tensor& planes, int P);

enum class TriplaneScheme { device_default, stream, sort };

// f32 elements of the workspace triplane_backward needs for P points per scene with `scheme` on
// `device` (at least 1). The sort scheme's integers live in the same f32 tensor (both 4 bytes).
std::size_t
triplane_backward_workspace_elements(const DeviceInfo& device, const TriplaneDesc& d, int P,
                                     TriplaneScheme scheme = TriplaneScheme::device_default);

// Backward of the lookup:
//   d_points [B, P, 3]         ASSIGNED when non-null
//   d_planes [B, 3, R, R, C]   ACCUMULATED (+=), deterministically (no float atomics,
//                              bit-identical run to run)
//   workspace                  f32 [>= triplane_backward_workspace_elements(...)], caller-owned;
//                              must not overlap any other argument
//   d_features [B, P, C|3C]; points [B, P, 3]; planes [B, 3, R, R, C]
void triplane_backward(Context& ctx, const TriplaneDesc& d, const Tensor* d_points,
                       const Tensor& d_planes, const Tensor& workspace, const Tensor& d_features,
                       const Tensor& points, const Tensor& planes, int P,
                       TriplaneScheme scheme = TriplaneScheme::device_default);
// The same with the workspace taken from ctx.scratch("triplane.workspace") (tests, tools): the
// Context's scratch only grows, and each growth is counted in ctx.counters().allocations.
void triplane_backward(Context& ctx, const TriplaneDesc& d, const Tensor* d_points,
                       const Tensor& d_planes, const Tensor& d_features, const Tensor& points,
                       const Tensor& planes, int P,
                       TriplaneScheme scheme = TriplaneScheme::device_default);

} // namespace gcray::ops
