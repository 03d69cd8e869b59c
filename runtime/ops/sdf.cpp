// Launchers for kernels/sdf.cl: argument checks, the compile-time configuration of a decoder
// shape on a device, chunked backward and slabbed grid evaluation.
#include "runtime/ops/sdf.hpp"

#include "runtime/tunables.hpp"

#include <algorithm>
#include <climits>
#include <cmath>
#include <string>

namespace gcray::ops {
namespace {

// A decoder shape resolved against the device tunables: what the kernels are compiled with.
struct Config {
    int C = 0, Cf = 0, H = 0, L = 0, concat = 0;
    int vw = 1, pb = 1, kb = 4, jv = 1, local_params = 0;
    int kpad = 0;            // Cf rounded up to whole vectors
    std::size_t nparams = 0; // parameter count
    SdfTunables tun;
};

int largest_pow2_divisor_upto(int n, int cap) {
    int v = 1;
    while (v * 2 <= cap && n % (v * 2) == 0)
        v *= 2;
    return v;
}

std::string str(const char* op) {
    return std::string(op) + ": ";
}

Config resolve(const DeviceInfo& dev, const SdfDesc& d, const SdfTunables* t, const char* op) {
    sdf_check_desc(d, op);
    Config c;
    c.tun = t ? *t : sdf_default_tunables(dev);
    const SdfTunables& u = c.tun;
    if (u.vector_width < 1 || u.points_per_item < 1 || u.points_per_item > 8 || u.grad_rows < 1 ||
        u.grad_rows > 8 || u.grad_vectors < 1 || u.work_group < 1 || u.grad_work_group < 1 ||
        u.chunk < 1 || u.segments < 1 || u.grid_slab < 1)
        throw InvalidArgument(str(op) + "tunables out of range");
    c.C = d.plane.channels;
    c.concat = d.plane.reduce == TriplaneReduce::concat ? 1 : 0;
    c.Cf = sdf_feature_width(d);
    c.H = d.hidden;
    c.L = d.layers;
    c.vw = largest_pow2_divisor_upto(c.H, std::min(u.vector_width, 16));
    // Register pressure grows with PB * H; keep a work-item's hidden state near 256 floats.
    c.pb = std::max(1, std::min(u.points_per_item, 256 / c.H));
    c.kb = u.grad_rows;
    c.jv = largest_pow2_divisor_upto(c.H / c.vw, u.grad_vectors);
    c.kpad = (c.Cf + c.vw - 1) / c.vw * c.vw;
    c.nparams = sdf_param_count(d);
    c.local_params = u.local_params && c.nparams * sizeof(float) + 1024 <= dev.local_mem_bytes;
    return c;
}

const Kernel& kernel(Context& ctx, const Config& c, const char* name) {
    Defines defs;
    defs.set("SDF_C", c.C)
        .set("SDF_CONCAT", c.concat)
        .set("SDF_H", c.H)
        .set("SDF_L", c.L)
        .set("SDF_VW", c.vw)
        .set("SDF_PB", c.pb)
        .set("SDF_LOCAL_PARAMS", c.local_params)
        .set("SDF_KB", c.kb)
        .set("SDF_JV", c.jv);
    return ctx.kernel("sdf", name, defs.list());
}

std::size_t local_size(const Kernel& k, int wanted) {
    return std::max<std::size_t>(
        1, std::min<std::size_t>(static_cast<std::size_t>(wanted), k.max_work_group_size));
}

std::size_t plane_elements(const SdfDesc& d) {
    const std::size_t R = static_cast<std::size_t>(d.plane.resolution);
    return 3 * R * R * static_cast<std::size_t>(d.plane.channels);
}

void check_points(const SdfDesc& d, int P, const char* op) {
    if (P < 0)
        throw InvalidArgument(str(op) + "negative point count " + std::to_string(P));
    const long long widest = std::max(3, sdf_feature_width(d));
    if (static_cast<long long>(P) * d.plane.batch * widest > INT_MAX)
        throw InvalidArgument(str(op) + std::to_string(d.plane.batch) + " x " + std::to_string(P) +
                              " points exceed the 32-bit index range of the kernels");
}

// Points of the whole batch.
std::size_t batch_points(const SdfDesc& d, int P) {
    return static_cast<std::size_t>(d.plane.batch) * static_cast<std::size_t>(P);
}

// Workspace sub-views start on 16-element (64-byte) boundaries, as fresh buffers do.
std::size_t align16(std::size_t n) {
    return (n + 15) / 16 * 16;
}

// Where the backward's pieces live in its workspace (f32 element offsets, in this order).
struct BackwardLayout {
    int np = 0;        // points per chunk (workspace rows)
    long long row = 0; // floats per workspace row: Cf + 2 L H
    std::size_t d_features = 0, saved = 0, partial = 0, weights_t = 0, triplane = 0, total = 0;
    std::size_t wt_elems = 0, triplane_elems = 0;
};

BackwardLayout backward_layout(const DeviceInfo& dev, const SdfDesc& d, const Config& c, int P) {
    BackwardLayout b;
    const std::size_t N = batch_points(d, P);
    b.np = static_cast<int>(std::min<std::size_t>(static_cast<std::size_t>(c.tun.chunk), N));
    b.row = c.Cf + 2LL * c.L * c.H;
    b.wt_elems =
        static_cast<std::size_t>(c.H) * c.kpad + static_cast<std::size_t>(c.L - 1) * c.H * c.H;
    b.triplane_elems = triplane_backward_workspace_elements(dev, d.plane, P);
    b.d_features = 0;
    b.saved = align16(N * c.Cf);
    b.partial = b.saved + align16(static_cast<std::size_t>(b.np) * static_cast<std::size_t>(b.row));
    b.weights_t = b.partial + align16(static_cast<std::size_t>(c.tun.segments) * c.nparams);
    b.triplane = b.weights_t + align16(b.wt_elems);
    b.total = b.triplane + b.triplane_elems;
    return b;
}

Tensor view(const Tensor& ws, std::size_t at, std::size_t n, const char* name) {
    return ws.slice(at, {static_cast<std::int64_t>(std::max<std::size_t>(n, 1))}).named(name);
}

float coord_scale(const SdfDesc& d) {
    return static_cast<float>(d.plane.resolution - 1) / (2.f * d.plane.bound);
}
float coord_offset(const SdfDesc& d) {
    return static_cast<float>(d.plane.resolution - 1) / 2.f;
}

} // namespace

int sdf_feature_width(const SdfDesc& d) {
    return d.plane.reduce == TriplaneReduce::concat ? 3 * d.plane.channels : d.plane.channels;
}

std::size_t sdf_param_count(const SdfDesc& d) {
    const std::size_t H = static_cast<std::size_t>(d.hidden);
    const std::size_t Cf = static_cast<std::size_t>(sdf_feature_width(d));
    return (Cf + 1) * H + static_cast<std::size_t>(d.layers - 1) * (H + 1) * H + H + 1;
}

std::vector<SdfLayerOffsets> sdf_param_layout(const SdfDesc& d) {
    std::vector<SdfLayerOffsets> layers;
    std::size_t at = 0;
    int in = sdf_feature_width(d);
    for (int l = 0; l <= d.layers; ++l) {
        SdfLayerOffsets o;
        o.in = in;
        o.out = l == d.layers ? 1 : d.hidden;
        o.weight = at;
        o.bias = at + static_cast<std::size_t>(o.in) * o.out;
        at = o.bias + static_cast<std::size_t>(o.out);
        layers.push_back(o);
        in = d.hidden;
    }
    return layers;
}

void sdf_check_desc(const SdfDesc& d, const char* op) {
    const TriplaneDesc& p = d.plane;
    if (p.channels < 1 || p.channels > kSdfMaxChannels)
        throw InvalidArgument(str(op) + "channels " + std::to_string(p.channels) + " not in [1, " +
                              std::to_string(kSdfMaxChannels) + "]");
    if (p.resolution < 2 ||
        3.0 * p.resolution * p.resolution * p.channels > static_cast<double>(INT_MAX))
        throw InvalidArgument(str(op) + "resolution " + std::to_string(p.resolution) +
                              " must be >= 2 and keep 3 R^2 C in the 32-bit index range");
    if (p.batch < 1 ||
        static_cast<double>(p.batch) * 3.0 * p.resolution * p.resolution * p.channels > INT_MAX)
        throw InvalidArgument(str(op) + "batch " + std::to_string(p.batch) +
                              " must be >= 1 and keep 3 B R^2 C in the 32-bit index range");
    if (!(p.bound > 0.f) || !(p.bound < 3.4e38f))
        throw InvalidArgument(str(op) + "bound must be positive and finite, got " +
                              std::to_string(p.bound));
    if (d.hidden < 1 || d.hidden > kSdfMaxHidden)
        throw InvalidArgument(str(op) + "unsupported hidden width " + std::to_string(d.hidden) +
                              " (supported: 1.." + std::to_string(kSdfMaxHidden) + ")");
    if (d.layers < 1 || d.layers > kSdfMaxLayers)
        throw InvalidArgument(str(op) + "unsupported hidden layer count " +
                              std::to_string(d.layers) + " (supported: 1.." +
                              std::to_string(kSdfMaxLayers) + ")");
    if (!(d.beta > 0.f) || !(d.beta < 3.4e38f))
        throw InvalidArgument(str(op) + "softplus beta must be positive and finite, got " +
                              std::to_string(d.beta));
}

SdfTunables sdf_default_tunables(const DeviceInfo& device) {
    SdfTunables cpu; // PoCL and other CPU drivers: float vectors along H, 4 points per item
    SdfTunables gpu;
    gpu.vector_width = 4;
    gpu.points_per_item = 1;
    gpu.local_params = 1;
    gpu.grad_vectors = 1;
    gpu.work_group = 64;
    gpu.grad_work_group = 64;
    gpu.chunk = 65536;
    gpu.segments = 32;
    const SdfTunables& fallback = device.is_gpu() ? gpu : cpu;
    return lookup_defaults<SdfTunables>(device,
                                        {{"pocl", "", "", cpu},
                                         {"nvidia", "", "", gpu},
                                         {"amd", "", "", gpu},
                                         {"intel", "", "", device.is_gpu() ? gpu : cpu}},
                                        fallback);
}

void sdf_forward(Context& ctx, const SdfDesc& d, const Tensor& sdf, const Tensor* features,
                 const Tensor& points, const Tensor& planes, const Tensor& params, int P,
                 const SdfTunables* tunables) {
    const char* op = "sdf_forward";
    const Config c = resolve(ctx.device(), d, tunables, op);
    check_points(d, P, op);
    const std::size_t N = batch_points(d, P);
    require_elements(planes, d.plane.batch * plane_elements(d), DType::f32, op, "planes");
    require_elements(params, c.nparams, DType::f32, op, "params");
    require_elements(points, N * 3, DType::f32, op, "points");
    require_elements(sdf, N, DType::f32, op, "sdf");
    if (features)
        require_elements(*features, N * c.Cf, DType::f32, op, "features");
    if (N == 0)
        return;
    const Kernel& k = kernel(ctx, c, "sdf_forward");
    const std::size_t items = (N + c.pb - 1) / c.pb;
    ctx.launch(k, Range(items), Range(local_size(k, c.tun.work_group)), sdf,
               features ? *features : sdf, points, planes, params, static_cast<int>(N), P,
               d.plane.resolution, coord_scale(d), coord_offset(d), d.beta, features ? 1 : 0);
}

void sdf_grid(Context& ctx, const SdfDesc& d, const Tensor& grid, const Tensor& planes,
              const Tensor& params, int G, const SdfTunables* tunables) {
    sdf_grid(ctx, d, grid, planes, params, G, d.plane.bound, tunables);
}

void sdf_grid(Context& ctx, const SdfDesc& d, const Tensor& grid, const Tensor& planes,
              const Tensor& params, int G, float lattice_bound, const SdfTunables* tunables) {
    const char* op = "sdf_grid";
    const Config c = resolve(ctx.device(), d, tunables, op);
    if (G < 2 || G > kSdfMaxGrid)
        throw InvalidArgument(str(op) + "grid size " + std::to_string(G) + " not in [2, " +
                              std::to_string(kSdfMaxGrid) + "]");
    if (!(std::isfinite(lattice_bound) && lattice_bound > 0.f))
        throw InvalidArgument(str(op) + "lattice bound must be finite and > 0, got " +
                              std::to_string(lattice_bound));
    const long long total = static_cast<long long>(G) * G * G;
    const std::size_t n_planes = plane_elements(d);
    require_elements(planes, d.plane.batch * n_planes, DType::f32, op, "planes");
    require_elements(params, c.nparams, DType::f32, op, "params");
    require_elements(grid, static_cast<std::size_t>(d.plane.batch * total), DType::f32, op, "grid");
    const Kernel& k = kernel(ctx, c, "sdf_grid");
    const std::size_t local = local_size(k, c.tun.work_group);
    const float step = 2.f * lattice_bound / static_cast<float>(G - 1);
    // One scene per launch series: a scene's lattice index fits the kernel's int (G^3 <= 2^30),
    // the batch's may not; the scene's planes and grid are views, so nothing is copied.
    for (int b = 0; b < d.plane.batch; ++b) {
        const Tensor pl = planes.slice(b * n_planes, {static_cast<std::int64_t>(n_planes)});
        const Tensor gr =
            grid.slice(static_cast<std::size_t>(b * total), {static_cast<std::int64_t>(total)});
        for (long long first = 0; first < total; first += c.tun.grid_slab) {
            const int count = static_cast<int>(std::min<long long>(c.tun.grid_slab, total - first));
            const std::size_t items = (static_cast<std::size_t>(count) + c.pb - 1) / c.pb;
            ctx.launch(k, Range(items), Range(local), gr, pl, params, G, static_cast<int>(first),
                       count, d.plane.resolution, coord_scale(d), coord_offset(d), lattice_bound,
                       step, d.beta);
        }
    }
}

std::size_t sdf_backward_workspace_elements(const DeviceInfo& device, const SdfDesc& d, int P,
                                            const SdfTunables* tunables) {
    const char* op = "sdf_backward_workspace_elements";
    const Config c = resolve(device, d, tunables, op);
    check_points(d, P, op);
    return backward_layout(device, d, c, P).total;
}

Tensor sdf_backward_feature_gradient(const SdfDesc& d, const Tensor& workspace, int P) {
    return workspace.slice(0, {static_cast<std::int64_t>(batch_points(d, P)), sdf_feature_width(d)})
        .named("sdf.d_features");
}

void sdf_backward(Context& ctx, const SdfDesc& d, const Tensor* d_points, const Tensor* d_planes,
                  const Tensor& d_params, const Tensor& d_sdf, const Tensor* d_features,
                  const Tensor& points, const Tensor& planes, const Tensor& params, int P,
                  const SdfTunables* tunables) {
    const std::size_t n = sdf_backward_workspace_elements(ctx.device(), d, P, tunables);
    sdf_backward(ctx, d, d_points, d_planes, d_params, ctx.scratch("sdf.workspace", n), d_sdf,
                 d_features, points, planes, params, P, tunables);
}

void sdf_backward(Context& ctx, const SdfDesc& d, const Tensor* d_points, const Tensor* d_planes,
                  const Tensor& d_params, const Tensor& workspace, const Tensor& d_sdf,
                  const Tensor* d_features, const Tensor& points, const Tensor& planes,
                  const Tensor& params, int P, const SdfTunables* tunables) {
    const char* op = "sdf_backward";
    const Config c = resolve(ctx.device(), d, tunables, op);
    check_points(d, P, op);
    const std::size_t N = batch_points(d, P);
    const std::size_t n_planes = d.plane.batch * plane_elements(d);
    require_elements(planes, n_planes, DType::f32, op, "planes");
    require_elements(params, c.nparams, DType::f32, op, "params");
    require_elements(points, N * 3, DType::f32, op, "points");
    require_elements(d_sdf, N, DType::f32, op, "d_sdf");
    if (d_features)
        require_elements(*d_features, N * c.Cf, DType::f32, op, "d_features");
    require_elements(d_params, c.nparams, DType::f32, op, "d_params");
    if (d_points)
        require_elements(*d_points, N * 3, DType::f32, op, "d_points");
    if (d_planes)
        require_elements(*d_planes, n_planes, DType::f32, op, "d_planes");
    const BackwardLayout lay = backward_layout(ctx.device(), d, c, P);
    require_elements(workspace, lay.total, DType::f32, op, "workspace");
    for (const Tensor* t :
         {&planes, &params, &points, &d_sdf, d_features, d_points, d_planes, &d_params})
        if (t && workspace.overlaps(*t))
            throw InvalidArgument(str(op) + "workspace must not overlap any other argument");
    if (N == 0)
        return;

    const int H = c.H, L = c.L, Cf = c.Cf;
    const int np = lay.np;
    if (static_cast<long long>(np) * lay.row > INT_MAX)
        throw InvalidArgument(str(op) + "chunk of " + std::to_string(np) +
                              " points exceeds the 32-bit workspace index range");
    const int S = c.tun.segments;
    const Tensor ws_dfeat = view(workspace, lay.d_features, N * Cf, "sdf.d_features");
    const Tensor ws_saved =
        view(workspace, lay.saved, static_cast<std::size_t>(np) * lay.row, "sdf.saved");
    const Tensor ws_partial =
        view(workspace, lay.partial, static_cast<std::size_t>(S) * c.nparams, "sdf.partial");
    const Tensor ws_wt = view(workspace, lay.weights_t, lay.wt_elems, "sdf.weights_t");

    const Kernel& k_t = kernel(ctx, c, "sdf_transpose_weights");
    const Kernel& k_pts = kernel(ctx, c, "sdf_backward_points");
    const Kernel& k_dw = kernel(ctx, c, "sdf_weight_grad");
    const Kernel& k_red = kernel(ctx, c, "sdf_reduce_partials");
    const std::size_t wg = local_size(k_pts, c.tun.work_group);
    const std::size_t gwg = local_size(k_dw, c.tun.grad_work_group);
    const std::size_t rwg = local_size(k_red, 64);
    // Work-items of sdf_weight_grad (see the kernel): row blocks of every layer, then the output.
    const std::size_t col_blocks = static_cast<std::size_t>(H / c.vw / c.jv);
    const std::size_t grad_items =
        static_cast<std::size_t>((Cf + c.kb) / c.kb) * col_blocks +
        static_cast<std::size_t>(L - 1) * static_cast<std::size_t>((H + c.kb) / c.kb) * col_blocks +
        static_cast<std::size_t>(H / c.vw + 1);

    ctx.launch(k_t, Range(lay.wt_elems), Range(local_size(k_t, 64)), ws_wt, params);
    const float scale = coord_scale(d), offset = coord_offset(d);
    // Chunks walk the batch's points in order (scene-major), so d_params sums them in a fixed
    // order whatever B is.
    const int total = static_cast<int>(N);
    for (int p0 = 0; p0 < total; p0 += np) {
        const int n = std::min(np, total - p0);
        const std::size_t items = (static_cast<std::size_t>(n) + c.pb - 1) / c.pb;
        ctx.launch(k_pts, Range(items), Range(wg), d_points ? *d_points : d_sdf, ws_dfeat, ws_saved,
                   d_sdf, d_features ? *d_features : d_sdf, points, planes, params, ws_wt, p0, n,
                   np, P, d.plane.resolution, scale, offset, d.beta, d_features ? 1 : 0,
                   d_points ? 1 : 0);
        // One segment: the sums go straight into d_params. Several (GPUs, for parallelism):
        // per-segment sums, then added in segment order.
        const int segs = std::min(S, n);
        const int seg_len = (n + segs - 1) / segs;
        if (segs == 1) {
            ctx.launch(k_dw, Range(grad_items, 1), Range(gwg, 1), d_params, ws_saved, d_sdf, p0, n,
                       np, seg_len, 1);
        } else {
            ctx.launch(k_dw, Range(grad_items, static_cast<std::size_t>(segs)), Range(gwg, 1),
                       ws_partial, ws_saved, d_sdf, p0, n, np, seg_len, 0);
            ctx.launch(k_red, Range(c.nparams), Range(rwg), d_params, ws_partial, segs);
        }
    }
    if (d_planes) {
        const Tensor dfeat = ws_dfeat.prefix({static_cast<std::int64_t>(N), Cf});
        const Tensor ws_tri = view(workspace, lay.triplane, lay.triplane_elems, "sdf.triplane");
        triplane_backward(ctx, d.plane, nullptr, *d_planes, ws_tri, dfeat, points, planes, P);
    }
}

} // namespace gcray::ops
