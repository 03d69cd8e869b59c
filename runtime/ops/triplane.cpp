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
    if (d.batch < 1)
        throw InvalidArgument(where(op, "batch must be >= 1, got ") + std::to_string(d.batch));
    if (P < 0)
        throw InvalidArgument(where(op, "P must be >= 0, got ") + std::to_string(P));
    if (d.reduce != TriplaneReduce::sum && d.reduce != TriplaneReduce::concat)
        throw InvalidArgument(where(op, "unknown reduce mode"));
    const long long B = d.batch, R = d.resolution, C = d.channels, N = B * P;
    const long long width = d.reduce == TriplaneReduce::concat ? 3 * C : C;
    if (B * 3 * R * R * C + 1 > INT_MAX || N * width > INT_MAX || 3 * N > INT_MAX)
        throw InvalidArgument(where(op, "planes or features of the batch exceed the 32-bit index "
                                        "range of the kernels"));
    return static_cast<int>(width);
}

std::size_t batch_plane_elements(const TriplaneDesc& d) {
    return static_cast<std::size_t>(d.batch) * triplane_plane_elements(d);
}

// Points of the whole batch.
std::size_t batch_points(const TriplaneDesc& d, int P) {
    return static_cast<std::size_t>(d.batch) * static_cast<std::size_t>(P);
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

int ceil_div(long long a, long long b) {
    return static_cast<int>((a + b - 1) / b);
}

// Workspace sub-views start on 16-element (64-byte) boundaries, as fresh buffers do.
std::size_t align16(std::size_t n) {
    return (n + 15) / 16 * 16;
}

bool use_sort(const TriplaneParams& tp, TriplaneScheme scheme) {
    return scheme == TriplaneScheme::sort ||
           (scheme == TriplaneScheme::device_default && tp.sort != 0);
}

// The stream scheme's cut: `blocks` per scene of `per_block` points; B x (blocks - 1) copies.
struct StreamPlan {
    int blocks = 1, per_block = 0;
    std::size_t copy_floats = 0; // B (blocks - 1) 3 R^2 C
};

StreamPlan stream_plan(const DeviceInfo& dev, const TriplaneDesc& d, const TriplaneParams& tp,
                       int P) {
    const int cus = static_cast<int>(std::max<cl_uint>(1, dev.compute_units));
    // The batch's scenes already give parallelism: split each one only as far as the device
    // still has idle compute units (B = 1: the unbatched cut).
    const int want = ceil_div(std::max(1, cus * tp.blocks_per_cu), d.batch);
    const std::size_t n = batch_plane_elements(d);
    // Many cores and big planes: cap the partial copies' memory (fewer blocks, less parallelism).
    const int by_memory =
        1 + static_cast<int>(std::min<std::size_t>(
                INT_MAX - 1, static_cast<std::size_t>(tp.max_partial_floats) / n));
    StreamPlan s;
    s.blocks = std::clamp(ceil_div(P, tp.min_block_points), 1, std::min(want, by_memory));
    s.per_block = ceil_div(P, s.blocks);
    s.copy_floats = n * static_cast<std::size_t>(s.blocks - 1);
    return s;
}

// The sort scheme's cut of the batch's N = B P points, and its workspace layout (i32 elements).
struct SortPlan {
    int keys = 0, blocks = 1, per_block = 0;
    std::size_t counts = 0, counts_at = 0, start_at = 0, sorted_at = 0, total = 0;
};

SortPlan sort_plan(const TriplaneDesc& d, const TriplaneParams& tp, int P) {
    SortPlan s;
    const long long N = static_cast<long long>(batch_points(d, P));
    s.keys = 3 * d.batch * d.resolution * d.resolution;
    const long by_memory = std::max(1L, tp.sort_max_counts / s.keys);
    s.blocks = static_cast<int>(std::clamp<long>(ceil_div(N, tp.min_block_points), 1,
                                                 std::min<long>(tp.sort_max_blocks, by_memory)));
    s.per_block = ceil_div(N, s.blocks);
    s.counts = static_cast<std::size_t>(s.blocks) * static_cast<std::size_t>(s.keys);
    s.counts_at = 0;
    s.start_at = align16(s.counts);
    s.sorted_at = s.start_at + align16(static_cast<std::size_t>(s.keys) + 1);
    s.total = s.sorted_at + 3 * static_cast<std::size_t>(N);
    return s;
}

Tensor ints(const Tensor& ws, std::size_t at, std::size_t n, const char* name) {
    return Tensor(ws.buffer(), ws.offset() + at,
                  {static_cast<std::int64_t>(std::max<std::size_t>(n, 1))}, DType::i32, name);
}

// Returns true when it also assigned d_points.
bool backward_stream(Context& ctx, const TriplaneDesc& d, const TriplaneParams& tp,
                     const Tensor* d_points, const Tensor& d_planes, const Tensor& ws,
                     const Tensor& d_features, const Tensor& points, const Tensor& planes, int P) {
    const int R = d.resolution, C = d.channels;
    const int nv = C / vec_width(d);
    // One channel group: splitting channels would re-read every point per group.
    const int groups = 1;
    const StreamPlan sp = stream_plan(ctx.device(), d, tp, P);
    const int copies = sp.blocks - 1;
    const Tensor partial = copies > 0 ? ws.prefix({static_cast<std::int64_t>(sp.copy_floats)})
                                      : d_planes; // unused: bound only to fill the argument
    if (copies > 0)
        ctx.launch(kernel(ctx, d, "triplane_zero_i32"), Range(sp.copy_floats), Range(256), partial,
                   static_cast<int>(sp.copy_floats)); // 0 bits are 0.f
    const bool with_points = d_points != nullptr && groups == 1;
    ctx.launch(kernel(ctx, d, "triplane_backward_stream"),
               Range(static_cast<std::size_t>(d.batch) * sp.blocks * groups), Range(1),
               with_points ? *d_points : d_planes, d_planes, partial, d_features, points, planes,
               d.batch, P, R, C, coord_scale(d), coord_offset(d),
               d.reduce == TriplaneReduce::concat ? 1 : 0, nv, groups, sp.per_block, sp.blocks,
               with_points ? 1 : 0);
    if (copies > 0)
        ctx.launch(kernel(ctx, d, "triplane_reduce_partials"),
                   Range(triplane_plane_elements(d), static_cast<std::size_t>(d.batch)),
                   Range(static_cast<std::size_t>(tp.local), 1), d_planes, partial,
                   static_cast<int>(triplane_plane_elements(d)), copies);
    return with_points;
}

void backward_sort(Context& ctx, const TriplaneDesc& d, const TriplaneParams& tp,
                   const Tensor& d_planes, const Tensor& ws, const Tensor& d_features,
                   const Tensor& points, int P) {
    const int R = d.resolution, C = d.channels;
    const SortPlan sp = sort_plan(d, tp, P);
    const int K = sp.keys, N = static_cast<int>(batch_points(d, P));
    const Tensor counts = ints(ws, sp.counts_at, sp.counts, "triplane.counts");
    const Tensor cell_start =
        ints(ws, sp.start_at, static_cast<std::size_t>(K) + 1, "triplane.cell_start");
    const Tensor sorted =
        ints(ws, sp.sorted_at, 3 * static_cast<std::size_t>(N), "triplane.sorted");
    const float scale = coord_scale(d), offset = coord_offset(d);
    const std::size_t local = static_cast<std::size_t>(tp.local);
    const std::size_t serial_local = 1; // one serial walker per block, any block count
    ctx.launch(kernel(ctx, d, "triplane_zero_i32"), Range(sp.counts), Range(local), counts,
               static_cast<int>(sp.counts));
    ctx.launch(kernel(ctx, d, "triplane_sort_count"), Range(sp.blocks), Range(serial_local), counts,
               points, N, P, R, scale, offset, sp.per_block, sp.blocks);
    ctx.launch(kernel(ctx, d, "triplane_sort_column_scan"), Range(K), Range(local), counts,
               cell_start, K, sp.blocks);
    const Kernel& scan = kernel(ctx, d, "triplane_sort_key_scan");
    const std::size_t scan_local = std::min<std::size_t>(256, scan.max_work_group_size);
    ctx.launch(scan, Range(scan_local), Range(scan_local), cell_start,
               LocalBytes{scan_local * sizeof(int)}, K);
    ctx.launch(kernel(ctx, d, "triplane_sort_scatter"), Range(sp.blocks), Range(serial_local),
               sorted, counts, cell_start, points, N, P, R, scale, offset, sp.per_block, sp.blocks);
    const std::size_t nv = static_cast<std::size_t>(C / vec_width(d));
    ctx.launch(kernel(ctx, d, "triplane_sort_gather"), Range(static_cast<std::size_t>(K) * nv),
               Range(local), d_planes, cell_start, sorted, d_features, points, d.batch, R, C, scale,
               offset, d.reduce == TriplaneReduce::concat ? 1 : 0);
}

} // namespace

