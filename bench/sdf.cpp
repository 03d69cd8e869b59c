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

#include <algorithm>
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

std::vector<float> uniform(std::size_t n, std::uint32_t seed, float lo, float hi) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(lo, hi);
    std::vector<float> v(n);
    for (float& x : v)
        x = u(rng);
    return v;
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
                    "bwd 3x); GB/s: (12 + 48 C + 4) B per point; copy GB/s = 8 B x n / t\n");
        std::printf("# openblas: the MLP's sgemm chain on the host (%d threads), no lookup or "
                    "activations\n",
                    openblas_get_num_threads());
        Csv csv(o.csv, "op,C,reduce,H,L,R,P_or_G,median_ms,min_ms,points_per_s,GFLOPs,GBps,"
                       "copy_GBps,ratio_to_copy,ratio_to_openblas");

        // The copy peer: 32 M floats each way (256 MB moved), larger than any cache.
        const long n_copy = o.quick ? (1L << 22) : (1L << 25);
        Tensor ca = ctx.tensor({n_copy}), cb = ctx.tensor({n_copy});
        ops::fill(ctx, cb, 1.f);
        const Timing tc = time_device(
            ctx, [&] { ops::copy(ctx, ca, cb); }, o.warmup, o.reps);
        const double copy_gbps = 8.0 * static_cast<double>(n_copy) / (tc.median_ms * 1e-3) * 1e-9;
        std::printf("%-14s n=%ld floats  %9.3f ms (min %8.3f)  %7.2f GB/s\n", "copy", n_copy,
                    tc.median_ms, tc.min_ms, copy_gbps);
        csv.row({"copy", "", "", "", "", "", std::to_string(n_copy), fmt(tc.median_ms, 4),
                 fmt(tc.min_ms, 4), "", "", fmt(copy_gbps, 3), fmt(copy_gbps, 3), "1", ""});

        std::vector<int> Ps = {1 << 14, 1 << 16, 1 << 18, 1 << 20};
        if (o.quick)
            Ps = {1 << 14, 1 << 16};
        const int maxP = Ps.back();
        const int R = 64;
        Tensor pts = ctx.tensor({maxP, 3}), sdf = ctx.tensor({maxP}), dsdf = ctx.tensor({maxP});
        Tensor dpts = ctx.tensor({maxP, 3});
        ctx.write(pts, uniform(3 * static_cast<std::size_t>(maxP), 1, -1.f, 1.f));
        ctx.write(dsdf, uniform(static_cast<std::size_t>(maxP), 2, -1.f, 1.f));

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
            ctx.write(planes, uniform(n_planes, 3, -1.f, 1.f));
            std::vector<float> prm = uniform(n_params, 4, -1.f, 1.f);
            for (const auto& l : ops::sdf_param_layout(d))
                for (std::size_t i = l.weight; i < l.bias; ++i)
                    prm[i] *= 1.7f / std::sqrt(static_cast<float>(l.in));
            ctx.write(params, prm);
            ops::fill(ctx, d_planes, 0.f);
            ops::fill(ctx, d_params, 0.f);
            ops::SdfWorkspace ws;
            const double fpp = mlp_flops_per_point(d);
            const int Cf = ops::sdf_feature_width(d);

            for (int P : Ps) {
                // Host peer: the forward sgemm chain [P, Cf] x [Cf, H] -> [P, H] x [H, H] ... x
                // [H, 1], on buffers allocated once.
                double blas_ms = 0;
                if (blas) {
                    std::vector<float> X = uniform(static_cast<std::size_t>(P) * Cf, 5, -1, 1);
                    std::vector<float> A(static_cast<std::size_t>(P) * 64),
                        B(static_cast<std::size_t>(P) * 64), S(P);
                    const auto layout = ops::sdf_param_layout(d);
                    const Timing tb = time_host(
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
                    blas_ms = tb.median_ms;
                    const double s = tb.median_ms * 1e-3;
                    std::printf("%-14s C=%-3d %-6s H=64 L=%d P=%-8d %9.3f ms (min %8.3f) "
                                "%9.2f Mpts/s %7.1f GFLOP/s\n",
                                "openblas_mlp", cfg.C, reduce_name(d), layers, P, tb.median_ms,
                                tb.min_ms, P / s * 1e-6, fpp * P / s * 1e-9);
                    csv.row({"openblas_mlp_fwd", std::to_string(cfg.C), reduce_name(d), "64",
                             std::to_string(layers), std::to_string(R), std::to_string(P),
                             fmt(tb.median_ms, 4), fmt(tb.min_ms, 4), fmt(P / s, 0),
                             fmt(fpp * P / s * 1e-9, 2), "", fmt(copy_gbps, 3), "", "1"});
                }
                auto run = [&](const char* op, double flops, const std::function<void()>& fn,
                               bool vs_blas) {
                    const Timing t = time_device(ctx, fn, o.warmup, o.reps);
                    const double s = t.median_ms * 1e-3;
                    const double gbps = P * (16.0 + 48.0 * cfg.C) / s * 1e-9;
                    const double ratio_blas = vs_blas && blas_ms > 0 ? blas_ms / t.median_ms : 0;
                    std::printf("%-14s C=%-3d %-6s H=64 L=%d P=%-8d %9.3f ms (min %8.3f) "
                                "%9.2f Mpts/s %7.1f GFLOP/s %7.2f GB/s (x%.2f copy)",
                                op, cfg.C, reduce_name(d), layers, P, t.median_ms, t.min_ms,
                                P / s * 1e-6, flops * P / s * 1e-9, gbps, gbps / copy_gbps);
                    if (ratio_blas > 0)
                        std::printf("  x%.2f openblas", ratio_blas);
                    std::printf("\n");
                    csv.row({op, std::to_string(cfg.C), reduce_name(d), "64",
                             std::to_string(layers), std::to_string(R), std::to_string(P),
                             fmt(t.median_ms, 4), fmt(t.min_ms, 4), fmt(P / s, 0),
                             fmt(flops * P / s * 1e-9, 2), fmt(gbps, 3), fmt(copy_gbps, 3),
                             fmt(gbps / copy_gbps, 3), ratio_blas > 0 ? fmt(ratio_blas, 3) : ""});
                };
                run(
                    "forward", fpp, [&] { ops::sdf_forward(ctx, d, planes, params, pts, P, sdf); },
                    true);
                run(
                    "backward", 3 * fpp,
                    [&] {
                        ops::sdf_backward(ctx, d, planes, params, pts, P, dsdf, nullptr, d_params,
                                          &dpts, nullptr, ws);
                    },
                    false);
                run(
                    "backward+dpl", 3 * fpp,
                    [&] {
                        ops::sdf_backward(ctx, d, planes, params, pts, P, dsdf, nullptr, d_params,
                                          &dpts, &d_planes, ws);
                    },
                    false);
            }

            if (grid && cfg.reduce == ops::TriplaneReduce::sum) {
                std::vector<int> Gs = {64, 128, 256};
                if (o.quick)
                    Gs = {64};
                for (int G : Gs) {
                    const long n = static_cast<long>(G) * G * G;
                    const double nd = static_cast<double>(n);
                    Tensor out = ctx.tensor({n});
                    const int reps = G >= 256 ? std::min(o.reps, 3) : o.reps;
                    const Timing t = time_device(
                        ctx, [&] { ops::sdf_grid(ctx, d, planes, params, G, out); },
                        std::min(o.warmup, 1), reps);
                    const double s = t.median_ms * 1e-3;
                    std::printf("%-14s C=%-3d %-6s H=64 L=%d G=%-8d %9.3f s/grid (min %.3f) "
                                "%9.2f Mpts/s %7.1f GFLOP/s\n",
                                "grid", cfg.C, reduce_name(d), layers, G, s, t.min_ms * 1e-3,
                                nd / s * 1e-6, fpp * nd / s * 1e-9);
                    csv.row({"grid", std::to_string(cfg.C), reduce_name(d), "64",
                             std::to_string(layers), std::to_string(R), std::to_string(G),
                             fmt(t.median_ms, 4), fmt(t.min_ms, 4), fmt(nd / s, 0),
                             fmt(fpp * nd / s * 1e-9, 2), "", fmt(copy_gbps, 3), "", ""});
                }
            }
        }
    } catch (const Error& e) {
        std::fprintf(stderr, "bench_sdf: %s\n", e.what());
        return 3;
    }
    return 0;
}
