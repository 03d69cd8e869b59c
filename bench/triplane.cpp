// bench_triplane: triplane lookup forward and backward, points/s and effective GB/s, beside the
// device copy bandwidth (ops::copy) measured in the same run on a buffer of comparable size, and
// batches of scenes in one call beside the same scenes in separate calls.
//
// Effective bytes of one lookup: 12 B of point in, 3 planes x 4 texels x C x 4 B gathered, and the
// features out (C or 3C floats). The backward is counted with the same model (d_features in
// instead of features out, the 12 texel rows scattered), so forward and backward GB/s compare.
// The texel gathers mostly hit the caches (the planes are 0.2-1.5 MB per scene), so the GB/s can
// exceed the copy's DRAM bandwidth: each row says where the planes live ("planes L3") and where
// the streamed data of one call (points, features) live.
//
// Every result is checked before it is timed (forward and d_points on sampled points against a
// double host reference, d_planes in full against the host adjoint; batches against the
// unbatched calls), and a wrong result stops the program (exit 4) instead of being timed.
#include "runtime/ops/triplane.hpp"
#include "bench/support/bench_util.hpp"
#include "runtime/ops/elementwise.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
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
    "  --only-c N    only C = N (16 or 32); --only-r N: only R = N (32 or 64)\n"
    "  --no-batch    skip the batched cases (B = 8 scenes x 4096 points)\n"
    "  'others': share of the machine's CPUs that other processes used while the row was timed\n";

// A wrong result: reported and the program stops, so that it is never timed.
struct WrongResult {
    std::string what;
};

// ---- Host reference (double) ----

constexpr int kPlaneAxes[3][2] = {{0, 1}, {0, 2}, {1, 2}}; // (a, b) of xy, xz, yz

struct Axis {
    int i0;
    double f, du;
};

Axis axis(double a, const ops::TriplaneDesc& d) {
    const double hi = d.resolution - 1;
    const double u_raw = (a / d.bound + 1.0) / 2.0 * hi;
    const double u = std::clamp(u_raw, 0.0, hi);
    const int i0 = std::min(static_cast<int>(std::floor(u)), d.resolution - 2);
    return {i0, u - i0, (u_raw >= 0.0 && u_raw <= hi) ? hi / (2.0 * d.bound) : 0.0};
}

// Features (W wide) and, when dpt is non-null, the point gradient for upstream df, of one point.
void host_point(const ops::TriplaneDesc& d, const float* planes, const float* pt, const float* df,
                double* feat, double* dpt) {
    const int R = d.resolution, C = d.channels;
    const bool concat = d.reduce == ops::TriplaneReduce::concat;
    const int W = concat ? 3 * C : C;
    for (int c = 0; c < W; ++c)
        feat[c] = 0;
    if (dpt)
        dpt[0] = dpt[1] = dpt[2] = 0;
    for (int k = 0; k < 3; ++k) {
        const Axis A = axis(pt[kPlaneAxes[k][0]], d), B = axis(pt[kPlaneAxes[k][1]], d);
        const std::size_t o = ((static_cast<std::size_t>(k) * R + B.i0) * R + A.i0) * C;
        const std::size_t RC = static_cast<std::size_t>(R) * C;
        double ga = 0, gb = 0;
        for (int c = 0; c < C; ++c) {
            const double t00 = planes[o + c], t01 = planes[o + C + c];
            const double t10 = planes[o + RC + c], t11 = planes[o + RC + C + c];
            feat[(concat ? k * C : 0) + c] += (1 - A.f) * (1 - B.f) * t00 + A.f * (1 - B.f) * t01 +
                                              (1 - A.f) * B.f * t10 + A.f * B.f * t11;
            if (dpt) {
                const double g = df[(concat ? k * C : 0) + c];
                ga += g * ((1 - B.f) * (t01 - t00) + B.f * (t11 - t10));
                gb += g * ((1 - A.f) * (t10 - t00) + A.f * (t11 - t01));
            }
        }
        if (dpt) {
            dpt[kPlaneAxes[k][0]] += ga * A.du;
            dpt[kPlaneAxes[k][1]] += gb * B.du;
        }
    }
}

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

