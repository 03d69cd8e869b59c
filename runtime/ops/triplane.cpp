// Launchers for kernels/triplane.cl: argument checks, per-device launch shapes, the backward's
// scheme choice and its scratch.
#include "runtime/ops/triplane.hpp"

#include "runtime/tunables.hpp"

#include <algorithm>
#include <climits>
#include <cmath>
#include <string>

namespace gcray::ops {
namespace {

struct TriplaneParams {
    int fwd_vpi;             // channel vectors per forward work-item (large: one item per point)
    int local;               // work-group size of the per-point and per-texel kernels
    int sort;                // plane-gradient scheme: 0 = stream, 1 = sort
    int blocks_per_cu;       // stream: point blocks per compute unit (each block one work-item)
    int min_block_points;    // stream and sort: fewest points worth a block of their own
    long max_partial_floats; // stream: most floats in the partial plane copies
    int sort_max_blocks;     // sort: most histogram blocks (each one a serial work-item)
    long sort_max_counts;    // sort: most ints in the per-block histograms
};

// CPUs: one work-item walks a point's whole texel rows (the caches hold them), and the backward
// streams points into one plane copy per core. GPUs: items per channel vector so loads coalesce,
// and the sort scheme, whose parallelism is one item per texel and channel vector.
constexpr TriplaneParams kCpu{1 << 20, 64, 0, 1, 2048, 1L << 25, 64, 1L << 22};
constexpr TriplaneParams kGpu{1, 256, 1, 1, 256, 1L << 25, 2048, 1L << 24};

TriplaneParams params_for(const DeviceInfo& dev) {
    const TriplaneParams base = dev.is_gpu() ? kGpu : kCpu;
    return lookup_defaults<TriplaneParams>(dev, {{"pocl", "", "", kCpu}}, base);
}

const char* const kFwd = "triplane_forward";
const char* const kBwd = "triplane_backward";

std::string where(const char* op, const char* what) {
    return std::string(op) + ": " + what;
}

// Checks the descriptor and P; returns the feature width.
int check_desc(const TriplaneDesc& d, int P, const char* op) {
    if (d.channels < 1)
        throw InvalidArgument(where(op, "channels must be >= 1, got ") +
                              std::to_string(d.channels));
    if (d.resolution < 2)
        throw InvalidArgument(where(op, "resolution must be >= 2 (corner-aligned texels), got ") +
                              std::to_string(d.resolution));
    if (!(d.bound > 0.f) || !std::isfinite(d.bound))
        throw InvalidArgument(where(op, "bound must be finite and > 0, got ") +
                              std::to_string(d.bound));
    if (P < 0)
        throw InvalidArgument(where(op, "P must be >= 0, got ") + std::to_string(P));
    if (d.reduce != TriplaneReduce::sum && d.reduce != TriplaneReduce::concat)
        throw InvalidArgument(where(op, "unknown reduce mode"));
    const long R = d.resolution, C = d.channels;
    const long width = d.reduce == TriplaneReduce::concat ? 3 * C : C;
    if (3 * R * R * C + 1 > INT_MAX || static_cast<long>(P) * width > INT_MAX || 3L * P > INT_MAX)
        throw InvalidArgument(where(op, "planes or features exceed the 32-bit index range "
                                        "of the kernels"));
    return static_cast<int>(width);
}

std::size_t plane_elements(const TriplaneDesc& d) {
    return 3 * static_cast<std::size_t>(d.resolution) * d.resolution * d.channels;
}

int vec_width(const TriplaneDesc& d) {
    return d.channels % 4 == 0 ? 4 : 1;
}

const Kernel& kernel(Context& ctx, const TriplaneDesc& d, const char* name) {
    return ctx.kernel("triplane", name, Defines().set("TRI_VEC", vec_width(d)).list());
}

// u = a * scale + offset maps [-B, B] onto [0, R - 1].
float coord_scale(const TriplaneDesc& d) {
    return static_cast<float>(d.resolution - 1) / (2.f * d.bound);
}
float coord_offset(const TriplaneDesc& d) {
    return static_cast<float>(d.resolution - 1) / 2.f;
}

// A scratch tensor of at least n elements, reallocated only when too small.
void ensure(Context& ctx, Tensor& t, std::size_t n, DType dtype, const char* name) {
    if (!t || t.dtype() != dtype || t.numel() < n)
        t = ctx.tensor({static_cast<std::int64_t>(std::max<std::size_t>(n, 1))}, dtype, name);
}

int ceil_div(long a, long b) {
    return static_cast<int>((a + b - 1) / b);
}

// Returns true when it also assigned d_points.
bool backward_stream(Context& ctx, const TriplaneDesc& d, const TriplaneParams& tp,
                     const Tensor& planes, const Tensor& points, int P, const Tensor& d_features,
                     const Tensor& d_planes, const Tensor* d_points, TriplaneWorkspace& ws) {
    const int R = d.resolution, C = d.channels;
    const int nv = C / vec_width(d);
    // One channel group: splitting channels would re-read every point per group.
    const int groups = 1;
    const int cus = static_cast<int>(std::max<cl_uint>(1, ctx.device().compute_units));
    const int want = std::max(1, cus * tp.blocks_per_cu);
    const std::size_t n = plane_elements(d);
    // Many cores and big planes: cap the partial copies' memory (fewer blocks, less parallelism).
    const int by_memory =
        1 + static_cast<int>(std::min<std::size_t>(
                INT_MAX - 1, static_cast<std::size_t>(tp.max_partial_floats) / n));
    const int blocks = std::clamp(ceil_div(P, tp.min_block_points), 1, std::min(want, by_memory));
    const int per_block = ceil_div(P, blocks);
    const int copies = blocks - 1;
    ensure(ctx, ws.partial, n * static_cast<std::size_t>(std::max(copies, 1)), DType::f32,
           "triplane.partial");
    if (copies > 0)
        ctx.launch(kernel(ctx, d, "triplane_zero_i32"), Range(n * copies), Range(256), ws.partial,
                   static_cast<int>(n * copies)); // 0 bits are 0.f
    const bool with_points = d_points != nullptr && groups == 1;
    ctx.launch(kernel(ctx, d, "triplane_backward_stream"), Range(blocks * groups), Range(1), planes,
               points, d_features, d_planes, ws.partial, with_points ? *d_points : ws.partial, P, R,
               C, coord_scale(d), coord_offset(d), d.reduce == TriplaneReduce::concat ? 1 : 0, nv,
               groups, per_block, blocks, with_points ? 1 : 0);
    if (copies > 0)
        ctx.launch(kernel(ctx, d, "triplane_reduce_partials"), Range(n),
                   Range(static_cast<std::size_t>(tp.local)), d_planes, ws.partial,
                   static_cast<int>(n), copies);
    return with_points;
}

void backward_sort(Context& ctx, const TriplaneDesc& d, const TriplaneParams& tp,
                   const Tensor& points, int P, const Tensor& d_features, const Tensor& d_planes,
                   TriplaneWorkspace& ws) {
    const int R = d.resolution, C = d.channels;
    const int K = 3 * R * R;
    const long by_memory = std::max(1L, tp.sort_max_counts / K);
    const int blocks = static_cast<int>(std::clamp<long>(
        ceil_div(P, tp.min_block_points), 1, std::min<long>(tp.sort_max_blocks, by_memory)));
    const int per_block = ceil_div(P, blocks);
    const std::size_t counts = static_cast<std::size_t>(blocks) * K;
    ensure(ctx, ws.counts, counts, DType::i32, "triplane.counts");
    ensure(ctx, ws.cell_start, static_cast<std::size_t>(K) + 1, DType::i32, "triplane.cell_start");
    ensure(ctx, ws.sorted, 3 * static_cast<std::size_t>(P), DType::i32, "triplane.sorted");
    const float scale = coord_scale(d), offset = coord_offset(d);
    const std::size_t local = static_cast<std::size_t>(tp.local);
    const std::size_t serial_local = 1; // one serial walker per block, any block count
    ctx.launch(kernel(ctx, d, "triplane_zero_i32"), Range(counts), Range(local), ws.counts,
               static_cast<int>(counts));
    ctx.launch(kernel(ctx, d, "triplane_sort_count"), Range(blocks), Range(serial_local), points,
               ws.counts, P, R, scale, offset, per_block, blocks);
    ctx.launch(kernel(ctx, d, "triplane_sort_column_scan"), Range(K), Range(local), ws.counts,
               ws.cell_start, K, blocks);
    const Kernel& scan = kernel(ctx, d, "triplane_sort_key_scan");
    const std::size_t scan_local = std::min<std::size_t>(256, scan.max_work_group_size);
    ctx.launch(scan, Range(scan_local), Range(scan_local), ws.cell_start,
               LocalBytes{scan_local * sizeof(int)}, K);
    ctx.launch(kernel(ctx, d, "triplane_sort_scatter"), Range(blocks), Range(serial_local), points,
               ws.counts, ws.cell_start, ws.sorted, P, R, scale, offset, per_block, blocks);
    const std::size_t nv = static_cast<std::size_t>(C / vec_width(d));
    ctx.launch(kernel(ctx, d, "triplane_sort_gather"), Range(static_cast<std::size_t>(K) * nv),
               Range(local), points, d_features, ws.cell_start, ws.sorted, d_planes, R, C, scale,
               offset, d.reduce == TriplaneReduce::concat ? 1 : 0);
}

} // namespace

int triplane_feature_width(const TriplaneDesc& d) {
    return d.reduce == TriplaneReduce::concat ? 3 * d.channels : d.channels;
}

void triplane_forward(Context& ctx, const TriplaneDesc& d, const Tensor& planes,
                      const Tensor& points, int P, const Tensor& features) {
    const int width = check_desc(d, P, kFwd);
    require_elements(planes, plane_elements(d), DType::f32, kFwd, "planes");
    require_elements(points, 3 * static_cast<std::size_t>(P), DType::f32, kFwd, "points");
    require_elements(features, static_cast<std::size_t>(P) * width, DType::f32, kFwd, "features");
    if (P == 0)
        return;
    const TriplaneParams tp = params_for(ctx.device());
    const int nv = d.channels / vec_width(d);
    const int vpi = std::clamp(tp.fwd_vpi, 1, nv);
    const int groups = ceil_div(nv, vpi);
    if (static_cast<long>(P) * groups > INT_MAX)
        throw InvalidArgument(where(kFwd, "P x channel groups exceeds the 32-bit index range"));
    ctx.launch(kernel(ctx, d, "triplane_forward"),
               Range(static_cast<std::size_t>(P) * static_cast<std::size_t>(groups)),
               Range(static_cast<std::size_t>(tp.local)), planes, points, features, P, d.resolution,
               d.channels, coord_scale(d), coord_offset(d),
               d.reduce == TriplaneReduce::concat ? 1 : 0, vpi, groups);
}

void triplane_backward(Context& ctx, const TriplaneDesc& d, const Tensor& planes,
                       const Tensor& points, int P, const Tensor& d_features,
                       const Tensor& d_planes, const Tensor* d_points, TriplaneWorkspace& ws) {
    triplane_backward(ctx, d, planes, points, P, d_features, d_planes, d_points, ws,
                      TriplaneScheme::device_default);
}

void triplane_backward(Context& ctx, const TriplaneDesc& d, const Tensor& planes,
                       const Tensor& points, int P, const Tensor& d_features,
                       const Tensor& d_planes, const Tensor* d_points, TriplaneWorkspace& ws,
                       TriplaneScheme scheme) {
    const int width = check_desc(d, P, kBwd);
    require_elements(planes, plane_elements(d), DType::f32, kBwd, "planes");
    require_elements(points, 3 * static_cast<std::size_t>(P), DType::f32, kBwd, "points");
    require_elements(d_features, static_cast<std::size_t>(P) * width, DType::f32, kBwd,
                     "d_features");
    require_elements(d_planes, plane_elements(d), DType::f32, kBwd, "d_planes");
    if (d_points)
        require_elements(*d_points, 3 * static_cast<std::size_t>(P), DType::f32, kBwd, "d_points");
    if (d_planes.overlaps(planes) || d_planes.overlaps(d_features) || d_planes.overlaps(points))
        throw InvalidArgument(
            where(kBwd, "d_planes must not overlap planes, points or d_features"));
    if (d_points && (d_points->overlaps(d_planes) || d_points->overlaps(planes) ||
                     d_points->overlaps(points) || d_points->overlaps(d_features)))
        throw InvalidArgument(
            where(kBwd, "d_points must not overlap planes, points, d_features or d_planes"));
    if (P == 0)
        return;
    const TriplaneParams tp = params_for(ctx.device());
    const bool sort = scheme == TriplaneScheme::sort ||
                      (scheme == TriplaneScheme::device_default && tp.sort != 0);
    bool points_done = false;
    if (sort)
        backward_sort(ctx, d, tp, points, P, d_features, d_planes, ws);
    else
        points_done =
            backward_stream(ctx, d, tp, planes, points, P, d_features, d_planes, d_points, ws);
    if (d_points && !points_done)
        ctx.launch(kernel(ctx, d, "triplane_backward_points"), Range(static_cast<std::size_t>(P)),
                   Range(static_cast<std::size_t>(tp.local)), planes, points, d_features, *d_points,
                   P, d.resolution, d.channels, coord_scale(d), coord_offset(d),
                   d.reduce == TriplaneReduce::concat ? 1 : 0);
}

} // namespace gcray::ops
