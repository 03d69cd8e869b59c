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
// Batch: d.plane.batch = B scenes share the one decoder (params) and each has its own planes:
// planes [B, 3, R, R, C], points [B, P, 3], sdf [B, P], grid [B, G, G, G], all tight. d_params
// sums over all B P points (scene-major order); d_planes is per scene. B = 1 is the unbatched op,
// bit for bit.
//
// Argument order (runtime/ops/CONVENTIONS.md): outputs, workspace, inputs (points, upstream
// gradients), then the planes and params (both read like parameters), then the sizes.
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
    TriplaneDesc plane; // channels C, resolution R >= 2, bound B > 0, reduce, batch (scenes)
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

// sdf[b, p] = F(planes[b], points[b, p]); features[b, p, :] = lookup(planes[b], points[b, p])
// when non-null.
//   sdf [B, P]; features [B, P, Cf]; points [B, P, 3]; planes [B, 3, R, R, C];
//   params [sdf_param_count]
void sdf_forward(Context& ctx, const SdfDesc& d, const Tensor& sdf, const Tensor* features,
                 const Tensor& points, const Tensor& planes, const Tensor& params, int P,
                 const SdfTunables* tunables = nullptr);

// grid[b, z, y, x] = F(planes[b], (-B + x s, -B + y s, -B + z s)), s = 2B / (G - 1): the G^3
// lattice spanning [-B, B]^3, x fastest; each coordinate is rounded once, as fma(i, s, -B) in
// float. 2 <= G <= kSdfMaxGrid; grid [B, G, G, G]. Enqueued per scene in launches of
// tunables.grid_slab lattice points (no points buffer), so that no single launch runs long (GPU
// watchdogs).
void sdf_grid(Context& ctx, const SdfDesc& d, const Tensor& grid, const Tensor& planes,
              const Tensor& params, int G, const SdfTunables* tunables = nullptr);
// The same G^3 lattice over [-L, L]^3 with L = lattice_bound (> 0, finite) instead of the planes'
// cube: a tighter cube around an object gives marching cubes finer cells at the same G; where
// L > B the lattice reaches past the planes, which read their clamped border there.
void sdf_grid(Context& ctx, const SdfDesc& d, const Tensor& grid, const Tensor& planes,
              const Tensor& params, int G, float lattice_bound,
              const SdfTunables* tunables = nullptr);

// f32 elements of the workspace sdf_backward needs for P points per scene (the triplane
// backward's included, when d_planes is wanted; asking for it always is simplest).
std::size_t sdf_backward_workspace_elements(const DeviceInfo& device, const SdfDesc& d, int P,
                                            const SdfTunables* tunables = nullptr);

// The gradient wrt the looked-up features [B, P, Cf] (d_features included) that sdf_backward
// leaves at the start of its workspace: a view of `workspace`, valid until it is reused.
Tensor sdf_backward_feature_gradient(const SdfDesc& d, const Tensor& workspace, int P);

// Backward of sdf_forward for the loss gradient d_sdf [B, P] (and d_features [B, P, Cf], the
// gradient wrt the features output, when non-null):
//   d_points [B, P, 3]          ASSIGNED, when non-null
//   d_planes [B, 3, R, R, C]    ACCUMULATED (+=) by ops::triplane_backward, when non-null
//   d_params [sdf_param_count]  ACCUMULATED (+=), summed over all B P points
//   workspace                   f32 [>= sdf_backward_workspace_elements(...)], caller-owned
void sdf_backward(Context& ctx, const SdfDesc& d, const Tensor* d_points, const Tensor* d_planes,
                  const Tensor& d_params, const Tensor& workspace, const Tensor& d_sdf,
                  const Tensor* d_features, const Tensor& points, const Tensor& planes,
                  const Tensor& params, int P, const SdfTunables* tunables = nullptr);
// The same with the workspace taken from ctx.scratch("sdf.workspace") (tests, tools): the
// Context's scratch only grows, and each growth is counted in ctx.counters().allocations.
void sdf_backward(Context& ctx, const SdfDesc& d, const Tensor* d_points, const Tensor* d_planes,
                  const Tensor& d_params, const Tensor& d_sdf, const Tensor* d_features,
                  const Tensor& points, const Tensor& planes, const Tensor& params, int P,
                  const SdfTunables* tunables = nullptr);

} // namespace gcray::ops
