// bench_layers: the layer kernels (layernorm, softmax, GELU/SiLU, column sums, adaLN broadcast
// ops, sum of squares, AdamW) at the model's shapes: median ms and effective GB/s (the bytes each
// op must move at least: inputs read once, outputs written once), beside the device copy bandwidth
// (ops::copy) and a plain host implementation (-O3 C++ loops on as many threads as the device
// has), both measured in the same run. Each row says how large its working set is and which
// cache level it fits, since a ratio to the copy bandwidth means little when one of them runs from
// cache. Before anything is timed, every device op, the copy and every host peer are run once
// and checked against double-precision host loops; a failing one is reported as MISMATCH and not
// timed, and the program exits with 2.
#include "bench/support/bench_util.hpp"
#include "runtime/ops/activation.hpp"
#include "runtime/ops/adamw.hpp"
#include "runtime/ops/elementwise.hpp"
#include "runtime/ops/layernorm.hpp"
#include "runtime/ops/reduce.hpp"
#include "runtime/ops/softmax.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <functional>
#include <random>
#include <string>
#include <utility>
#include <vector>

using namespace gcray;
using namespace gcray::bench;

namespace {

const char* const kUsage =
    "bench_layers: layer kernels vs device copy bandwidth and a host loop (device's threads)\n"
    "usage: bench_layers [--quick] [--csv FILE] [--reps N] [--warmup N] [--device SEL]\n"
    "  --only NAME   run only ops whose name contains NAME\n"
    "  --no-host     skip the host peer\n"
    "  Columns: set = the op's working set and the cache level it fits (of the caches the\n"
    "  device's threads reach); chk = worst error vs the f64 reference as a fraction of the\n"
    "  tolerance (pass <= 1); others = CPU share other processes used while the row was timed\n"
    "  ('-' for rows timed in under 0.25 s, too short for /proc/stat's 10 ms ticks).\n";

using Vec = std::vector<double>;

// Tolerances against the f64 loops. Elementwise: float rounding of a few operations, relative to
// the tensor's largest value (so values near zero are not held to a relative bound). Sums of n
// terms in float: the usual probabilistic bound 4 eps sqrt(n) times the sum of |terms|.
constexpr double kElementwise = 1e-5;
double sum_tolerance(double n) {
    return 4.0 * 5.96e-8 * std::sqrt(n);
}

double max_abs(const Vec& v) {
    double m = 0;
    for (double x : v)
        m = std::max(m, std::fabs(x));
    return m;
}

// Elementwise check: |got - ref| <= rel * (max|ref| + |ref|).
Check close(const std::vector<float>& got, const Vec& ref, double rel = kElementwise) {
    return check_close(got, ref, rel * std::max(max_abs(ref), 1e-30), rel);
}
// Check of sums: abs_terms is the largest sum of |terms| over the outputs, n the terms per sum.
Check close_sums(const std::vector<float>& got, const Vec& ref, double abs_terms, double n) {
    return check_close(got, ref, sum_tolerance(n) * std::max(abs_terms, 1e-30), kElementwise);
}

// The elements [offset + b * ld, + len) of every row b of a [rows, ld] buffer.
std::vector<float> row_slices(const std::vector<float>& buf, int rows, int ld, int offset,
                              int len) {
    std::vector<float> out;
    for (int b = 0; b < rows; ++b)
        out.insert(out.end(), buf.begin() + static_cast<std::ptrdiff_t>(b) * ld + offset,
                   buf.begin() + static_cast<std::ptrdiff_t>(b) * ld + offset + len);
    return out;
}

// The device copy peer of one size: its bandwidth, working set and whether its output was right.
struct CopyPeer {
    double gbps = 0;
    std::size_t set_bytes = 0;
    bool ok = false;
};

CopyPeer copy_peer(Context& ctx, std::size_t floats, const BenchOptions& o) {
    Tensor a = ctx.tensor({static_cast<std::int64_t>(floats)});
    Tensor b = ctx.tensor({static_cast<std::int64_t>(floats)});
    const std::vector<float> src = random_floats(floats, 11);
    ctx.write(a, src);
    ops::fill(ctx, b, -7.f);
    ops::copy(ctx, b, a);
    CopyPeer c;
    c.set_bytes = 2 * 4 * floats;
    c.ok = ctx.read<float>(b) == src; // a copy is exact
    if (!c.ok) {
        std::printf("copy %zu floats: MISMATCH, not timed (the output differs from the input)\n",
                    floats);
        return c;
    }
    const Timing t = time_device(
        ctx, [&] { ops::copy(ctx, b, a); }, o.warmup, o.reps);
    c.gbps = static_cast<double>(c.set_bytes) / (t.median_ms * 1e-3) * 1e-9;
    return c;
}

// One op: how to run it (timed), how to check it once (device outputs against f64), and the
// same for its host peer when it has one.
struct Op {
    Op(std::string op_name, std::string op_shape, double traffic, double working_set = 0)
        : name(std::move(op_name)), shape(std::move(op_shape)), bytes(traffic),
          set_bytes(working_set > 0 ? working_set : traffic) {}
    std::string name, shape;
    double bytes;     // least traffic: inputs read once, outputs written once
    double set_bytes; // distinct bytes touched (the working set)
    std::function<void()> device;
    std::function<Check()> check_device;
    std::function<void()> host;
    std::function<Check()> check_host;
};

struct Runner {
    Context& ctx;
    const BenchOptions& o;
    Csv& csv;
    bool host_peers;
    int mismatches = 0;