int triplane_feature_width(const TriplaneDesc& d) {
    return d.reduce == TriplaneReduce::concat ? 3 * d.channels : d.channels;
}

std::size_t triplane_plane_elements(const TriplaneDesc& d) {
    return 3 * static_cast<std::size_t>(d.resolution) * d.resolution * d.channels;
}

std::size_t triplane_backward_workspace_elements(const DeviceInfo& device, const TriplaneDesc& d,
                                                 int P, TriplaneScheme scheme) {
    check_desc(d, P, "triplane_backward_workspace_elements");
    const TriplaneParams tp = params_for(device);
    const std::size_t n = use_sort(tp, scheme) ? sort_plan(d, tp, P).total
                                               : stream_plan(device, d, tp, P).copy_floats;
    return std::max<std::size_t>(n, 1);
}

void triplane_forward(Context& ctx, const TriplaneDesc& d, const Tensor& features,
                      const Tensor& points, const Tensor& planes, int P) {
    const int width = check_desc(d, P, kFwd);
    const std::size_t N = batch_points(d, P);
    require_elements(planes, batch_plane_elements(d), DType::f32, kFwd, "planes");
    require_elements(points, 3 * N, DType::f32, kFwd, "points");
    require_elements(features, N * width, DType::f32, kFwd, "features");
    if (N == 0)
        return;
    if (features.overlaps(points) || features.overlaps(planes))
        throw InvalidArgument(where(kFwd, "features must not overlap points or planes"));
    const TriplaneParams tp = params_for(ctx.device());
    const int nv = d.channels / vec_width(d);
    const int vpi = std::clamp(tp.fwd_vpi, 1, nv);
    const int groups = ceil_div(nv, vpi);
    if (static_cast<long long>(N) * groups > INT_MAX)
        throw InvalidArgument(where(kFwd, "B x P x channel groups exceeds the 32-bit index range"));
    ctx.launch(kernel(ctx, d, "triplane_forward"),
               Range(static_cast<std::size_t>(P) * static_cast<std::size_t>(groups),
                     static_cast<std::size_t>(d.batch)),
               Range(static_cast<std::size_t>(tp.local), 1), features, points, planes, P,
               d.resolution, d.channels, coord_scale(d), coord_offset(d),
               d.reduce == TriplaneReduce::concat ? 1 : 0, vpi, groups);
}

