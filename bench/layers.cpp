// bench_layers: the layer kernels (layernorm, softmax, GELU/SiLU, column sums, adaLN broadcast
// ops, sum of squares, AdamW) at the model's shapes: median ms and effective GB/s (the bytes each
// op must move at least: inputs read once, outputs written once), beside the device copy bandwidth
// (ops::copy) and a plain host implementation on 2 threads (-O3 C++ loops), both measured in the
// same run.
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
#include <thread>
#include <vector>

using namespace gcray;
using namespace gcray::bench;

namespace {

const char* const kUsage =
    "bench_layers: layer kernels vs device copy bandwidth and a 2-thread host loop\n"
    "usage: bench_layers [--quick] [--csv FILE] [--reps N] [--warmup N] [--device SEL]\n"
    "  --only NAME   run only ops whose name contains NAME\n"
    "  --no-host     skip the host peer\n";

// Runs body(begin, end) over [0, n) split across 2 threads (the PoCL thread count of the runs).
void parallel_rows(int n, const std::function<void(int, int)>& body) {
    const int half = n / 2;
    std::thread t([&] { body(0, half); });
    body(half, n);
    t.join();
}

struct Result {
    std::string op, shape;
    Timing dev, host;
    double bytes = 0;
};

double copy_gbps_for(Context& ctx, std::size_t floats, const BenchOptions& o) {
    Tensor a = ctx.tensor({static_cast<std::int64_t>(floats)});
    Tensor b = ctx.tensor({static_cast<std::int64_t>(floats)});
    ops::fill(ctx, a, 1.f);
    const Timing t = time_device(
        ctx, [&] { ops::copy(ctx, b, a); }, o.warmup, o.reps);
    return 2.0 * 4.0 * static_cast<double>(floats) / (t.median_ms * 1e-3) * 1e-9;
}

void report(const Result& r, double copy_gbps, Csv& csv) {
    const double gbps = r.bytes / (r.dev.median_ms * 1e-3) * 1e-9;
    const bool has_host = r.host.reps > 0;
    std::printf("%-18s %-14s %8.3f ms (min %7.3f)  %6.2f GB/s  copy %6.2f GB/s  x%5.2f of copy",
                r.op.c_str(), r.shape.c_str(), r.dev.median_ms, r.dev.min_ms, gbps, copy_gbps,
                gbps / copy_gbps);
    if (has_host)
        std::printf("  host %8.3f ms  speedup x%5.2f", r.host.median_ms,
                    r.host.median_ms / r.dev.median_ms);
    std::printf("\n");
    std::fflush(stdout);
    csv.row({r.op, r.shape, fmt(r.dev.median_ms, 4), fmt(r.dev.min_ms, 4), fmt(gbps, 3),
             fmt(copy_gbps, 3), fmt(gbps / copy_gbps, 3), has_host ? fmt(r.host.median_ms, 4) : "",
             has_host ? fmt(r.host.median_ms / r.dev.median_ms, 3) : ""});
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
    try {
        Context ctx(o.device);
        print_banner(ctx, "bench_layers");
        Csv csv(o.csv, "op,shape,median_ms,min_ms,gbps,copy_gbps,ratio_copy,host_ms,speedup_host");
        auto want = [&](const char* name) {
            return only.empty() || std::string(name).find(only) != std::string::npos;
        };
        const int hreps = std::max(3, o.reps / 2);

        std::vector<std::pair<int, int>> row_shapes = {{1024, 256}, {4096, 128}, {2048, 768}};
        if (o.quick)
            row_shapes = {{1024, 256}};

        for (const auto& [R, C] : row_shapes) {
            const auto n = static_cast<std::size_t>(R) * static_cast<std::size_t>(C);
            const auto nd = static_cast<double>(n);
            const std::string shape = std::to_string(R) + "x" + std::to_string(C);
            const double copy = copy_gbps_for(ctx, n, o);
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
            ops::fill(ctx, dg, 0.f);
            ops::fill(ctx, db, 0.f);
            std::vector<float> hout(n), hmean(R), hrstd(R);

            if (want("layernorm_fwd")) {
                Result r{"layernorm_fwd", shape, {}, {}, 4.0 * (2.0 * nd + 2.0 * R + 2.0 * C)};
                r.dev = time_device(
                    ctx, [&] { ops::layernorm_forward(ctx, out, mean, rstd, tx, tg, tb, R, C); },
                    o.warmup, o.reps);
                if (host)
                    r.host = time_host(
                        [&] {
                            parallel_rows(R, [&](int r0, int r1) {
                                for (int i = r0; i < r1; ++i) {
                                    const float* xr = &x[static_cast<std::size_t>(i) * C];
                                    float* yr = &hout[static_cast<std::size_t>(i) * C];
                                    float mu = 0, var = 0;
                                    for (int c = 0; c < C; ++c)
                                        mu += xr[c];
                                    mu /= static_cast<float>(C);
                                    for (int c = 0; c < C; ++c)
                                        var += (xr[c] - mu) * (xr[c] - mu);
                                    const float rs =
                                        1.f / std::sqrt(var / static_cast<float>(C) + 1e-5f);
                                    for (int c = 0; c < C; ++c)
                                        yr[c] = (xr[c] - mu) * rs * g[c] + b[c];
                                    hmean[i] = mu;
                                    hrstd[i] = rs;
                                }
                            });
                        },
                        1, hreps);
                report(r, copy, csv);
            }
            if (want("layernorm_bwd")) {
                ops::layernorm_forward(ctx, out, mean, rstd, tx, tg, tb, R, C);
                Result r{"layernorm_bwd", shape, {}, {}, 4.0 * (3.0 * nd + 2.0 * R + 3.0 * C)};
                r.dev = time_device(
                    ctx,
                    [&] {
                        ops::layernorm_backward(ctx, dx, dg, db, ws, tdy, tx, mean, rstd, tg, R, C);
                    },
                    o.warmup, o.reps);
                report(r, copy, csv);
            }
            if (want("softmax_fwd")) {
                Result r{"softmax_fwd", shape, {}, {}, 4.0 * 2.0 * nd};
                r.dev = time_device(
                    ctx, [&] { ops::softmax_forward(ctx, out, tx, R, C); }, o.warmup, o.reps);
                if (host)
                    r.host = time_host(
                        [&] {
                            parallel_rows(R, [&](int r0, int r1) {
                                for (int i = r0; i < r1; ++i) {
                                    const float* xr = &x[static_cast<std::size_t>(i) * C];
                                    float* yr = &hout[static_cast<std::size_t>(i) * C];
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
                        },
                        1, hreps);
                report(r, copy, csv);
            }
            if (want("softmax_bwd")) {
                Result r{"softmax_bwd", shape, {}, {}, 4.0 * 3.0 * nd};
                r.dev = time_device(
                    ctx, [&] { ops::softmax_backward(ctx, dx, tdy, out, R, C); }, o.warmup, o.reps);
                report(r, copy, csv);
            }
            if (want("column_sum")) {
                Result r{"column_sum", shape, {}, {}, 4.0 * (nd + 2.0 * C)};
                r.dev = time_device(
                    ctx, [&] { ops::column_sum(ctx, dg, tdy, R, C); }, o.warmup, o.reps);
                report(r, copy, csv);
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
            const double copy = copy_gbps_for(ctx, n, o);
            const auto tn = static_cast<std::int64_t>(n);
            Tensor tx = ctx.tensor({tn}), ty = ctx.tensor({tn}), out = ctx.tensor({tn}),
                   dx = ctx.tensor({tn});
            Tensor proj = ctx.tensor({B * 6 * C}), dproj = ctx.tensor({B * 6 * C});
            ctx.write(tx, random_floats(n, 7));
            ctx.write(ty, random_floats(n, 8));
            ctx.write(proj, random_floats(static_cast<std::size_t>(B) * 6 * C, 9));
            const ops::RowVectors shift{proj, 6 * C, 0}, scale{proj, 6 * C, C},
                gate{proj, 6 * C, 2 * C};
            const ops::RowVectors dshift{dproj, 6 * C, 0}, dscale{dproj, 6 * C, C},
                dgate{dproj, 6 * C, 2 * C};
            const double nd = static_cast<double>(n);
            if (want("modulate") || want("mod")) {
                Result r{"modulate_fwd", shape, {}, {}, 4.0 * 2.0 * nd};
                r.dev = time_device(
                    ctx, [&] { ops::modulate(ctx, out, tx, shift, scale, B, T, C); }, o.warmup,
                    o.reps);
                report(r, copy, csv);
                Result rb{"modulate_bwd", shape, {}, {}, 4.0 * 3.0 * nd};
                rb.dev = time_device(
                    ctx,
                    [&] {
                        ops::modulate_backward(ctx, dx, dshift, dscale, ty, tx, scale, B, T, C);
                    },
                    o.warmup, o.reps);
                report(rb, copy, csv);
            }
            if (want("gated_add")) {
                Result r{"gated_add_fwd", shape, {}, {}, 4.0 * 3.0 * nd};
                r.dev = time_device(
                    ctx, [&] { ops::gated_add(ctx, out, tx, gate, ty, B, T, C); }, o.warmup,
                    o.reps);
                report(r, copy, csv);
                Result rb{"gated_add_bwd", shape, {}, {}, 4.0 * 3.0 * nd};
                rb.dev = time_device(
                    ctx, [&] { ops::gated_add_backward(ctx, dx, dgate, ty, tx, gate, B, T, C); },
                    o.warmup, o.reps);
                report(rb, copy, csv);
            }
            if (want("add_rows")) {
                Result r{"add_rows_fwd", shape, {}, {}, 4.0 * 2.0 * nd};
                r.dev = time_device(
                    ctx, [&] { ops::add_rows(ctx, out, tx, proj, B * T, C, 1); }, o.warmup, o.reps);
                report(r, copy, csv);
            }
        }

        std::vector<std::size_t> flat_sizes = {1u << 18, 1u << 22};
        if (o.quick)
            flat_sizes = {1u << 18};
        for (const std::size_t n : flat_sizes) {
            const std::string shape = std::to_string(n);
            const double copy = copy_gbps_for(ctx, n, o);
            const auto x = random_floats(n, 5, -4.f, 4.f), dy = random_floats(n, 6);
            const auto tn = static_cast<std::int64_t>(n);
            Tensor tx = ctx.tensor({tn}), tdy = ctx.tensor({tn}), out = ctx.tensor({tn});
            Tensor tm = ctx.tensor({tn}), tv = ctx.tensor({tn}), one = ctx.tensor({1});
            Tensor ws =
                ctx.tensor({static_cast<std::int64_t>(ops::reduce_workspace(ctx.device()))});
            ctx.write(tx, x);
            ctx.write(tdy, dy);
            ops::fill(ctx, tm, 0.f);
            ops::fill(ctx, tv, 0.f);
            std::vector<float> hout(n);
            const int ni = static_cast<int>(n);

            for (const ops::Activation a : {ops::Activation::gelu, ops::Activation::silu}) {
                const std::string name = std::string(ops::activation_name(a)) + "_fwd";
                if (!want(name.c_str()))
                    continue;
                Result r{name, shape, {}, {}, 4.0 * 2.0 * static_cast<double>(n)};
                r.dev = time_device(
                    ctx, [&] { ops::activation_forward(ctx, a, out, tx); }, o.warmup, o.reps);
                if (host)
                    r.host = time_host(
                        [&] {
                            parallel_rows(ni, [&](int i0, int i1) {
                                for (int i = i0; i < i1; ++i) {
                                    const float v = x[i];
                                    hout[i] =
                                        a == ops::Activation::gelu
                                            ? 0.5f * v *
                                                  (1.f + std::tanh(0.7978845608f *
                                                                   (v + 0.044715f * v * v * v)))
                                            : v / (1.f + std::exp(-v));
                                }
                            });
                        },
                        1, hreps);
                report(r, copy, csv);
                const std::string bname = std::string(ops::activation_name(a)) + "_bwd";
                Result rb{bname, shape, {}, {}, 4.0 * 3.0 * static_cast<double>(n)};
                rb.dev = time_device(
                    ctx, [&] { ops::activation_backward(ctx, a, out, tdy, tx); }, o.warmup, o.reps);
                report(rb, copy, csv);
            }
            if (want("sum_squares")) {
                Result r{"sum_squares", shape, {}, {}, 4.0 * static_cast<double>(n)};
                r.dev = time_device(
                    ctx, [&] { ops::sum_squares(ctx, one, ws, tx); }, o.warmup, o.reps);
                if (host) {
                    double sink = 0;
                    r.host = time_host(
                        [&] {
                            float part[2] = {0, 0};
                            parallel_rows(ni, [&](int i0, int i1) {
                                float s = 0;
                                for (int i = i0; i < i1; ++i)
                                    s += x[i] * x[i];
                                part[i0 == 0 ? 0 : 1] = s;
                            });
                            sink += part[0] + part[1];
                        },
                        1, hreps);
                    if (sink == 1234.5)
                        std::printf(" ");
                }
                report(r, copy, csv);
            }
            if (want("adamw")) {
                // param, m, v read and written, grad read: 7 floats per parameter.
                Result r{"adamw", shape, {}, {}, 4.0 * 7.0 * static_cast<double>(n)};
                ops::AdamWConfig c;
                c.weight_decay = 0.01f;
                c.grad_scale = one;
                ops::fill(ctx, one, 0.5f);
                std::vector<float> hp = x, hm(n, 0.f), hv(n, 0.f);
                r.dev = time_device(
                    ctx, [&] { ops::adamw_step(ctx, out, tdy, tm, tv, c); }, o.warmup, o.reps);
                if (host)
                    r.host = time_host(
                        [&] {
                            parallel_rows(ni, [&](int i0, int i1) {
                                for (int i = i0; i < i1; ++i) {
                                    const float gi = dy[i] * 0.5f;
                                    hm[i] = 0.9f * hm[i] + 0.1f * gi;
                                    hv[i] = 0.999f * hv[i] + 0.001f * gi * gi;
                                    hp[i] -= 1e-3f *
                                             (hm[i] * 10.f / (std::sqrt(hv[i] * 1000.f) + 1e-8f) +
                                              0.01f * hp[i]);
                                }
                            });
                        },
                        1, hreps);
                report(r, copy, csv);
            }
        }
    } catch (const Error& e) {
        std::fprintf(stderr, "bench_layers: %s\n", e.what());
        return 3;
    }
    return 0;
}