    void run(const Op& op, const CopyPeer& copy) {
        const double set = op.set_bytes;
        const std::string set_text = bytes_text(set) + " " + fits_in(static_cast<std::size_t>(set));
        const Check dev_check = op.check_device();
        if (!dev_check.ok()) {
            ++mismatches;
            std::printf("%-14s %-14s MISMATCH, not timed: %s\n", op.name.c_str(), op.shape.c_str(),
                        dev_check.describe().c_str());
            csv.row({op.name, op.shape, "", "", "", "", "", "", "", fmt(set, 0),
                     fits_in(static_cast<std::size_t>(set)), fmt(dev_check.worst, 3), "0", "", ""});
            return;
        }
        const CpuSnapshot before = cpu_snapshot();
        const Timing dev = time_device(ctx, op.device, o.warmup, o.reps);
        Check host_check;
        Timing host;
        const bool has_host = host_peers && op.host != nullptr;
        if (has_host) {
            host_check = op.check_host();
            if (host_check.ok())
                host = time_host(op.host, 1, std::max(3, o.reps / 2));
            else
                ++mismatches;
        }
        const CpuSnapshot after = cpu_snapshot();
        // /proc/stat counts in 10 ms ticks: over a window this short the share is noise.
        const bool others_known = after.wall_s - before.wall_s >= 0.25;
        const double others = others_known ? others_percent(before, after) : -1;
        const double gbps = op.bytes / (dev.median_ms * 1e-3) * 1e-9;
        std::printf("%-14s %-14s %8.3f ms (min %7.3f) %6.2f GB/s %-13s chk %4.2f", op.name.c_str(),
                    op.shape.c_str(), dev.median_ms, dev.min_ms, gbps, set_text.c_str(),
                    dev_check.worst);
        if (copy.ok)
            std::printf(" | x%5.2f of copy", gbps / copy.gbps);
        else
            std::printf(" | copy failed   ");
        if (has_host && host_check.ok())
            std::printf(" | host %8.3f ms chk %4.2f x%5.2f", host.median_ms, host_check.worst,
                        host.median_ms / dev.median_ms);
        else if (has_host)
            std::printf(" | host MISMATCH, not timed: %s", host_check.describe().c_str());
        if (others_known)
            std::printf(" | others %3.0f%%\n", others);
        else
            std::printf(" | others    -\n");
        std::fflush(stdout);
        const bool host_timed = has_host && host_check.ok();
        csv.row({op.name, op.shape, fmt(dev.median_ms, 4), fmt(dev.min_ms, 4), fmt(gbps, 3),
                 copy.ok ? fmt(copy.gbps, 3) : "", copy.ok ? fmt(gbps / copy.gbps, 3) : "",
                 host_timed ? fmt(host.median_ms, 4) : "",
                 host_timed ? fmt(host.median_ms / dev.median_ms, 3) : "", fmt(set, 0),
                 fits_in(static_cast<std::size_t>(set)), fmt(dev_check.worst, 3), "1",
                 has_host ? (host_check.ok() ? "1" : "0") : "",
                 others_known ? fmt(others, 0) : ""});
    }
};

// The share of the machine other processes used while one shape's rows ran (printed when the
// shape is done, by the destructor, so every way out of the loop body reports it): single rows
// are often too short to measure it.
struct ShapeWindow {
    explicit ShapeWindow(std::string s) : shape(std::move(s)), start(cpu_snapshot()) {}
    ~ShapeWindow() {
        const CpuSnapshot end = cpu_snapshot();
        std::printf("# %s: others %.0f%% over the %.2f s of this shape's checks and rows\n",
                    shape.c_str(), others_percent(start, end), end.wall_s - start.wall_s);
    }
    ShapeWindow(const ShapeWindow&) = delete;
    ShapeWindow& operator=(const ShapeWindow&) = delete;
    std::string shape;
    CpuSnapshot start;
};

void print_copy(const std::string& shape, const CopyPeer& c) {
    if (c.ok)
        std::printf("# %s: device copy %.2f GB/s, working set %s (fits %s)\n", shape.c_str(),
                    c.gbps, bytes_text(static_cast<double>(c.set_bytes)).c_str(),
                    fits_in(c.set_bytes).c_str());
}

double gelu_ref(double x) {
    return 0.5 * x * (1.0 + std::tanh(0.7978845608028654 * (x + 0.044715 * x * x * x)));
}
double gelu_grad_ref(double x) {
    const double k = 0.7978845608028654, u = k * (x + 0.044715 * x * x * x), t = std::tanh(u);
    return 0.5 * (1.0 + t) + 0.5 * x * (1.0 - t * t) * k * (1.0 + 3.0 * 0.044715 * x * x);
}
double silu_ref(double x) {
    return x / (1.0 + std::exp(-x));
}
double silu_grad_ref(double x) {
    const double s = 1.0 / (1.0 + std::exp(-x));
    return s * (1.0 + x * (1.0 - s));
}

} // namespace

