// bench_sdf: the fused triplane-lookup + MLP SDF decoder: forward and backward points/s and
// GFLOP/s over P = 2^14..2^20, grid mode seconds per G^3 lattice, beside two peers measured in the
// same run: the device copy bandwidth (ops::copy) and the same MLP's matrix products as an
// OpenBLAS sgemm chain on the host (no lookup, no activations: a lower bound for an unfused
// host decoder).
//
// FLOPs counted: the MLP's multiply-adds, 2 (Cf H + (L - 1) H^2 + H) per point forward; the
// backward recomputes the forward and adds the data and weight gradients: 3x that. Lookups,
// activations and the plane scatter are not counted. GB/s uses the triplane model of
// bench_triplane: 12 B point + 48 C B of texels + 4 B sdf per point.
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
    "  --no-blas      skip the OpenBLAS peer\n";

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
    try {
        Context ctx(o.device);
        print_banner(ctx, "SDF decoder (triplane lookup + MLP, fused)");
        const ops::SdfTunables tun = ops::sdf_default_tunables(ctx.device());
        std::printf("# tunables: vector_width %d, points_per_item %d, local_params %d, "
                    "work_group %d, chunk %d, segments %d\n",
                    tun.vector_width, tun.points_per_item, tun.local_params, tun.work_group,
                    tun.chunk, tun.segments);
        std::printf("# GFLOP/s: MLP multiply-adds only (fwd 2(Cf H + (L-1) H^2 + H) per point, "
                    "bwd 3x); GB/s: (12 + 48 C + 4) B per point; copy GB/s = 8 B x n / t\n"
                    "# openblas: the MLP's sgemm chain on the host (%d threads), no lookup or "
                    "activations; 'others': CPU share other processes used during the row\n",
                    openblas_get_num_threads());
        Csv csv(o.csv, "op,C,reduce,H,L,R,size,median_ms,min_ms,points_per_s,GFLOPs,GBps,"
                       "copy_GBps,ratio_to_copy,ratio_to_openblas,others_percent");

        std::vector<int> Ps = {1 << 14, 1 << 16, 1 << 18, 1 << 20};
        if (o.quick)
            Ps = {1 << 14, 1 << 16};
        const int maxP = Ps.back();
        const int R = 64;
        Tensor pts = ctx.tensor({maxP, 3}), sdf = ctx.tensor({maxP}), dsdf = ctx.tensor({maxP});
        Tensor dpts = ctx.tensor({maxP, 3});
        ctx.write(pts, random_floats(3 * static_cast<std::size_t>(maxP), 1, -1.f, 1.f));
        ctx.write(dsdf, random_floats(static_cast<std::size_t>(maxP), 2, -1.f, 1.f));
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
            const std::size_t n_params = ops::sdf_param_count(d);
            const std::size_t n_planes = 3 * static_cast<std::size_t>(R) * R * cfg.C;
            Tensor planes = ctx.tensor({static_cast<std::int64_t>(n_planes)});
            Tensor d_planes = ctx.tensor({static_cast<std::int64_t>(n_planes)});
            Tensor params = ctx.tensor({static_cast<std::int64_t>(n_params)});
            Tensor d_params = ctx.tensor({static_cast<std::int64_t>(n_params)});
            ctx.write(planes, random_floats(n_planes, 3, -1.f, 1.f));
            std::vector<float> prm = random_floats(n_params, 4, -1.f, 1.f);
            for (const auto& l : ops::sdf_param_layout(d))
                for (std::size_t i = l.weight; i < l.bias; ++i)
                    prm[i] *= 1.7f / std::sqrt(static_cast<float>(l.in));
            ctx.write(params, prm);
            ops::fill(ctx, d_planes, 0.f);
            ops::fill(ctx, d_params, 0.f);
            ops::SdfWorkspace ws;
            const double fpp = mlp_flops_per_point(d);
            const double bpp = 16.0 + 48.0 * cfg.C;
            const int Cf = ops::sdf_feature_width(d);

            const Measured mc = measure_device(
                ctx, [&] { ops::copy(ctx, ca, cb); }, o.warmup, o.reps);
            const double copy_gbps =
                8.0 * static_cast<double>(n_copy) / (mc.t.median_ms * 1e-3) * 1e-9;
            std::printf("%-13s n=%ld floats %10.3f ms (min %9.3f) %6.2f GB/s  others %.0f%%\n",
                        "copy", n_copy, mc.t.median_ms, mc.t.min_ms, copy_gbps, mc.others);
            csv.row({"copy", "", "", "", "", "", std::to_string(n_copy), fmt(mc.t.median_ms, 4),
                     fmt(mc.t.min_ms, 4), "", "", fmt(copy_gbps, 3), fmt(copy_gbps, 3), "1", "",
                     fmt(mc.others, 0)});

            for (int P : Ps) {
                const std::string size = "P=" + std::to_string(P);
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
                report({"forward", &d, size, P, fpp, bpp,
                        measure_device(
                            ctx, [&] { ops::sdf_forward(ctx, d, planes, params, pts, P, sdf); },
                            o.warmup, o.reps),
                        copy_gbps, blas_ms},
                       csv);
                report({"backward", &d, size, P, 3 * fpp, bpp,
                        measure_device(
                            ctx,
                            [&] {
                                ops::sdf_backward(ctx, d, planes, params, pts, P, dsdf, nullptr,
                                                  d_params, &dpts, nullptr, ws);
                            },
                            o.warmup, o.reps),
                        copy_gbps, 0},
                       csv);
                report({"backward+dpl", &d, size, P, 3 * fpp, bpp,
                        measure_device(
                            ctx,
                            [&] {
                                ops::sdf_backward(ctx, d, planes, params, pts, P, dsdf, nullptr,
                                                  d_params, &dpts, &d_planes, ws);
                            },
                            o.warmup, o.reps),
                        copy_gbps, 0},
                       csv);
            }

            if (grid && cfg.reduce == ops::TriplaneReduce::sum) {
                std::vector<int> Gs = {64, 128, 256};
                if (o.quick)
                    Gs = {64};
                for (int G : Gs) {
                    const long n = static_cast<long>(G) * G * G;
                    Tensor out = ctx.tensor({n});
                    const int reps = G >= 256 ? std::min(o.reps, 3) : o.reps;
                    const Measured m = measure_device(
                        ctx, [&] { ops::sdf_grid(ctx, d, planes, params, G, out); },
                        std::min(o.warmup, 1), reps);
                    std::printf("# grid G=%d: %.3f s per grid (min %.3f)\n", G,
                                m.t.median_ms * 1e-3, m.t.min_ms * 1e-3);
                    report({"grid", &d, "G=" + std::to_string(G), n, fpp, 0, m, copy_gbps, 0}, csv);
                }
            }
        }
    } catch (const Error& e) {
        std::fprintf(stderr, "bench_sdf: %s\n", e.what());
        return 3;
    }
    return 0;
}
