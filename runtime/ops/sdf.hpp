// The SDF decoder fused with the triplane lookup (DESIGN.md §1/§5): F(x) = D(lookup(planes, x)),
// D an MLP of `layers` hidden layers of width H with softplus(beta) activations and a linear
// output. Forward on points (optionally also returning the looked-up features), forward on a
// G^3 lattice for marching cubes, and a deterministic backward into the parameters, the points
// and, through ops::triplane_backward, the planes.
//
// Parameter layout, one flat f32 tensor [sdf_param_count(d)] (each layer a row-major block of
// weights [in, out] followed by its bias [out]):
//   W0 [Cf, H], b0 [H], W1 [H, H], b1 [H], ..., W(L-1) [H, H], b(L-1) [H], Wout [H, 1], bout [1]
// with Cf = C (reduce sum) or 3C (reduce concat).
//
// Determinism: the backward recomputes the forward per point and writes each chunk's layer inputs
// and pre-activation gradients to the workspace; every weight-gradient entry is then summed by a
// single work-item in point order (per segment), and the segments are added in order. No float
// atomics; the same inputs on the same device give bit-identical gradients.
//
// Numerics: softplus(z) = max(z, 0) + log1p(exp(-beta |z|)) / beta with the kernel's own exp and
// log1p (Cephes polynomials, ~1-2 ulp; exp(-t) for t > 80 is taken as 0 and slopes below e^-30
// as 0, so that no subnormal enters the arithmetic; NaN propagates). Compared with a double
// host reference the sdf agrees to ~1e-6 absolute at |sdf| ~ 1.
#pragma once

#include "runtime/context.hpp"
#include "runtime/ops/triplane.hpp"

#include <cstddef>
#include <vector>

namespace gcray::ops {

struct SdfDesc {
    TriplaneDesc plane; // channels C, resolution R >= 2, bound B > 0, reduce (sum/concat)
    int hidden = 64;    // H, width of every hidden layer: 1..kSdfMaxHidden
    int layers = 2;     // hidden layers: 1..kSdfMaxLayers
    float beta = 100.f; // softplus sharpness: softplus(z) = log(1 + exp(beta z)) / beta, > 0
};

constexpr int kSdfMaxHidden = 256;
constexpr int kSdfMaxLayers = 4;
constexpr int kSdfMaxChannels = 256;
constexpr int kSdfMaxGrid = 1024;

// Cf: C (sum) or 3C (concat).
int sdf_feature_width(const SdfDesc& d);
// Elements of the flat parameter tensor.
std::size_t sdf_param_count(const SdfDesc& d);

// Where one layer lives in the parameter tensor (element offsets).
struct SdfLayerOffsets {
    std::size_t weight = 0; // [in, out], row-major
    std::size_t bias = 0;   // [out]
    int in = 0, out = 0;
};
// The hidden layers in order, then the output layer (out = 1).
std::vector<SdfLayerOffsets> sdf_param_layout(const SdfDesc& d);

// Throws InvalidArgument unless the description is supported.
void sdf_check_desc(const SdfDesc& d, const char* op);

// Per-device tunables (the host side of kernels/sdf.cl's #ifndef defaults).
struct SdfTunables {
    int vector_width = 16;   // SDF_VW upper bound (the largest of 16/8/4/2/1 dividing H is used)
    int points_per_item = 4; // SDF_PB
    int local_params = 0;    // SDF_LOCAL_PARAMS: stage parameters in local memory when they fit
    int grad_rows = 4;       // SDF_KB
    int grad_vectors = 4;    // SDF_JV upper bound
    int work_group = 8;      // work-items per group of the per-point kernels
    int grad_work_group = 1; // work-items per group of the weight-gradient kernels
    int chunk = 2048;        // points per backward chunk (workspace rows)
    int segments = 1;        // weight-gradient segments per chunk (parallelism for GPUs)
    int grid_slab = 1 << 20; // lattice points per grid launch
};
// The defaults for a device, looked up vendor -> architecture -> device.
SdfTunables sdf_default_tunables(const DeviceInfo& device);

// Every op below takes an optional `tunables` (nullptr: the device's defaults).

// sdf[p] = F(points[p]) for p < P; features[p, :] = lookup(planes, points[p]) when non-null.
//   planes [3, R, R, C]; params [sdf_param_count]; points [P, 3]; sdf [P]; features [P, Cf]
void sdf_forward(Context& ctx, const SdfDesc& d, const Tensor& planes, const Tensor& params,
                 const Tensor& points, int P, const Tensor& sdf, const Tensor* features = nullptr,
                 const SdfTunables* tunables = nullptr);

// grid[z, y, x] = F(-B + x s, -B + y s, -B + z s), s = 2B / (G - 1): the G^3 lattice spanning
// [-B, B]^3, x fastest; each coordinate is rounded once, as fma(i, s, -B) in float.
// 2 <= G <= kSdfMaxGrid; grid [G, G, G]. Enqueued in launches of tunables.grid_slab lattice points
// (no points buffer), so that no single launch runs long (GPU watchdogs).
void sdf_grid(Context& ctx, const SdfDesc& d, const Tensor& planes, const Tensor& params, int G,
              const Tensor& grid, const SdfTunables* tunables = nullptr);

// Device scratch of the backward, owned by the caller across calls; the op (re)allocates it on
// first use and on growth. One workspace must not serve two calls in flight at once.
struct SdfWorkspace {
    Tensor saved;      // per-chunk layer inputs and pre-activation gradients
    Tensor partial;    // [segments, sdf_param_count]: per-segment weight-gradient sums
    Tensor weights_t;  // the hidden weights transposed, for back-propagation
    Tensor d_features; // [P, Cf]: the gradient wrt the looked-up features after a backward
                       // (sized for the whole P: 4 P Cf bytes, 400 MB at P = 2^20, Cf = 96)
    TriplaneWorkspace triplane;
};

// Backward of sdf_forward for the loss gradient d_sdf [P] (and d_features [P, Cf], the gradient
// wrt the features output, when non-null):
//   d_params [sdf_param_count]  ACCUMULATED (+=)
//   d_points [P, 3]             ASSIGNED, when non-null
//   d_planes [3, R, R, C]       ACCUMULATED (+=) by ops::triplane_backward, when non-null
// Afterwards the first P * Cf elements of ws.d_features hold the gradient wrt the looked-up
// features (d_features included).
void sdf_backward(Context& ctx, const SdfDesc& d, const Tensor& planes, const Tensor& params,
                  const Tensor& points, int P, const Tensor& d_sdf, const Tensor* d_features,
                  const Tensor& d_params, const Tensor* d_points, const Tensor* d_planes,
                  SdfWorkspace& ws, const SdfTunables* tunables = nullptr);

} // namespace gcray::ops