// Forward features of every `stride`-th point against the host.
void check_forward(Context& ctx, const ops::TriplaneDesc& d, const Tensor& feats,
                   const std::vector<float>& planes, const std::vector<float>& pts, int P,
                   const std::string& what) {
    const int W = ops::triplane_feature_width(d);
    const std::vector<float> got = ctx.read<float>(feats);
    std::vector<double> g, r, f(W);
    const int stride = std::max(1, P / 4096);
    for (int p = 0; p < P; p += stride) {
        host_point(d, planes.data(), &pts[3 * static_cast<std::size_t>(p)], nullptr, f.data(),
                   nullptr);
        for (int c = 0; c < W; ++c) {
            g.push_back(got[static_cast<std::size_t>(p) * W + c]);
            r.push_back(f[c]);
        }
    }
    require(normalised_error(g, r), 1e-5, what);
}

// d_planes (from zero) against the full host adjoint; d_points of sampled points when given.
void check_backward(Context& ctx, const ops::TriplaneDesc& d, const Tensor& d_planes,
                    const Tensor* d_points, const std::vector<float>& planes,
                    const std::vector<float>& pts, const std::vector<float>& df, int P,
                    const std::string& what) {
    const int R = d.resolution, C = d.channels, W = ops::triplane_feature_width(d);
    const bool concat = d.reduce == ops::TriplaneReduce::concat;
    std::vector<double> ref(ops::triplane_plane_elements(d), 0.0);
    for (int p = 0; p < P; ++p) {
        const float* pt = &pts[3 * static_cast<std::size_t>(p)];
        const float* g = &df[static_cast<std::size_t>(p) * W];
        for (int k = 0; k < 3; ++k) {
            const Axis A = axis(pt[kPlaneAxes[k][0]], d), B = axis(pt[kPlaneAxes[k][1]], d);
            const std::size_t o = ((static_cast<std::size_t>(k) * R + B.i0) * R + A.i0) * C;
            const std::size_t RC = static_cast<std::size_t>(R) * C;
            const double w[4] = {(1 - A.f) * (1 - B.f), A.f * (1 - B.f), (1 - A.f) * B.f,
                                 A.f * B.f};
            const std::size_t at[4] = {o, o + C, o + RC, o + RC + C};
            for (int q = 0; q < 4; ++q)
                for (int c = 0; c < C; ++c)
                    ref[at[q] + c] += w[q] * g[(concat ? k * C : 0) + c];
        }
    }
    const std::vector<float> got = ctx.read<float>(d_planes);
    // Long float sums: the error grows with the points per texel, sqrt(P / R^2) on average.
    const double tol = 2e-6 * (1.0 + std::sqrt(static_cast<double>(P) / (R * R)));
    require(normalised_error({got.begin(), got.end()}, ref), tol, what + " d_planes");
    if (!d_points)
        return;
    const std::vector<float> gx = ctx.read<float>(*d_points);
    std::vector<double> g, r, f(W), dp(3);
    const int stride = std::max(1, P / 4096);
    for (int p = 0; p < P; p += stride) {
        host_point(d, planes.data(), &pts[3 * static_cast<std::size_t>(p)],
                   &df[static_cast<std::size_t>(p) * W], f.data(), dp.data());
        for (int a = 0; a < 3; ++a) {
            g.push_back(gx[3 * static_cast<std::size_t>(p) + a]);
            r.push_back(dp[a]);
        }
    }
    require(normalised_error(g, r), 1e-5, what + " d_points");
}

bool same_bits(const std::vector<float>& a, const std::vector<float>& b) {
    return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](float x, float y) {
               return std::memcmp(&x, &y, sizeof(float)) == 0;
           });
}

// ---- Rows ----

struct Measured {
    Timing t;
    double others = 0;
};

Measured measure(Context& ctx, const std::function<void()>& fn, int warmup, int reps) {
    const CpuSnapshot a = cpu_snapshot();
    Measured m{time_device(ctx, fn, warmup, reps), 0};
    m.others = others_percent(a, cpu_snapshot());
    return m;
}

struct Row {
    std::string op;
    int B, C, R, P; // P per scene
    Measured m;
    double bytes; // per call
    double copy_gbps;
    const char* planes_at;   // where the planes of one scene fit
    const char* streamed_at; // where one call's points and features fit
    double vs_ms = 0;        // a peer's time for the same work (batched rows: separate calls)
};