int main(int argc, char** argv) {
    BenchOptions o = parse_options(argc, argv, kUsage);
    std::string only;
    bool host = true;
    for (std::size_t i = 0; i < o.rest.size(); ++i) {
        if (o.rest[i] == "--only" && i + 1 < o.rest.size())
            only = o.rest[++i];
        else if (o.rest[i] == "--no-host")
            host = false;
        else {
            std::fprintf(stderr, "unknown option %s\n%s", o.rest[i].c_str(), kUsage);
            return 1;
        }
    }
    int mismatches = 0;
    try {
        Context ctx(o.device);
        print_banner(ctx, "bench_layers");
        std::printf("# checks before timing: device ops, the copy and the host peers vs f64 host "
                    "loops; elementwise tolerance %.0e x (max|ref| + |ref|), sums 4 eps sqrt(n) "
                    "x sum|terms|\n",
                    kElementwise);
        Csv csv(o.csv, "op,shape,median_ms,min_ms,gbps,copy_gbps,ratio_copy,host_ms,speedup_host,"
                       "working_set_bytes,fits,check_worst,verified,host_verified,others_cpu_pct");
        Runner run{ctx, o, csv, host};
        auto want = [&](const std::string& name) {
            return only.empty() || name.find(only) != std::string::npos;
        };
        const int threads = host_threads();

        std::vector<std::pair<int, int>> row_shapes = {{1024, 256}, {4096, 128}, {2048, 768}};
        if (o.quick)
            row_shapes = {{1024, 256}};

        for (const auto& [R, C] : row_shapes) {
            const auto n = static_cast<std::size_t>(R) * static_cast<std::size_t>(C);
            const auto nd = static_cast<double>(n);
            const std::string shape = std::to_string(R) + "x" + std::to_string(C);
            const ShapeWindow window(shape);
            const CopyPeer copy = copy_peer(ctx, n, o);
            run.mismatches += copy.ok ? 0 : 1;
            print_copy(shape, copy);
            const auto x = random_floats(n, 1), dy = random_floats(n, 2), g = random_floats(C, 3),
                       b = random_floats(C, 4);
            Tensor tx = ctx.tensor({R, C}), tdy = ctx.tensor({R, C}), out = ctx.tensor({R, C});
            Tensor dx = ctx.tensor({R, C}), tg = ctx.tensor({C}), tb = ctx.tensor({C});
            Tensor mean = ctx.tensor({R}), rstd = ctx.tensor({R}), dg = ctx.tensor({C});
            Tensor db = ctx.tensor({C});
            Tensor ws = ctx.tensor({static_cast<std::int64_t>(
                std::max<std::size_t>(1, ops::layernorm_backward_workspace(ctx.device(), R, C)))});
            ctx.write(tx, x);
            ctx.write(tdy, dy);
            ctx.write(tg, g);
            ctx.write(tb, b);
            std::vector<float> hout(n), hmean(R), hrstd(R);
            auto at = [C](int r, int c) {
                return static_cast<std::size_t>(r) * static_cast<std::size_t>(C) +
                       static_cast<std::size_t>(c);
            };

            // f64 layernorm forward (eps 1e-5, biased variance) and its backward.
            Vec ln_out(n), ln_mean(R), ln_rstd(R), ln_dx(n), ln_dg(C, 0.0), ln_db(C, 0.0);
            double ln_abs_dg = 0, ln_abs_db = 0;
            {
                Vec abs_dg(C, 0.0), abs_db(C, 0.0);
                for (int r = 0; r < R; ++r) {
                    double mu = 0, var = 0;
                    for (int c = 0; c < C; ++c)
                        mu += x[at(r, c)];
                    mu /= C;
                    for (int c = 0; c < C; ++c)
                        var += (x[at(r, c)] - mu) * (x[at(r, c)] - mu);
                    const double rs = 1.0 / std::sqrt(var / C + 1e-5);
                    ln_mean[r] = mu;
                    ln_rstd[r] = rs;
                    double m1 = 0, m2 = 0; // means of g dy and of g dy xhat
                    for (int c = 0; c < C; ++c) {
                        const double xh = (x[at(r, c)] - mu) * rs;
                        ln_out[at(r, c)] = xh * g[c] + b[c];
                        m1 += g[c] * dy[at(r, c)];
                        m2 += g[c] * dy[at(r, c)] * xh;
                        ln_dg[c] += dy[at(r, c)] * xh;
                        ln_db[c] += dy[at(r, c)];
                        abs_dg[c] += std::fabs(dy[at(r, c)] * xh);
                        abs_db[c] += std::fabs(dy[at(r, c)]);
                    }
                    m1 /= C;
                    m2 /= C;
                    for (int c = 0; c < C; ++c) {
                        const double xh = (x[at(r, c)] - mu) * rs;
                        ln_dx[at(r, c)] = rs * (g[c] * dy[at(r, c)] - m1 - xh * m2);
                    }
                }
                ln_abs_dg = max_abs(abs_dg);
                ln_abs_db = max_abs(abs_db);
            }

            if (want("layernorm_fwd")) {
                Op op{"layernorm_fwd", shape, 4.0 * (2.0 * nd + 2.0 * R + 2.0 * C)};
                op.device = [&] { ops::layernorm_forward(ctx, out, mean, rstd, tx, tg, tb, R, C); };
                op.check_device = [&] {
                    op.device();
                    return worse(worse(close(ctx.read<float>(out), ln_out),
                                       close(ctx.read<float>(mean), ln_mean)),
                                 close(ctx.read<float>(rstd), ln_rstd));
                };
                op.host = [&] {
                    parallel_for(R, [&](std::size_t r0, std::size_t r1) {
                        for (std::size_t i = r0; i < r1; ++i) {
                            const float* xr = &x[i * C];
                            float* yr = &hout[i * C];
                            float mu = 0, var = 0;
                            for (int c = 0; c < C; ++c)
                                mu += xr[c];
                            mu /= static_cast<float>(C);
                            for (int c = 0; c < C; ++c)
                                var += (xr[c] - mu) * (xr[c] - mu);
                            const float rs = 1.f / std::sqrt(var / static_cast<float>(C) + 1e-5f);
                            for (int c = 0; c < C; ++c)
                                yr[c] = (xr[c] - mu) * rs * g[c] + b[c];
                            hmean[i] = mu;
                            hrstd[i] = rs;
                        }
                    });
                };
                op.check_host = [&] {
                    op.host();
                    return worse(worse(close(hout, ln_out), close(hmean, ln_mean)),
                                 close(hrstd, ln_rstd));
                };
                run.run(op, copy);
            }
            if (want("layernorm_bwd")) {
                Op op{"layernorm_bwd", shape, 4.0 * (3.0 * nd + 2.0 * R + 3.0 * C)};
                op.device = [&] {
                    ops::layernorm_backward(ctx, dx, dg, db, ws, tdy, tx, mean, rstd, tg, R, C);
                };
                op.check_device = [&] {
                    ops::layernorm_forward(ctx, out, mean, rstd, tx, tg, tb, R, C);
                    ops::fill(ctx, dg, 0.f); // dgamma and dbeta accumulate
                    ops::fill(ctx, db, 0.f);
                    op.device();
                    return worse(worse(close(ctx.read<float>(dx), ln_dx),
                                       close_sums(ctx.read<float>(dg), ln_dg, ln_abs_dg, R)),
                                 close_sums(ctx.read<float>(db), ln_db, ln_abs_db, R));
                };
                run.run(op, copy);
            }

            // f64 softmax of x and its backward with dy, from the float probabilities the device
            // backward reads.
            Vec sm_out(n);
            for (int r = 0; r < R; ++r) {
                double m = -INFINITY, s = 0;
                for (int c = 0; c < C; ++c)
                    m = std::max(m, double(x[at(r, c)]));
                for (int c = 0; c < C; ++c)
                    s += sm_out[at(r, c)] = std::exp(x[at(r, c)] - m);
                for (int c = 0; c < C; ++c)
                    sm_out[at(r, c)] /= s;
            }
            if (want("softmax_fwd")) {
                Op op{"softmax_fwd", shape, 4.0 * 2.0 * nd};
                op.device = [&] { ops::softmax_forward(ctx, out, tx, R, C); };
                op.check_device = [&] {
                    op.device();
                    return close(ctx.read<float>(out), sm_out);
                };
                op.host = [&] {
                    parallel_for(R, [&](std::size_t r0, std::size_t r1) {
                        for (std::size_t i = r0; i < r1; ++i) {
                            const float* xr = &x[i * C];
                            float* yr = &hout[i * C];
                            float m = -INFINITY, s = 0;
                            for (int c = 0; c < C; ++c)
                                m = std::max(m, xr[c]);
                            for (int c = 0; c < C; ++c)
                                s += yr[c] = std::exp(xr[c] - m);
                            const float inv = 1.f / s;
                            for (int c = 0; c < C; ++c)
                                yr[c] *= inv;
                        }
                    });
                };
                op.check_host = [&] {
                    op.host();
                    return close(hout, sm_out);
                };
                run.run(op, copy);
            }
            if (want("softmax_bwd")) {
                Op op{"softmax_bwd", shape, 4.0 * 3.0 * nd};
                op.device = [&] { ops::softmax_backward(ctx, dx, tdy, out, R, C); };
                op.check_device = [&] {
                    ops::softmax_forward(ctx, out, tx, R, C);
                    const std::vector<float> p = ctx.read<float>(out);
                    Vec ref(n);
                    for (int r = 0; r < R; ++r) {
                        double dot = 0;
                        for (int c = 0; c < C; ++c)
                            dot += double(dy[at(r, c)]) * p[at(r, c)];
                        for (int c = 0; c < C; ++c)
                            ref[at(r, c)] = p[at(r, c)] * (dy[at(r, c)] - dot);
                    }
                    op.device();
                    return close(ctx.read<float>(dx), ref);
                };
                run.run(op, copy);
            }
            if (want("column_sum")) {
                Op op{"column_sum", shape, 4.0 * (nd + 2.0 * C)};
                op.device = [&] { ops::column_sum(ctx, dg, tdy, R, C); };
                op.check_device = [&] {
                    Vec ref(C, 0.0), abs_terms(C, 0.0);
                    for (int r = 0; r < R; ++r)
                        for (int c = 0; c < C; ++c) {
                            ref[c] += dy[at(r, c)];
                            abs_terms[c] += std::fabs(dy[at(r, c)]);
                        }
                    ops::fill(ctx, dg, 0.f); // accumulates
                    op.device();
                    return close_sums(ctx.read<float>(dg), ref, max_abs(abs_terms), R);
                };
                run.run(op, copy);
            }
        }

        // adaLN ops of a DiT block: [B, T, C] with the per-sample vectors in a [B, 6C] projection.
        for (const auto& [B, T, C] :
             std::vector<std::array<int, 3>>{{8, 64, 256}, {16, 256, 256}}) {
            if (o.quick && B > 8)
                break;
            const auto n = static_cast<std::size_t>(B) * T * C;
            const std::string shape =
                std::to_string(B) + "x" + std::to_string(T) + "x" + std::to_string(C);
            const ShapeWindow window(shape);
            const CopyPeer copy = copy_peer(ctx, n, o);
            run.mismatches += copy.ok ? 0 : 1;
            print_copy(shape, copy);
            const auto tn = static_cast<std::int64_t>(n);
            Tensor tx = ctx.tensor({tn}), ty = ctx.tensor({tn}), out = ctx.tensor({tn}),
                   dx = ctx.tensor({tn});
            Tensor proj = ctx.tensor({B * 6 * C}), dproj = ctx.tensor({B * 6 * C});
            const auto x = random_floats(n, 7), y = random_floats(n, 8),
                       pr = random_floats(static_cast<std::size_t>(B) * 6 * C, 9);
            ctx.write(tx, x);
            ctx.write(ty, y);
            ctx.write(proj, pr);
            const ops::RowVectors shift{proj, 6 * C, 0}, scale{proj, 6 * C, C},
                gate{proj, 6 * C, 2 * C};
            const ops::RowVectors dshift{dproj, 6 * C, 0}, dscale{dproj, 6 * C, C},
                dgate{dproj, 6 * C, 2 * C};
            const double nd = static_cast<double>(n);
            // Element (b, t, c) of the activations and (b, k * C + c) of the projection.
            auto at = [T, C](int bi, int t, int c) {
                return (static_cast<std::size_t>(bi) * T + static_cast<std::size_t>(t)) * C +
                       static_cast<std::size_t>(c);
            };
            auto pv = [&](int bi, int k, int c) {
                return double(
                    pr[static_cast<std::size_t>(bi) * 6 * C + static_cast<std::size_t>(k * C + c)]);
            };
            // Per-sample sums over t of a product, and the largest sum of |terms|.
            auto sample_sums = [&](const std::function<double(std::size_t)>& term, Vec& ref) {
                ref.assign(static_cast<std::size_t>(B) * C, 0.0);
                Vec abs_terms(ref.size(), 0.0);
                for (int bi = 0; bi < B; ++bi)
                    for (int t = 0; t < T; ++t)
                        for (int c = 0; c < C; ++c) {
                            const double v = term(at(bi, t, c));
                            ref[static_cast<std::size_t>(bi) * C + c] += v;
                            abs_terms[static_cast<std::size_t>(bi) * C + c] += std::fabs(v);
                        }
                return max_abs(abs_terms);
            };
            if (want("modulate") || want("mod")) {
                Op op{"modulate_fwd", shape, 4.0 * 2.0 * nd};
                op.device = [&] { ops::modulate(ctx, out, tx, shift, scale, B, T, C); };
                op.check_device = [&] {
                    Vec ref(n);
                    for (int bi = 0; bi < B; ++bi)
                        for (int t = 0; t < T; ++t)
                            for (int c = 0; c < C; ++c)
                                ref[at(bi, t, c)] =
                                    x[at(bi, t, c)] * (1.0 + pv(bi, 1, c)) + pv(bi, 0, c);
                    op.device();
                    return close(ctx.read<float>(out), ref);
                };
                run.run(op, copy);
                Op ob{"modulate_bwd", shape, 4.0 * 3.0 * nd};
                ob.device = [&] {
                    ops::modulate_backward(ctx, dx, dshift, dscale, ty, tx, scale, B, T, C);
                };
                ob.check_device = [&] {
                    Vec ref_dx(n), ref_shift, ref_scale;
                    for (int bi = 0; bi < B; ++bi)
                        for (int t = 0; t < T; ++t)
                            for (int c = 0; c < C; ++c)
                                ref_dx[at(bi, t, c)] = y[at(bi, t, c)] * (1.0 + pv(bi, 1, c));
                    const double abs_shift =
                        sample_sums([&](std::size_t i) { return double(y[i]); }, ref_shift);
                    const double abs_scale =
                        sample_sums([&](std::size_t i) { return double(y[i]) * x[i]; }, ref_scale);
                    ops::fill(ctx, dproj, 0.f);
                    ob.device();
                    const std::vector<float> dp = ctx.read<float>(dproj);
                    return worse(
                        worse(close(ctx.read<float>(dx), ref_dx),
                              close_sums(row_slices(dp, B, 6 * C, 0, C), ref_shift, abs_shift, T)),
                        close_sums(row_slices(dp, B, 6 * C, C, C), ref_scale, abs_scale, T));
                };
                run.run(ob, copy);
            }
            if (want("gated_add")) {
                Op op{"gated_add_fwd", shape, 4.0 * 3.0 * nd};
                op.device = [&] { ops::gated_add(ctx, out, tx, gate, ty, B, T, C); };
                op.check_device = [&] {
                    Vec ref(n);
                    for (int bi = 0; bi < B; ++bi)
                        for (int t = 0; t < T; ++t)
                            for (int c = 0; c < C; ++c)
                                ref[at(bi, t, c)] =
                                    x[at(bi, t, c)] + pv(bi, 2, c) * y[at(bi, t, c)];
                    op.device();
                    return close(ctx.read<float>(out), ref);
                };
                run.run(op, copy);
                Op ob{"gated_add_bwd", shape, 4.0 * 3.0 * nd};
                ob.device = [&] { ops::gated_add_backward(ctx, dx, dgate, ty, tx, gate, B, T, C); };
                ob.check_device = [&] {
                    // d_out = y, forward input y = x here.
                    Vec ref_dy(n), ref_gate;
                    for (int bi = 0; bi < B; ++bi)
                        for (int t = 0; t < T; ++t)
                            for (int c = 0; c < C; ++c)
                                ref_dy[at(bi, t, c)] = y[at(bi, t, c)] * pv(bi, 2, c);
                    const double abs_gate =
                        sample_sums([&](std::size_t i) { return double(y[i]) * x[i]; }, ref_gate);
                    ops::fill(ctx, dproj, 0.f);
                    ob.device();
                    return worse(close(ctx.read<float>(dx), ref_dy),
                                 close_sums(row_slices(ctx.read<float>(dproj), B, 6 * C, 2 * C, C),
                                            ref_gate, abs_gate, T));
                };
                run.run(ob, copy);
            }
            if (want("add_rows")) {
                Op op{"add_rows_fwd", shape, 4.0 * 2.0 * nd};
                op.device = [&] { ops::add_rows(ctx, out, tx, proj, B * T, C, 1); };
                op.check_device = [&] {
                    Vec ref(n);
                    for (std::size_t i = 0; i < n; ++i)
                        ref[i] = double(x[i]) + pr[i % static_cast<std::size_t>(C)];
                    op.device();
                    return close(ctx.read<float>(out), ref);
                };
                run.run(op, copy);
            }
        }

        std::vector<std::size_t> flat_sizes = {1u << 18, 1u << 22};
        if (o.quick)
            flat_sizes = {1u << 18};
        for (const std::size_t n : flat_sizes) {
            const std::string shape = std::to_string(n);
            const ShapeWindow window(shape);
            const CopyPeer copy = copy_peer(ctx, n, o);
            run.mismatches += copy.ok ? 0 : 1;
            print_copy(shape, copy);
            const auto x = random_floats(n, 5, -4.f, 4.f), dy = random_floats(n, 6);
            const auto tn = static_cast<std::int64_t>(n);
            Tensor tx = ctx.tensor({tn}), tdy = ctx.tensor({tn}), out = ctx.tensor({tn});
            Tensor tm = ctx.tensor({tn}), tv = ctx.tensor({tn}), one = ctx.tensor({1});
            Tensor ws =
                ctx.tensor({static_cast<std::int64_t>(ops::reduce_workspace(ctx.device()))});
            ctx.write(tx, x);
            ctx.write(tdy, dy);
            std::vector<float> hout(n);
            const double nd = static_cast<double>(n);

            for (const ops::Activation a : {ops::Activation::gelu, ops::Activation::silu}) {
                const bool is_gelu = a == ops::Activation::gelu;
                const std::string name = std::string(ops::activation_name(a)) + "_fwd";
                if (!want(name))
                    continue;
                Vec ref(n), ref_grad(n);
                for (std::size_t i = 0; i < n; ++i) {
                    ref[i] = is_gelu ? gelu_ref(x[i]) : silu_ref(x[i]);
                    ref_grad[i] = dy[i] * (is_gelu ? gelu_grad_ref(x[i]) : silu_grad_ref(x[i]));
                }
                Op op{name, shape, 4.0 * 2.0 * nd};
                op.device = [&] { ops::activation_forward(ctx, a, out, tx); };
                op.check_device = [&] {
                    op.device();
                    return close(ctx.read<float>(out), ref);
                };
                op.host = [&] {
                    parallel_for(n, [&](std::size_t i0, std::size_t i1) {
                        for (std::size_t i = i0; i < i1; ++i) {
                            const float v = x[i];
                            hout[i] = is_gelu ? 0.5f * v *
                                                    (1.f + std::tanh(0.7978845608f *
                                                                     (v + 0.044715f * v * v * v)))
                                              : v / (1.f + std::exp(-v));
                        }
                    });
                };
                op.check_host = [&] {
                    op.host();
                    return close(hout, ref);
                };
                run.run(op, copy);
                Op ob{std::string(ops::activation_name(a)) + "_bwd", shape, 4.0 * 3.0 * nd};
                ob.device = [&] { ops::activation_backward(ctx, a, out, tdy, tx); };
                ob.check_device = [&] {
                    ob.device();
                    return close(ctx.read<float>(out), ref_grad);
                };
                run.run(ob, copy);
            }
            if (want("sum_squares")) {
                double ref = 0;
                for (float v : x)
                    ref += double(v) * v; // every term is positive: sum|terms| = ref
                Op op{"sum_squares", shape, 4.0 * nd};
                op.device = [&] { ops::sum_squares(ctx, one, ws, tx); };
                op.check_device = [&] {
                    op.device();
                    return close_sums(ctx.read<float>(one), {ref}, ref, nd);
                };
                // Per-thread partial sums in 16 lanes (which the compiler vectorises without
                // -ffast-math), added in a fixed order.
                std::vector<float> parts(static_cast<std::size_t>(threads));
                float host_sum = 0;
                op.host = [&] {
                    parallel_ranges(n, [&](int t, std::size_t i0, std::size_t i1) {
                        float lane[16] = {};
                        std::size_t i = i0;
                        for (; i + 16 <= i1; i += 16)
                            for (int l = 0; l < 16; ++l)
                                lane[l] += x[i + l] * x[i + l];
                        float s = 0;
                        for (; i < i1; ++i)
                            s += x[i] * x[i];
                        for (float v : lane)
                            s += v;
                        parts[static_cast<std::size_t>(t)] = s;
                    });
                    host_sum = 0;
                    for (float p : parts)
                        host_sum += p;
                };
                op.check_host = [&] {
                    op.host();
                    return close_sums({host_sum}, {ref}, ref, nd);
                };
                run.run(op, copy);
            }
            if (want("adamw")) {
                // param, m, v read and written, grad read: 7 floats per parameter of traffic over
                // a working set of 4.
                Op op{"adamw", shape, 4.0 * 7.0 * nd, 4.0 * 4.0 * nd};
                ops::AdamWConfig c;
                c.weight_decay = 0.01f;
                c.grad_scale = one;
                // One step from m = v = 0 in f64 (step 1, grad_scale 0.5), with the float
                // hyperparameters as the kernel gets them: 1 - 0.999f is 1.3e-5 away from 0.001,
                // which is more than the tolerance.
                const double b1 = c.beta1, b2 = c.beta2, lr = c.lr, eps = c.eps,
                             wd = c.weight_decay;
                Vec ref_p(n), ref_m(n), ref_v(n);
                for (std::size_t i = 0; i < n; ++i) {
                    const double gi = 0.5 * dy[i];
                    ref_m[i] = (1 - b1) * gi;
                    ref_v[i] = (1 - b2) * gi * gi;
                    const double mhat = ref_m[i] / (1 - b1), vhat = ref_v[i] / (1 - b2);
                    ref_p[i] = x[i] - lr * (mhat / (std::sqrt(vhat) + eps) + wd * x[i]);
                }
                op.device = [&] { ops::adamw_step(ctx, out, tdy, tm, tv, c); };
                op.check_device = [&] {
                    ops::fill(ctx, one, 0.5f);
                    ops::copy(ctx, out, tx);
                    ops::fill(ctx, tm, 0.f);
                    ops::fill(ctx, tv, 0.f);
                    op.device();
                    return worse(worse(close(ctx.read<float>(out), ref_p),
                                       close(ctx.read<float>(tm), ref_m)),
                                 close(ctx.read<float>(tv), ref_v));
                };
                std::vector<float> hp, hm, hv;
                // The kernel's arithmetic: float moments, bias corrections from double.
                const float hb1 = c.beta1, hb2 = c.beta2, hlr = c.lr, heps = c.eps,
                            hwd = c.weight_decay;
                const auto inv_bc1 = static_cast<float>(1 / (1 - b1)),
                           inv_bc2 = static_cast<float>(1 / (1 - b2));
                op.host = [&] {
                    parallel_for(n, [&](std::size_t i0, std::size_t i1) {
                        for (std::size_t i = i0; i < i1; ++i) {
                            const float gi = dy[i] * 0.5f;
                            hm[i] = hb1 * hm[i] + (1.f - hb1) * gi;
                            hv[i] = hb2 * hv[i] + (1.f - hb2) * gi * gi;
                            hp[i] -=
                                hlr * ((hm[i] * inv_bc1) / (std::sqrt(hv[i] * inv_bc2) + heps) +
                                       hwd * hp[i]);
                        }
                    });
                };
                op.check_host = [&] {
                    hp = x;
                    hm.assign(n, 0.f);
                    hv.assign(n, 0.f);
                    op.host();
                    return worse(worse(close(hp, ref_p), close(hm, ref_m)), close(hv, ref_v));
                };
                run.run(op, copy);
            }
        }
        mismatches = run.mismatches;
    } catch (const Error& e) {
        std::fprintf(stderr, "bench_layers: %s\n", e.what());
        return 3;
    }
    if (mismatches > 0) {
        std::fprintf(stderr, "bench_layers: %d result(s) failed the check and were not timed\n",
                     mismatches);
        return 2;
    }
    return 0;
}
