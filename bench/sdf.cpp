// bench_sdf: the fused triplane-lookup + MLP SDF decoder: forward and backward points/s and
// GFLOP/s over P = 2^14..2^20, grid mode seconds per G^3 lattice, beside two peers measured in the
// same run: the device copy bandwidth (ops::copy) and the same MLP's matrix products as an
// OpenBLAS sgemm chain on the host (no lookup, no activations: a lower bound for an unfused
// host decoder).
//
// FLOPs counted: the MLP's multiply-adds, 2 (Cf H + (L - 1) H^2 + H) per point forward; the
// backward recomputes the forward and adds the data and weight gradients: 3x that. Lookups,
// activations and the plane scatter are not counted. GB/s uses the triplane model of
// bench_triplane: 12 B point + 48 C B of texels + 4 B sdf per point; the texel gathers mostly hit
// the caches, so each configuration says where its planes live (L2/L3/DRAM, from sysfs) and the
// copy peer (256 MB) is DRAM-bound.
//
// OpenBLAS runs with the device's thread count (POCL_MAX_PTHREAD_COUNT, set through
// openblas_set_num_threads), so the ratio compares like with like.
//
// Every result is checked before it is timed: the forward and the grid on sampled points against
// a double host decoder; the backward with a sparse d_sdf (every 61st point; the others add exact
// zeros) against the host's d_params, d_points and d_planes; batches (B = 8 scenes x 4096 points,
// one decoder) against the same scenes in separate calls. A wrong result stops the program
// (exit 4) instead of being timed.
#include "runtime/ops/sdf.hpp"
#include "bench/support/bench_util.hpp"
#include "runtime/ops/elementwise.hpp"

#include <cblas.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <string>
#include <vector>

using namespace gcray;
using namespace gcray::bench;

namespace {

const char* const kUsage =
    "bench_sdf: fused triplane + MLP SDF decoder vs device copy and OpenBLAS sgemm\n"
    "usage: bench_sdf [--quick] [--csv FILE] [--reps N] [--warmup N] [--device SEL]\n"
    "  --layers N     hidden layers (default 2)\n"
    "  --no-grid      skip the grid mode\n"
    "  --no-blas      skip the OpenBLAS peer\n"
    "  --no-batch     skip the batched cases (B = 8 scenes x 4096 points)\n";

// A wrong result: reported and the program stops, so that it is never timed.
struct WrongResult {
    std::string what;
};

// The decoder in double, for one scene's planes: forward of a point and its backward.
struct HostDecoder {
    const ops::SdfDesc& d;
    const float* planes; // one scene [3, R, R, C]
    const std::vector<float>& params;

    void axis(double a, int* i, double* f, double* du) const {
        const double last = d.plane.resolution - 1;
        const double u = (a / d.plane.bound + 1) / 2 * last;
        const double uc = std::clamp(u, 0.0, last);
        *i = std::min(static_cast<int>(std::floor(uc)), d.plane.resolution - 2);
        *f = uc - *i;
        *du = (u >= 0 && u <= last) ? last / (2 * d.plane.bound) : 0;
    }