void report(const Row& r, Csv& csv) {
    const double s = r.m.t.median_ms * 1e-3;
    const double gbps = r.bytes / s * 1e-9;
    const double pts = static_cast<double>(r.B) * r.P;
    std::printf("%-24s B=%d C=%-3d R=%-3d P=%-8d %9.3f ms (min %8.3f) %8.2f Mpts/s %7.2f GB/s "
                "x%5.2f copy  planes %-4s stream %-4s",
                r.op.c_str(), r.B, r.C, r.R, r.P, r.m.t.median_ms, r.m.t.min_ms, pts / s * 1e-6,
                gbps, gbps / r.copy_gbps, r.planes_at, r.streamed_at);
    if (r.vs_ms > 0)
        std::printf(" x%.2f vs %d calls", r.vs_ms / r.m.t.median_ms, r.B);
    std::printf("  others %.0f%%\n", r.m.others);
    if (csv.enabled())
        csv.row({r.op, std::to_string(r.B), std::to_string(r.C), std::to_string(r.R),
                 std::to_string(r.P), fmt(r.m.t.median_ms, 4), fmt(r.m.t.min_ms, 4),
                 fmt(pts / s, 0), fmt(gbps, 3), fmt(r.copy_gbps, 3), fmt(gbps / r.copy_gbps, 3),
                 r.planes_at, r.streamed_at, r.vs_ms > 0 ? fmt(r.vs_ms / r.m.t.median_ms, 3) : "",
                 fmt(r.m.others, 0)});
}

double copy_gbps_for(Context& ctx, const BenchOptions& o, double bytes, const CacheSizes& caches,
                     Csv& csv, int C, int R, int P) {
    // Copy a buffer that moves about as many bytes as the lookup (capped).
    const long n_copy =
        std::max<long>(1024, std::min<long>(static_cast<long>(bytes / 8), 1L << 25));
    Tensor a = ctx.tensor({n_copy}), b = ctx.tensor({n_copy});
    ops::fill(ctx, b, 1.f);
    const Measured mc = measure(
        ctx, [&] { ops::copy(ctx, a, b); }, o.warmup, o.reps);
    const double gbps = 8.0 * static_cast<double>(n_copy) / (mc.t.median_ms * 1e-3) * 1e-9;
    const char* at = residency(8.0 * static_cast<double>(n_copy), caches);
    std::printf(
        "%-24s C=%-3d R=%-3d P=%-8d %9.3f ms  n=%ld floats (%s) %7.2f GB/s  others %.0f%%\n",
        "copy", C, R, P, mc.t.median_ms, n_copy, at, gbps, mc.others);
    if (csv.enabled())
        csv.row({"copy", "1", std::to_string(C), std::to_string(R), std::to_string(P),
                 fmt(mc.t.median_ms, 4), fmt(mc.t.min_ms, 4), "", fmt(gbps, 3), fmt(gbps, 3), "1",
                 "", at, "", fmt(mc.others, 0)});
    return gbps;
}

} // namespace