void triplane_backward(Context& ctx, const TriplaneDesc& d, const Tensor* d_points,
                       const Tensor& d_planes, const Tensor& d_features, const Tensor& points,
                       const Tensor& planes, int P, TriplaneScheme scheme) {
    const std::size_t n = triplane_backward_workspace_elements(ctx.device(), d, P, scheme);
    triplane_backward(ctx, d, d_points, d_planes, ctx.scratch("triplane.workspace", n), d_features,
                      points, planes, P, scheme);
}

void triplane_backward(Context& ctx, const TriplaneDesc& d, const Tensor* d_points,
                       const Tensor& d_planes, const Tensor& workspace, const Tensor& d_features,
                       const Tensor& points, const Tensor& planes, int P, TriplaneScheme scheme) {
    const int width = check_desc(d, P, kBwd);
    const std::size_t N = batch_points(d, P);
    require_elements(planes, batch_plane_elements(d), DType::f32, kBwd, "planes");
    require_elements(points, 3 * N, DType::f32, kBwd, "points");
    require_elements(d_features, N * width, DType::f32, kBwd, "d_features");
    require_elements(d_planes, batch_plane_elements(d), DType::f32, kBwd, "d_planes");
    if (d_points)
        require_elements(*d_points, 3 * N, DType::f32, kBwd, "d_points");
    require_elements(workspace, triplane_backward_workspace_elements(ctx.device(), d, P, scheme),
                     DType::f32, kBwd, "workspace");
    if (d_planes.overlaps(planes) || d_planes.overlaps(d_features) || d_planes.overlaps(points))
        throw InvalidArgument(
            where(kBwd, "d_planes must not overlap planes, points or d_features"));
    if (d_points && (d_points->overlaps(d_planes) || d_points->overlaps(planes) ||
                     d_points->overlaps(points) || d_points->overlaps(d_features)))
        throw InvalidArgument(
            where(kBwd, "d_points must not overlap planes, points, d_features or d_planes"));
    if (workspace.overlaps(d_planes) || workspace.overlaps(planes) || workspace.overlaps(points) ||
        workspace.overlaps(d_features) || (d_points && workspace.overlaps(*d_points)))
        throw InvalidArgument(where(kBwd, "workspace must not overlap any other argument"));
    if (N == 0)
        return;
    const TriplaneParams tp = params_for(ctx.device());
    bool points_done = false;
    if (use_sort(tp, scheme))
        backward_sort(ctx, d, tp, d_planes, workspace, d_features, points, P);
    else
        points_done = backward_stream(ctx, d, tp, d_points, d_planes, workspace, d_features, points,
                                      planes, P);
    if (d_points && !points_done)
        ctx.launch(kernel(ctx, d, "triplane_backward_points"),
                   Range(static_cast<std::size_t>(P), static_cast<std::size_t>(d.batch)),
                   Range(static_cast<std::size_t>(tp.local), 1), *d_points, d_features, points,
                   planes, P, d.resolution, d.channels, coord_scale(d), coord_offset(d),
                   d.reduce == TriplaneReduce::concat ? 1 : 0);
}

} // namespace gcray::ops
