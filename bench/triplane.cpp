// bench_triplane: triplane lookup forward and backward, points/s and effective GB/s, beside the
// device copy bandwidth (ops::copy) measured in the same run on a buffer of comparable size.
//
// Effective bytes of one lookup: 12 B of point in, 3 planes x 4 texels x C x 4 B gathered, and the
// features out (C or 3C floats). The backward is counted with the same model (d_features in
// instead of features out, the 12 texel rows scattered), so forward and backward GB/s compare.
#include "runtime/ops/triplane.hpp"
#include "bench/support/bench_util.hpp"
#include "runtime/ops/elementwise.hpp"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

using namespace gcray;
using namespace gcray::bench;

namespace {

const char* const kUsage =
    "bench_triplane: triplane lookup forward/backward vs device copy bandwidth\n"
    "usage: bench_triplane [--quick] [--csv FILE] [--reps N] [--warmup N] [--device SEL]\n"
    "  --sum-only    skip the concat forward\n"
    "  --only-c N    only C = N (16 or 32); --only-r N: only R = N (32 or 64)\n";

struct Row {
    std::string op;
    int C, R, P;
    Timing t;
    double bytes;
    double copy_gbps;
};

void report(const Row& r, Csv& csv) {
    const double s = r.t.median_ms * 1e-3;
    const double gbps = r.bytes / s * 1e-9;
    std::printf("%-22s C=%-3d R=%-3d P=%-8d %9.3f ms (min %8.3f)  %8.2f Mpts/s  %7.2f GB/s  "
                "copy %6.2f GB/s  ratio %5.2f\n",
                r.op.c_str(), r.C, r.R, r.P, r.t.median_ms, r.t.min_ms, r.P / s * 1e-6, gbps,
                r.copy_gbps, gbps / r.copy_gbps);
    if (csv.enabled())
        csv.row({r.op, std::to_string(r.C), std::to_string(r.R), std::to_string(r.P),
                 fmt(r.t.median_ms, 4), fmt(r.t.min_ms, 4), fmt(r.P / s, 0), fmt(gbps, 3),
                 fmt(r.copy_gbps, 3), fmt(gbps / r.copy_gbps, 3)});
}

} // namespace

int main(int argc, char** argv) {
    BenchOptions o = parse_options(argc, argv, kUsage);
    const bool sum_only = std::find(o.rest.begin(), o.rest.end(), "--sum-only") != o.rest.end();
    int only_c = 0, only_r = 0;
    for (std::size_t i = 0; i + 1 < o.rest.size(); ++i) {
        if (o.rest[i] == "--only-c")
            only_c = std::atoi(o.rest[i + 1].c_str());
        if (o.rest[i] == "--only-r")
            only_r = std::atoi(o.rest[i + 1].c_str());
    }
    try {
        Context ctx(o.device);
        print_banner(ctx, "triplane lookup vs device copy");
        std::printf("# bytes per lookup: 12 + 48*C + 4*W (W = C sum, 3C concat); "
                    "backward counted alike; copy GB/s = 2 x 4 B x n / t\n");
        Csv csv(o.csv, "op,C,R,P,median_ms,min_ms,points_per_s,GBps,copy_GBps,ratio_to_copy");
        std::vector<int> Ps = {1 << 14, 1 << 16, 1 << 18, 1 << 20};
        if (o.quick)
            Ps = {1 << 14, 1 << 18};
        const int maxP = Ps.back();
        const auto pts_host = random_floats(3 * static_cast<std::size_t>(maxP), 1, -1.f, 1.f);
        Tensor pts = ctx.tensor({maxP, 3});
        ctx.write(pts, pts_host);
        for (int C : {16, 32}) {
            if (only_c && C != only_c)
                continue;
            const auto df_host =
                random_floats(static_cast<std::size_t>(maxP) * 3 * C, 2, -1.f, 1.f);
            Tensor feats = ctx.tensor({maxP, 3 * C}), df = ctx.tensor({maxP, 3 * C});
            ctx.write(df, df_host);
            Tensor d_pts = ctx.tensor({maxP, 3});
            for (int R : {32, 64}) {
                if (only_r && R != only_r)
                    continue;
                ops::TriplaneDesc d;
                d.channels = C;
                d.resolution = R;
                const std::size_t n_planes = 3 * static_cast<std::size_t>(R) * R * C;
                Tensor planes = ctx.tensor({3, R, R, C}), d_planes = ctx.tensor({3, R, R, C});
                ctx.write(planes, random_floats(n_planes, 3, -1.f, 1.f));
                ops::fill(ctx, d_planes, 0.f);
                ops::TriplaneWorkspace ws;
                for (int P : Ps) {
                    const double per_point = 12.0 + 48.0 * C;
                    const double bytes_sum = P * (per_point + 4.0 * C);
                    // Copy a buffer that moves about as many bytes as the lookup (capped).
                    const long n_copy = std::min<long>(static_cast<long>(bytes_sum / 8), 1L << 25);
                    Tensor a = ctx.tensor({n_copy}), b = ctx.tensor({n_copy});
                    ops::fill(ctx, b, 1.f);
                    const Timing tc = time_device(
                        ctx, [&] { ops::copy(ctx, a, b); }, o.warmup, o.reps);
                    const double copy_gbps =
                        8.0 * static_cast<double>(n_copy) / (tc.median_ms * 1e-3) * 1e-9;
                    std::printf("%-22s C=%-3d R=%-3d P=%-8d %9.3f ms  n=%ld floats  %7.2f GB/s\n",
                                "copy", C, R, P, tc.median_ms, n_copy, copy_gbps);
                    if (csv.enabled())
                        csv.row({"copy", std::to_string(C), std::to_string(R), std::to_string(P),
                                 fmt(tc.median_ms, 4), fmt(tc.min_ms, 4), "", fmt(copy_gbps, 3),
                                 fmt(copy_gbps, 3), "1"});

                    d.reduce = ops::TriplaneReduce::sum;
                    auto run = [&](const char* op, double bytes, const std::function<void()>& fn) {
                        report(
                            {op, C, R, P, time_device(ctx, fn, o.warmup, o.reps), bytes, copy_gbps},
                            csv);
                    };
                    run("forward_sum", bytes_sum,
                        [&] { ops::triplane_forward(ctx, d, planes, pts, P, feats); });
                    if (!sum_only) {
                        ops::TriplaneDesc dc = d;
                        dc.reduce = ops::TriplaneReduce::concat;
                        run("forward_concat", P * (per_point + 12.0 * C),
                            [&] { ops::triplane_forward(ctx, dc, planes, pts, P, feats); });
                    }
                    run("backward_stream", bytes_sum, [&] {
                        ops::triplane_backward(ctx, d, planes, pts, P, df, d_planes, nullptr, ws,
                                               ops::TriplaneScheme::stream);
                    });
                    run("backward_sort", bytes_sum, [&] {
                        ops::triplane_backward(ctx, d, planes, pts, P, df, d_planes, nullptr, ws,
                                               ops::TriplaneScheme::sort);
                    });
                    // d_points re-gathers the 12 texel rows: the same bytes again.
                    run("backward_default+dpts", 2 * bytes_sum, [&] {
                        ops::triplane_backward(ctx, d, planes, pts, P, df, d_planes, &d_pts, ws);
                    });
                }
            }
        }
    } catch (const Error& e) {
        std::fprintf(stderr, "bench_triplane: %s\n", e.what());
        return 3;
    }
    return 0;
}