    // Returns s; when d_params is non-null accumulates d_params (and d_planes when non-null) for
    // upstream ds and writes d_point.
    double run(const float* pt, double ds, std::vector<double>* d_params,
               std::vector<double>* d_planes, double* d_point) const {
        const int C = d.plane.channels, R = d.plane.resolution, H = d.hidden;
        const bool concat = d.plane.reduce == ops::TriplaneReduce::concat;
        const int Cf = ops::sdf_feature_width(d);
        static const int axes[3][2] = {{0, 1}, {0, 2}, {1, 2}};
        int ia[3], ib[3];
        double fa[3], fb[3], sa[3], sb[3];
        std::size_t o[3];
        const std::size_t RC = static_cast<std::size_t>(R) * C;
        std::vector<double> feat(Cf, 0.0);
        for (int k = 0; k < 3; ++k) {
            axis(pt[axes[k][0]], &ia[k], &fa[k], &sa[k]);
            axis(pt[axes[k][1]], &ib[k], &fb[k], &sb[k]);
            o[k] = ((static_cast<std::size_t>(k) * R + ib[k]) * R + ia[k]) * C;
            for (int c = 0; c < C; ++c)
                feat[(concat ? k * C : 0) + c] += (1 - fa[k]) * (1 - fb[k]) * planes[o[k] + c] +
                                                  fa[k] * (1 - fb[k]) * planes[o[k] + C + c] +
                                                  (1 - fa[k]) * fb[k] * planes[o[k] + RC + c] +
                                                  fa[k] * fb[k] * planes[o[k] + RC + C + c];
        }
        const auto layout = ops::sdf_param_layout(d);
        std::vector<std::vector<double>> acts{feat}, zs;
        for (int l = 0; l < d.layers; ++l) {
            std::vector<double> z(H), a(H);
            for (int j = 0; j < H; ++j) {
                double v = params[layout[l].bias + j];
                for (int k = 0; k < layout[l].in; ++k)
                    v +=
                        acts[l][k] * params[layout[l].weight + static_cast<std::size_t>(k) * H + j];
                z[j] = v;
                a[j] = std::max(v, 0.0) + std::log1p(std::exp(-d.beta * std::fabs(v))) / d.beta;
            }
            zs.push_back(z);
            acts.push_back(a);
        }
        const auto& out = layout[d.layers];
        double s = params[out.bias];
        for (int j = 0; j < H; ++j)
            s += acts[d.layers][j] * params[out.weight + j];
        if (!d_params)
            return s;
        std::vector<double> da(H);
        for (int j = 0; j < H; ++j) {
            (*d_params)[out.weight + j] += acts[d.layers][j] * ds;
            da[j] = params[out.weight + j] * ds;
        }
        (*d_params)[out.bias] += ds;
        for (int l = d.layers - 1; l >= 0; --l) {
            std::vector<double> prev(layout[l].in, 0.0);
            for (int j = 0; j < H; ++j) {
                const double dz = da[j] / (1 + std::exp(-d.beta * zs[l][j]));
                (*d_params)[layout[l].bias + j] += dz;
                for (int k = 0; k < layout[l].in; ++k) {
                    const std::size_t w = layout[l].weight + static_cast<std::size_t>(k) * H + j;
                    (*d_params)[w] += acts[l][k] * dz;
                    prev[k] += params[w] * dz;
                }
            }
            da = prev;
        }
        d_point[0] = d_point[1] = d_point[2] = 0;
        for (int k = 0; k < 3; ++k) {
            const double* g = da.data() + (concat ? k * C : 0);
            const double w[4] = {(1 - fa[k]) * (1 - fb[k]), fa[k] * (1 - fb[k]),
                                 (1 - fa[k]) * fb[k], fa[k] * fb[k]};
            const std::size_t at[4] = {o[k], o[k] + C, o[k] + RC, o[k] + RC + C};
            double ga = 0, gb = 0;
            for (int c = 0; c < C; ++c) {
                const double t00 = planes[at[0] + c], t01 = planes[at[1] + c];
                const double t10 = planes[at[2] + c], t11 = planes[at[3] + c];
                ga += g[c] * ((1 - fb[k]) * (t01 - t00) + fb[k] * (t11 - t10));
                gb += g[c] * ((1 - fa[k]) * (t10 - t00) + fa[k] * (t11 - t01));
                if (d_planes)
                    for (int q = 0; q < 4; ++q)
                        (*d_planes)[at[q] + c] += w[q] * g[c];
            }
            d_point[axes[k][0]] += ga * sa[k];
            d_point[axes[k][1]] += gb * sb[k];
        }
        return s;
    }
};

// max |got - ref| / (1 + max |ref|) over the compared entries.
double normalised_error(const std::vector<double>& got, const std::vector<double>& ref) {
    double err = 0, scale = 0;
    for (std::size_t i = 0; i < got.size(); ++i) {
        err = std::max(err, std::fabs(got[i] - ref[i]));
        scale = std::max(scale, std::fabs(ref[i]));
    }
    return err / (1.0 + scale);
}

void require(double err, double tol, const std::string& what) {
    if (!(err <= tol)) // NaN fails too
        throw WrongResult{what + ": normalised error " + fmt(err, 9) + " > " + fmt(tol, 9)};
}

bool same_bits(const std::vector<float>& a, const std::vector<float>& b) {
    return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

constexpr int kCheckStride = 61; // sampled points of the checks (prime: no alignment with tiles)

// sdf of every kCheckStride-th point against the host.
void check_forward(Context& ctx, const HostDecoder& h, const Tensor& sdf,
                   const std::vector<float>& pts, int P, const std::string& what) {
    const std::vector<float> got = ctx.read<float>(sdf);
    std::vector<double> g, r;
    for (int p = 0; p < P; p += kCheckStride) {
        g.push_back(got[p]);
        r.push_back(h.run(&pts[3 * static_cast<std::size_t>(p)], 0, nullptr, nullptr, nullptr));
    }
    require(normalised_error(g, r), 2e-5, what);
}

// The backward for the sparse d_sdf (nonzero at every kCheckStride-th point), from zeroed
// d_params (and d_planes when given), against the host.
void check_backward(Context& ctx, const HostDecoder& h, const std::vector<float>& pts,
                    const std::vector<float>& sparse_dsdf, int P, const Tensor& d_params,
                    const Tensor& d_points, const Tensor* d_planes, const std::string& what) {
    std::vector<double> rp(h.params.size(), 0.0), rpl, gx, rx;
    if (d_planes)
        rpl.assign(ops::triplane_plane_elements(h.d.plane), 0.0);
    const std::vector<float> got_x = ctx.read<float>(d_points);
    for (int p = 0; p < P; p += kCheckStride) {
        double dp[3];
        h.run(&pts[3 * static_cast<std::size_t>(p)], sparse_dsdf[p], &rp, d_planes ? &rpl : nullptr,
              dp);
        for (int a = 0; a < 3; ++a) {
            gx.push_back(got_x[3 * static_cast<std::size_t>(p) + a]);
            rx.push_back(dp[a]);
        }
    }
    const std::vector<float> got_p = ctx.read<float>(d_params);
    require(normalised_error({got_p.begin(), got_p.end()}, rp), 2e-5, what + " d_params");
    require(normalised_error(gx, rx), 2e-5, what + " d_points");
    if (d_planes) {
        const std::vector<float> got_pl = ctx.read<float>(*d_planes);
        require(
            normalised_error(
                {got_pl.begin(), got_pl.begin() + static_cast<std::ptrdiff_t>(rpl.size())}, rpl),
            2e-5, what + " d_planes");
    }
}

// time_device / time_host plus the share of the machine that others used meanwhile.
struct Measured {
    Timing t;
    double others = 0;
};
Measured measure_device(Context& ctx, const std::function<void()>& fn, int warmup, int reps) {
    const CpuSnapshot a = cpu_snapshot();
    Measured m{time_device(ctx, fn, warmup, reps), 0};
    m.others = others_percent(a, cpu_snapshot());
    return m;
}
Measured measure_host(const std::function<void()>& fn, int warmup, int reps) {
    const CpuSnapshot a = cpu_snapshot();
    Measured m{time_host(fn, warmup, reps), 0};
    m.others = others_percent(a, cpu_snapshot());
    return m;
}

double mlp_flops_per_point(const ops::SdfDesc& d) {
    const double H = d.hidden, Cf = ops::sdf_feature_width(d);
    return 2.0 * (Cf * H + (d.layers - 1) * H * H + H);
}

const char* reduce_name(const ops::SdfDesc& d) {
    return d.plane.reduce == ops::TriplaneReduce::concat ? "concat" : "sum";
}

std::string arg_value(const BenchOptions& o, const std::string& name, const std::string& dflt) {
    for (std::size_t i = 0; i + 1 < o.rest.size(); ++i)
        if (o.rest[i] == name)
            return o.rest[i + 1];
    return dflt;
}

bool has_flag(const BenchOptions& o, const char* name) {
    return std::find(o.rest.begin(), o.rest.end(), name) != o.rest.end();
}

// One printed and CSV row.
struct Row {
    std::string op;
    const ops::SdfDesc* d;
    std::string size; // "P=..." or "G=..."
    long points;      // per call
    double flops_per_point, bytes_per_point;
    Measured m;
    double copy_gbps, blas_ms; // peers (blas_ms 0: no ratio)
};

void report(const Row& r, Csv& csv) {
    const double s = r.m.t.median_ms * 1e-3, pts = static_cast<double>(r.points);
    const double gflops = r.flops_per_point * pts / s * 1e-9;
    const double gbps = r.bytes_per_point * pts / s * 1e-9;
    std::printf("%-13s C=%-2d %-6s L=%d %-9s %10.3f ms (min %9.3f) %8.2f Mpt/s %6.1f GFLOP/s",
                r.op.c_str(), r.d->plane.channels, reduce_name(*r.d), r.d->layers, r.size.c_str(),
                r.m.t.median_ms, r.m.t.min_ms, pts / s * 1e-6, gflops);
    if (r.bytes_per_point > 0)
        std::printf(" %6.2f GB/s (x%.2f copy)", gbps, gbps / r.copy_gbps);
    if (r.blas_ms > 0)
        std::printf(" x%.2f openblas", r.blas_ms / r.m.t.median_ms);
    std::printf("  others %.0f%%\n", r.m.others);
    csv.row({r.op, std::to_string(r.d->plane.channels), reduce_name(*r.d),
             std::to_string(r.d->hidden), std::to_string(r.d->layers),
             std::to_string(r.d->plane.resolution), r.size, fmt(r.m.t.median_ms, 4),
             fmt(r.m.t.min_ms, 4), fmt(pts / s, 0), fmt(gflops, 2),
             r.bytes_per_point > 0 ? fmt(gbps, 3) : "", fmt(r.copy_gbps, 3),
             r.bytes_per_point > 0 ? fmt(gbps / r.copy_gbps, 3) : "",
             r.blas_ms > 0 ? fmt(r.blas_ms / r.m.t.median_ms, 3) : "", fmt(r.m.others, 0)});
}

} // namespace

int main(int argc, char** argv) {
    const BenchOptions o = parse_options(argc, argv, kUsage);
    const int layers = std::atoi(arg_value(o, "--layers", "2").c_str());
    const bool grid = !has_flag(o, "--no-grid"), blas = !has_flag(o, "--no-blas");
    const bool batch = !has_flag(o, "--no-batch");
    try {
        Context ctx(o.device);
        print_banner(ctx, "SDF decoder (triplane lookup + MLP, fused)");
        const int threads = device_threads();
        openblas_set_num_threads(threads);
        const CacheSizes caches = cache_sizes();
        const ops::SdfTunables tun = ops::sdf_default_tunables(ctx.device());
        std::printf("# threads: device %d (POCL_MAX_PTHREAD_COUNT, else the hardware's), "
                    "OpenBLAS %d (set to match)\n# caches: %s\n",
                    threads, openblas_get_num_threads(), cache_summary(caches).c_str());
        std::printf("# tunables: vector_width %d, points_per_item %d, local_params %d, "
                    "work_group %d, chunk %d, segments %d\n",
                    tun.vector_width, tun.points_per_item, tun.local_params, tun.work_group,
                    tun.chunk, tun.segments);
        std::printf("# GFLOP/s: MLP multiply-adds only (fwd 2(Cf H + (L-1) H^2 + H) per point, "
                    "bwd 3x); GB/s: (12 + 48 C + 4) B per point; copy GB/s = 8 B x n / t\n"
                    "# openblas: the MLP's sgemm chain on the host, no lookup or activations; "
                    "'others': CPU share other processes used during the row\n"
                    "# every result is checked against a double host decoder (batches: against "
                    "the unbatched calls) before it is timed\n");
        Csv csv(o.csv, "op,C,reduce,H,L,R,size,median_ms,min_ms,points_per_s,GFLOPs,GBps,"
                       "copy_GBps,ratio_to_copy,ratio_to_openblas,others_percent");

        std::vector<int> Ps = {1 << 14, 1 << 16, 1 << 18, 1 << 20};
        if (o.quick)
            Ps = {1 << 14, 1 << 16};
        const int maxP = Ps.back();
        const int kB = 8, kBP = 4096; // the batched case: a training batch of scenes
        const int maxN = std::max(maxP, kB * kBP);
        const int R = 64;
        Tensor pts = ctx.tensor({maxN, 3}), sdf = ctx.tensor({maxN}), dsdf = ctx.tensor({maxN});
        Tensor dpts = ctx.tensor({maxN, 3}), sparse = ctx.tensor({maxN});
        const std::vector<float> pts_host =
            random_floats(3 * static_cast<std::size_t>(maxN), 1, -1.f, 1.f);
        ctx.write(pts, pts_host);
        ctx.write(dsdf, random_floats(static_cast<std::size_t>(maxN), 2, -1.f, 1.f));
        // The checks' d_sdf: nonzero at every kCheckStride-th point, so the host needs only those.
        std::vector<float> sparse_host(static_cast<std::size_t>(maxN), 0.f);
        for (int p = 0; p < maxN; p += kCheckStride)
            sparse_host[p] = std::sin(0.37f * static_cast<float>(p)) + 1.25f;
        ctx.write(sparse, sparse_host);
        // The copy peer: 32 M floats each way (256 MB moved), larger than any cache; measured
        // again before each configuration so that the ratios compare like with like.
        const long n_copy = o.quick ? (1L << 22) : (1L << 25);
        Tensor ca = ctx.tensor({n_copy}), cb = ctx.tensor({n_copy});
        ops::fill(ctx, cb, 1.f);

        struct Config {
            int C;
            ops::TriplaneReduce reduce;
        };
        for (const Config& cfg :
             {Config{16, ops::TriplaneReduce::sum}, Config{32, ops::TriplaneReduce::sum},
              Config{32, ops::TriplaneReduce::concat}}) {
            ops::SdfDesc d;
            d.plane.channels = cfg.C;
            d.plane.resolution = R;
            d.plane.reduce = cfg.reduce;
            d.hidden = 64;
            d.layers = layers;
            ops::SdfDesc db = d;
            db.plane.batch = kB;
            const std::size_t n_params = ops::sdf_param_count(d);
            const std::size_t n_planes = ops::triplane_plane_elements(d.plane);
            // kB scenes' planes; the unbatched rows use scene 0 (a view).
            Tensor planes = ctx.tensor({kB, static_cast<std::int64_t>(n_planes)});
            Tensor d_planes = ctx.tensor({kB, static_cast<std::int64_t>(n_planes)});
            const Tensor planes1 = planes.rows(0, 1), d_planes1 = d_planes.rows(0, 1);
            Tensor params = ctx.tensor({static_cast<std::int64_t>(n_params)});
            Tensor d_params = ctx.tensor({static_cast<std::int64_t>(n_params)});
            const std::vector<float> planes_host = random_floats(kB * n_planes, 3, -1.f, 1.f);
            ctx.write(planes, planes_host);
            std::vector<float> prm = random_floats(n_params, 4, -1.f, 1.f);
            for (const auto& l : ops::sdf_param_layout(d))
                for (std::size_t i = l.weight; i < l.bias; ++i)
                    prm[i] *= 1.7f / std::sqrt(static_cast<float>(l.in));
            ctx.write(params, prm);
            ops::fill(ctx, d_planes, 0.f);
            ops::fill(ctx, d_params, 0.f);
            Tensor ws = ctx.tensor({static_cast<std::int64_t>(
                std::max(ops::sdf_backward_workspace_elements(ctx.device(), d, maxP),
                         ops::sdf_backward_workspace_elements(ctx.device(), db, kBP)))});
            const double fpp = mlp_flops_per_point(d);
            const double bpp = 16.0 + 48.0 * cfg.C;
            const int Cf = ops::sdf_feature_width(d);
            const HostDecoder host{d, planes_host.data(), prm};
            const std::string cfg_name = "C=" + std::to_string(cfg.C) + " " + reduce_name(d);

            const Measured mc = measure_device(
                ctx, [&] { ops::copy(ctx, ca, cb); }, o.warmup, o.reps);
            const double copy_gbps =
                8.0 * static_cast<double>(n_copy) / (mc.t.median_ms * 1e-3) * 1e-9;
            std::printf("%-13s n=%ld floats (%s) %10.3f ms (min %9.3f) %6.2f GB/s  others %.0f%%\n",
                        "copy", n_copy, residency(8.0 * static_cast<double>(n_copy), caches),
                        mc.t.median_ms, mc.t.min_ms, copy_gbps, mc.others);
            std::printf("# %s: planes %.2f MB per scene (%s-resident), params %.1f KB\n",
                        cfg_name.c_str(), 4e-6 * static_cast<double>(n_planes),
                        residency(4.0 * static_cast<double>(n_planes), caches),
                        4e-3 * static_cast<double>(n_params));
            csv.row({"copy", "", "", "", "", "", std::to_string(n_copy), fmt(mc.t.median_ms, 4),
                     fmt(mc.t.min_ms, 4), "", "", fmt(copy_gbps, 3), fmt(copy_gbps, 3), "1", "",
                     fmt(mc.others, 0)});

            for (int P : Ps) {
                const std::string size = "P=" + std::to_string(P);
                const std::string at = " " + cfg_name + " " + size;
                // Host peer: the forward sgemm chain [P, Cf] x [Cf, H] -> [P, H] x [H, H] ...
                // x [H, 1], on buffers allocated once.
                double blas_ms = 0;
                if (blas) {
                    const std::vector<float> X =
                        random_floats(static_cast<std::size_t>(P) * Cf, 5, -1.f, 1.f);
                    std::vector<float> A(static_cast<std::size_t>(P) * d.hidden),
                        B(static_cast<std::size_t>(P) * d.hidden), S(P);
                    const auto layout = ops::sdf_param_layout(d);
                    const Measured mb = measure_host(
                        [&] {
                            const float* in = X.data();
                            for (int l = 0; l <= layers; ++l) {
                                float* out = l == layers ? S.data() : (l % 2 ? B.data() : A.data());
                                cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, P,
                                            layout[l].out, layout[l].in, 1.f, in, layout[l].in,
                                            prm.data() + layout[l].weight, layout[l].out, 0.f, out,
                                            layout[l].out);
                                in = out;
                            }
                        },
                        o.warmup, o.reps);
                    blas_ms = mb.t.median_ms;
                    report({"openblas_mlp", &d, size, P, fpp, 0, mb, copy_gbps, 0}, csv);
                }
                auto fwd = [&] { ops::sdf_forward(ctx, d, sdf, nullptr, pts, planes1, params, P); };
                fwd();
                check_forward(ctx, host, sdf, pts_host, P, "forward" + at);
                report({"forward", &d, size, P, fpp, bpp,
                        measure_device(ctx, fwd, o.warmup, o.reps), copy_gbps, blas_ms},
                       csv);
                for (const bool with_planes : {false, true}) {
                    auto bwd = [&](const Tensor& ds) {
                        ops::sdf_backward(ctx, d, &dpts, with_planes ? &d_planes1 : nullptr,
                                          d_params, ws, ds, nullptr, pts, planes1, params, P);
                    };
                    ops::fill(ctx, d_params, 0.f);
                    ops::fill(ctx, d_planes1, 0.f);
                    bwd(sparse);
                    check_backward(ctx, host, pts_host, sparse_host, P, d_params, dpts,
                                   with_planes ? &d_planes1 : nullptr,
                                   (with_planes ? "backward+dpl" : "backward") + at);
                    report({with_planes ? "backward+dpl" : "backward", &d, size, P, 3 * fpp, bpp,
                            measure_device(
                                ctx, [&] { bwd(dsdf); }, o.warmup, o.reps),
                            copy_gbps, 0},
                           csv);
                }
            }

            if (batch) {
                // kB scenes x kBP points sharing the decoder, in one call and in kB calls on views
                // of the same buffers. Checked: sdf and d_points bit for bit against the separate
                // calls, d_params and d_planes to rounding (the sums group differently), and
                // scene 0 against the host.
                const int P = kBP;
                const std::string size = "B=" + std::to_string(kB) + "xP=" + std::to_string(P);
                const std::string at = " " + cfg_name + " " + size;
                auto fwd_one = [&](int b) {
                    ops::sdf_forward(ctx, d, sdf.rows(b * P, P), nullptr, pts.rows(b * P, P),
                                     planes.rows(b, 1), params, P);
                };
                auto fwd_all = [&] {
                    ops::sdf_forward(ctx, db, sdf, nullptr, pts, planes, params, P);
                };
                for (int b = 0; b < kB; ++b)
                    fwd_one(b);
                const std::vector<float> s_sep = ctx.read<float>(sdf);
                fwd_all();
                if (!same_bits(s_sep, ctx.read<float>(sdf)))
                    throw WrongResult{"batched forward differs from separate calls" + at};
                check_forward(ctx, host, sdf, pts_host, P, "batched forward" + at);
                const Measured sep_f = measure_device(
                    ctx,
                    [&] {
                        for (int b = 0; b < kB; ++b)
                            fwd_one(b);
                    },
                    o.warmup, o.reps);
                report({"forward/separate", &d, size, kB * P, fpp, bpp, sep_f, copy_gbps, 0}, csv);
                const Measured all_f = measure_device(ctx, fwd_all, o.warmup, o.reps);
                report({"forward/batched", &d, size, kB * P, fpp, bpp, all_f, copy_gbps, 0}, csv);
                std::printf("# forward: batched x%.2f vs %d separate calls\n",
                            sep_f.t.median_ms / all_f.t.median_ms, kB);
                for (const bool with_planes : {false, true}) {
                    auto bwd_one = [&](int b, const Tensor& ds) {
                        const Tensor dx = dpts.rows(b * P, P), dpl = d_planes.rows(b, 1);
                        ops::sdf_backward(ctx, d, &dx, with_planes ? &dpl : nullptr, d_params, ws,
                                          ds.rows(b * P, P), nullptr, pts.rows(b * P, P),
                                          planes.rows(b, 1), params, P);
                    };
                    auto bwd_all = [&](const Tensor& ds) {
                        ops::sdf_backward(ctx, db, &dpts, with_planes ? &d_planes : nullptr,
                                          d_params, ws, ds, nullptr, pts, planes, params, P);
                    };
                    ops::fill(ctx, d_params, 0.f);
                    ops::fill(ctx, d_planes, 0.f);
                    for (int b = 0; b < kB; ++b)
                        bwd_one(b, dsdf);
                    const auto p_sep = ctx.read<float>(d_params), x_sep = ctx.read<float>(dpts);
                    const auto pl_sep = ctx.read<float>(d_planes);
                    ops::fill(ctx, d_params, 0.f);
                    ops::fill(ctx, d_planes, 0.f);
                    bwd_all(dsdf);
                    const auto p_all = ctx.read<float>(d_params),
                               pl_all = ctx.read<float>(d_planes);
                    if (!same_bits(x_sep, ctx.read<float>(dpts)))
                        throw WrongResult{"batched d_points differ from separate calls" + at};
                    require(normalised_error({p_all.begin(), p_all.end()},
                                             {p_sep.begin(), p_sep.end()}),
                            1e-5, "batched d_params vs separate calls" + at);
                    require(normalised_error({pl_all.begin(), pl_all.end()},
                                             {pl_sep.begin(), pl_sep.end()}),
                            1e-5, "batched d_planes vs separate calls" + at);
                    // Scene 0 against the host (sparse d_sdf, zeroed gradients).
                    ops::fill(ctx, d_params, 0.f);
                    ops::fill(ctx, d_planes, 0.f);
                    std::vector<float> sparse0(sparse_host.begin(), sparse_host.begin() + P);
                    sparse0.resize(static_cast<std::size_t>(kB) * P, 0.f);
                    Tensor ts = ctx.tensor({kB * P});
                    ctx.write(ts, sparse0);
                    bwd_all(ts);
                    check_backward(ctx, host, pts_host, sparse_host, P, d_params, dpts,
                                   with_planes ? &d_planes1 : nullptr, "batched backward" + at);
                    const char* name = with_planes ? "backward+dpl" : "backward";
                    const Measured sep_b = measure_device(
                        ctx,
                        [&] {
                            for (int b = 0; b < kB; ++b)
                                bwd_one(b, dsdf);
                        },
                        o.warmup, o.reps);
                    report({std::string(name) + "/separate", &d, size, kB * P, 3 * fpp, bpp, sep_b,
                            copy_gbps, 0},
                           csv);
                    const Measured all_b = measure_device(
                        ctx, [&] { bwd_all(dsdf); }, o.warmup, o.reps);
                    report({std::string(name) + "/batched", &d, size, kB * P, 3 * fpp, bpp, all_b,
                            copy_gbps, 0},
                           csv);
                    std::printf("# %s: batched x%.2f vs %d separate calls\n", name,
                                sep_b.t.median_ms / all_b.t.median_ms, kB);
                }
            }

            if (grid && cfg.reduce == ops::TriplaneReduce::sum) {
                std::vector<int> Gs = {64, 128, 256};
                if (o.quick)
                    Gs = {64};
                for (int G : Gs) {
                    const long n = static_cast<long>(G) * G * G;
                    Tensor out = ctx.tensor({n});
                    ops::sdf_grid(ctx, d, out, planes1, params, G);
                    {
                        // Sampled lattice points against the host, coordinates rounded as the
                        // kernel rounds them (one fma from -B in float).
                        const std::vector<float> got = ctx.read<float>(out);
                        const float Bd = d.plane.bound, step = 2.f * Bd / static_cast<float>(G - 1);
                        std::vector<double> g, r;
                        for (long i = 0; i < n; i += 997) {
                            const float pt[3] = {
                                std::fma(static_cast<float>(i % G), step, -Bd),
                                std::fma(static_cast<float>((i / G) % G), step, -Bd),
                                std::fma(static_cast<float>(i / (static_cast<long>(G) * G)), step,
                                         -Bd)};
                            g.push_back(got[static_cast<std::size_t>(i)]);
                            r.push_back(host.run(pt, 0, nullptr, nullptr, nullptr));
                        }
                        require(normalised_error(g, r), 2e-5,
                                "grid " + cfg_name + " G=" + std::to_string(G));
                    }
                    const int reps = G >= 256 ? std::min(o.reps, 3) : o.reps;
                    const Measured m = measure_device(
                        ctx, [&] { ops::sdf_grid(ctx, d, out, planes1, params, G); },
                        std::min(o.warmup, 1), reps);
                    std::printf("# grid G=%d: %.3f s per grid (min %.3f)\n", G,
                                m.t.median_ms * 1e-3, m.t.min_ms * 1e-3);
                    report({"grid", &d, "G=" + std::to_string(G), n, fpp, 0, m, copy_gbps, 0}, csv);
                }
            }
        }
    } catch (const WrongResult& w) {
        std::fprintf(stderr, "bench_sdf: wrong result, not timed: %s\n", w.what.c_str());
        return 4;
    } catch (const Error& e) {
        std::fprintf(stderr, "bench_sdf: %s\n", e.what());
        return 3;
    }
    return 0;
}