int main(int argc, char** argv) {
    BenchOptions o = parse_options(argc, argv, kUsage);
    auto flag = [&](const char* f) {
        return std::find(o.rest.begin(), o.rest.end(), f) != o.rest.end();
    };
    const bool sum_only = flag("--sum-only"), batch = !flag("--no-batch");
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
        const CacheSizes caches = cache_sizes();
        std::printf("# caches: %s; device threads %d\n", cache_summary(caches).c_str(),
                    device_threads());
        std::printf("# bytes per lookup: 12 + 48*C + 4*W (W = C sum, 3C concat); "
                    "backward counted alike; copy GB/s = 2 x 4 B x n / t\n"
                    "# every result is checked against a double host reference (batches: "
                    "against the unbatched calls) before it is timed\n");
        Csv csv(o.csv, "op,B,C,R,P,median_ms,min_ms,points_per_s,GBps,copy_GBps,ratio_to_copy,"
                       "planes_in,streamed_in,ratio_to_separate_calls,others_percent");
        std::vector<int> Ps = {1 << 14, 1 << 16, 1 << 18, 1 << 20};
        if (o.quick)
            Ps = {1 << 14, 1 << 18};
        const int maxP = Ps.back();
        const int kB = 8, kBP = 4096; // the batched case: a training batch of scenes
        const int maxN = std::max(maxP, kB * kBP);
        const auto pts_host = random_floats(3 * static_cast<std::size_t>(maxN), 1, -1.f, 1.f);
        Tensor pts = ctx.tensor({maxN, 3});
        ctx.write(pts, pts_host);
        for (int C : {16, 32}) {
            if (only_c && C != only_c)
                continue;
            const auto df_host =
                random_floats(static_cast<std::size_t>(maxN) * 3 * C, 2, -1.f, 1.f);
            Tensor feats = ctx.tensor({maxN, 3 * C}), df = ctx.tensor({maxN, 3 * C});
            ctx.write(df, df_host);
            Tensor d_pts = ctx.tensor({maxN, 3});
            for (int R : {32, 64}) {
                if (only_r && R != only_r)
                    continue;
                ops::TriplaneDesc d;
                d.channels = C;
                d.resolution = R;
                const std::size_t n_planes = ops::triplane_plane_elements(d);
                const auto planes_host = random_floats(kB * n_planes, 3, -1.f, 1.f);
                const std::vector<float> planes0(planes_host.begin(),
                                                 planes_host.begin() + n_planes);
                Tensor planes = ctx.tensor({kB, 3, R, R, C}),
                       d_planes = ctx.tensor({kB, 3, R, R, C});
                ctx.write(planes, planes_host);
                const Tensor planes1 = planes.rows(0, 1), d_planes1 = d_planes.rows(0, 1);
                const char* planes_at = residency(4.0 * static_cast<double>(n_planes), caches);
                // The workspace for the largest case and the hungrier scheme, allocated once.
                ops::TriplaneDesc db = d;
                db.batch = kB;
                std::size_t ws_n = 1;
                for (auto s : {ops::TriplaneScheme::stream, ops::TriplaneScheme::sort})
                    ws_n = std::max(
                        {ws_n, ops::triplane_backward_workspace_elements(ctx.device(), d, maxP, s),
                         ops::triplane_backward_workspace_elements(ctx.device(), db, kBP, s)});
                Tensor ws = ctx.tensor({static_cast<std::int64_t>(ws_n)});
                for (int P : Ps) {
                    const double per_point = 12.0 + 48.0 * C;
                    const double bytes_sum = P * (per_point + 4.0 * C);
                    const double copy_gbps = copy_gbps_for(ctx, o, bytes_sum, caches, csv, C, R, P);
                    const char* streamed_at = residency(P * (12.0 + 4.0 * 3 * C), caches);
                    d.reduce = ops::TriplaneReduce::sum;
                    auto run = [&](const char* op, double bytes, const std::function<void()>& fn) {
                        report({op, 1, C, R, P, measure(ctx, fn, o.warmup, o.reps), bytes,
                                copy_gbps, planes_at, streamed_at},
                               csv);
                    };
                    const std::string at = " C=" + std::to_string(C) + " R=" + std::to_string(R) +
                                           " P=" + std::to_string(P);
                    auto fwd = [&](const ops::TriplaneDesc& dd) {
                        ops::triplane_forward(ctx, dd, feats, pts, planes1, P);
                    };
                    fwd(d);
                    check_forward(ctx, d, feats, planes0, pts_host, P, "forward_sum" + at);
                    run("forward_sum", bytes_sum, [&] { fwd(d); });
                    if (!sum_only) {
                        ops::TriplaneDesc dc = d;
                        dc.reduce = ops::TriplaneReduce::concat;
                        fwd(dc);
                        check_forward(ctx, dc, feats, planes0, pts_host, P, "forward_concat" + at);
                        run("forward_concat", P * (per_point + 12.0 * C), [&] { fwd(dc); });
                    }
                    struct Bwd {
                        const char* name;
                        ops::TriplaneScheme scheme;
                        bool points;
                    };
                    for (const Bwd& b : {Bwd{"backward_stream", ops::TriplaneScheme::stream, false},
                                         Bwd{"backward_sort", ops::TriplaneScheme::sort, false},
                                         Bwd{"backward_default+dpts",
                                             ops::TriplaneScheme::device_default, true}}) {
                        auto call = [&] {
                            ops::triplane_backward(ctx, d, b.points ? &d_pts : nullptr, d_planes1,
                                                   ws, df, pts, planes1, P, b.scheme);
                        };
                        ops::fill(ctx, d_planes1, 0.f);
                        call();
                        check_backward(ctx, d, d_planes1, b.points ? &d_pts : nullptr, planes0,
                                       pts_host, df_host, P, std::string(b.name) + at);
                        // d_points re-gathers the 12 texel rows: the same bytes again.
                        run(b.name, b.points ? 2 * bytes_sum : bytes_sum, call);
                    }
                }

                if (!batch)
                    continue;
                // B scenes x kBP points in one call, beside the same B scenes in B calls (views
                // of the same buffers). Checked: the batch equals the separate calls bit for bit
                // (forward, d_points, sort's d_planes; stream's d_planes to rounding, as its
                // blocks are cut per call), and scene 0 against the host.
                const int P = kBP, N = kB * kBP;
                const double bytes_sum = N * (12.0 + 48.0 * C + 4.0 * C);
                const double copy_gbps = copy_gbps_for(ctx, o, bytes_sum, caches, csv, C, R, N);
                const char* streamed_at = residency(N * (12.0 + 4.0 * C), caches);
                // All B scenes' planes are live in a batched call.
                const char* batch_planes_at =
                    residency(4.0 * kB * static_cast<double>(n_planes), caches);
                db.reduce = d.reduce = ops::TriplaneReduce::sum;
                // Features and d_features are tight [B P, C] (sum): scene b at b P C.
                auto separate = [&](const std::function<void(int)>& scene) {
                    for (int b = 0; b < kB; ++b)
                        scene(b);
                };
                auto fwd_one = [&](int b) {
                    ops::triplane_forward(ctx, d,
                                          feats.slice(static_cast<std::size_t>(b) * P * C, {P, C}),
                                          pts.rows(b * P, P), planes.rows(b, 1), P);
                };
                auto fwd_all = [&] { ops::triplane_forward(ctx, db, feats, pts, planes, P); };
                const std::string at = " B=" + std::to_string(kB) + " C=" + std::to_string(C) +
                                       " R=" + std::to_string(R) + " P=" + std::to_string(P);
                separate(fwd_one);
                const auto f_sep = ctx.read<float>(feats);
                fwd_all();
                if (!same_bits(f_sep, ctx.read<float>(feats)))
                    throw WrongResult{"batched forward differs from separate calls" + at};
                check_forward(ctx, d, feats, planes0, pts_host, P, "batched forward" + at);
                const Measured sep_f = measure(
                    ctx, [&] { separate(fwd_one); }, o.warmup, o.reps);
                report({"forward_sum/separate", kB, C, R, P, sep_f, bytes_sum, copy_gbps, planes_at,
                        streamed_at},
                       csv);
                report({"forward_sum/batched", kB, C, R, P, measure(ctx, fwd_all, o.warmup, o.reps),
                        bytes_sum, copy_gbps, batch_planes_at, streamed_at, sep_f.t.median_ms},
                       csv);
                for (auto scheme : {ops::TriplaneScheme::stream, ops::TriplaneScheme::sort}) {
                    const bool stream = scheme == ops::TriplaneScheme::stream;
                    auto bwd_one = [&](int b) {
                        const Tensor dx = d_pts.rows(b * P, P);
                        ops::triplane_backward(
                            ctx, d, &dx, d_planes.rows(b, 1), ws,
                            df.slice(static_cast<std::size_t>(b) * P * C, {P, C}),
                            pts.rows(b * P, P), planes.rows(b, 1), P, scheme);
                    };
                    auto bwd_all = [&] {
                        ops::triplane_backward(ctx, db, &d_pts, d_planes, ws, df, pts, planes, P,
                                               scheme);
                    };
                    ops::fill(ctx, d_planes, 0.f);
                    separate(bwd_one);
                    const auto pl_sep = ctx.read<float>(d_planes);
                    const auto x_sep = ctx.read<float>(d_pts);
                    ops::fill(ctx, d_planes, 0.f);
                    bwd_all();
                    const auto pl_all = ctx.read<float>(d_planes);
                    if (!same_bits(x_sep, ctx.read<float>(d_pts)) ||
                        (!stream && !same_bits(pl_sep, pl_all)))
                        throw WrongResult{"batched backward differs from separate calls" + at};
                    require(normalised_error({pl_all.begin(), pl_all.end()},
                                             {pl_sep.begin(), pl_sep.end()}),
                            1e-6, "batched d_planes vs separate calls" + at);
                    check_backward(ctx, d, d_planes1, &d_pts, planes0, pts_host, df_host, P,
                                   "batched backward" + at);
                    const Measured sep_b = measure(
                        ctx, [&] { separate(bwd_one); }, o.warmup, o.reps);
                    const std::string name = stream ? "backward_stream+dpts" : "backward_sort+dpts";
                    report({name + "/separate", kB, C, R, P, sep_b, 2 * bytes_sum, copy_gbps,
                            planes_at, streamed_at},
                           csv);
                    report({name + "/batched", kB, C, R, P, measure(ctx, bwd_all, o.warmup, o.reps),
                            2 * bytes_sum, copy_gbps, batch_planes_at, streamed_at,
                            sep_b.t.median_ms},
                           csv);
                }
            }
        }
    } catch (const WrongResult& w) {
        std::fprintf(stderr, "bench_triplane: wrong result, not timed: %s\n", w.what.c_str());
        return 4;
    } catch (const Error& e) {
        std::fprintf(stderr, "bench_triplane: %s\n", e.what());
        return 3;
    }
    return 0;
}
