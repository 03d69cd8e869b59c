// bench_gemm: our GEMM beside OpenBLAS sgemm (host, same data) and CLBlast (same OpenCL device,
// context and queue), square sizes and the model's shapes, in one run. Each result is checked
// against OpenBLAS once (untimed) before it is timed, so a wrong kernel is never reported.
#include "runtime/ops/gemm.hpp"
#include "bench/support/bench_util.hpp"
#include "runtime/ops/gemm_tuning.hpp"

#include <cblas.h>
#include <clblast.h>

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

namespace {

const char* kUsage = "usage: bench_gemm [options]\n"
                     "  Times C = A*B (f32, row-major) with our kernels, OpenBLAS cblas_sgemm and\n"
                     "  CLBlast Gemm. --rounds N (default 3): timing blocks per implementation,\n"
                     "  interleaved, so slow phases of a shared machine hit all three alike.\n"
                     "  --only square|model: run one kind of case.\n"
                     "  'others': share of the machine's CPUs that other processes used while the\n"
                     "  row was timed (rows with a large share are not comparable in GF/s).\n";

struct Case {
    int M, N, K;
    bool ta, tb;
    const char* what;
};

// max |got - ref| / max(1, max |ref|)
double normalised_error(const std::vector<float>& got, const std::vector<float>& ref) {
    double err = 0, scale = 1;
    for (std::size_t i = 0; i < ref.size(); ++i) {
        err = std::max(err, static_cast<double>(std::fabs(got[i] - ref[i])));
        scale = std::max(scale, static_cast<double>(std::fabs(ref[i])));
    }
    return err / scale;
}

} // namespace

int main(int argc, char** argv) {
    bench::BenchOptions opt = bench::parse_options(argc, argv, kUsage);
    int rounds = 3;
    std::string only; // "square" or "model": run that kind of case only
    for (std::size_t i = 0; i < opt.rest.size(); ++i) {
        if (opt.rest[i] == "--rounds" && i + 1 < opt.rest.size()) {
            rounds = std::max(1, std::atoi(opt.rest[++i].c_str()));
        } else if (opt.rest[i] == "--only" && i + 1 < opt.rest.size()) {
            only = opt.rest[++i];
        } else {
            std::fprintf(stderr, "unknown option '%s'\n%s", opt.rest[i].c_str(), kUsage);
            return 1;
        }
    }
    try {
        Context ctx(opt.device);
        bench::print_banner(ctx, "GEMM: ours vs OpenBLAS sgemm (host) vs CLBlast (same device)");
        const ops::GemmParams params = ops::gemm_default_params(ctx.device());
        std::printf("# our params (from %s): tiled=%d mr=%d vw=%d nv=%d wg=%d group_m=%d "
                    "l2_kib=%d pack_a=%d pack_t16=%d\n",
                    ops::gemm_params_origin(ctx.device()).c_str(), params.tiled, params.mr,
                    params.vw, params.nv, params.wg, params.group_m, params.l2_kib, params.pack_a,
                    params.pack_t16);
        std::printf("# times: median of %d rounds x %d reps (after %d warm-up) each\n", rounds,
                    opt.reps, opt.warmup);

        std::vector<Case> cases = {
            {256, 256, 256, false, false, "square"},    {512, 512, 512, false, false, "square"},
            {1024, 1024, 1024, false, false, "square"}, {1024, 1024, 1024, false, true, "square"},
            {1024, 1024, 1024, true, false, "square"},  {1024, 1024, 1024, true, true, "square"},
            {2048, 2048, 2048, false, false, "square"}, {512, 384, 128, false, false, "model"},
            {2048, 128, 384, false, false, "model"},    {1024, 768, 256, false, false, "model"},
            {256, 256, 256, false, true, "model"},      {2048, 512, 128, false, false, "model"},
            {2048, 384, 384, false, true, "model"},     {2048, 384, 384, true, false, "model"},
            {512, 768, 768, false, true, "model"},      {768, 768, 512, true, false, "model"},
        };
        if (!only.empty())
            cases.erase(std::remove_if(cases.begin(), cases.end(),
                                       [&](const Case& c) { return only != c.what; }),
                        cases.end());
        if (opt.quick)
            cases = {{256, 256, 256, false, false, "square"},
                     {1024, 1024, 1024, false, false, "square"},
                     {512, 384, 128, false, false, "model"}};

        {
            // Half a second of 512^3 products first, so clocks, thread pools and page mappings
            // are warm before the first row is timed.
            const int n = 512;
            const auto a = bench::random_floats(static_cast<std::size_t>(n) * n, 3);
            std::vector<float> host(a.size());
            Tensor t1 = ctx.tensor({n * n}), t2 = ctx.tensor({n * n}), t3 = ctx.tensor({n * n});
            ctx.write(t1, a);
            ctx.write(t2, a);
            ops::GemmDesc d;
            d.M = d.N = d.K = n;
            const auto t0 = std::chrono::steady_clock::now();
            while (std::chrono::steady_clock::now() - t0 < std::chrono::milliseconds(500)) {
                ops::gemm(ctx, d, t3, nullptr, nullptr, t1, t2, nullptr, &params);
                ctx.finish();
                cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, n, n, n, 1.f, a.data(), n,
                            a.data(), n, 0.f, host.data(), n);
            }
        }

        bench::Csv csv(
            opt.csv, "kind,M,N,K,trans,impl,median_ms,gflops,ours_gflops_over_impl,others_cpu_pct");
        std::printf("%-6s %5s %5s %5s %2s | %9s %7s | %9s %7s | %9s %7s | %8s %8s | %6s\n", "kind",
                    "M", "N", "K", "op", "ours ms", "GF/s", "oblas ms", "GF/s", "clblast", "GF/s",
                    "ours/ob", "ours/clb", "others");
        for (const Case& c : cases) {
            const int a_rows = c.ta ? c.K : c.M, a_cols = c.ta ? c.M : c.K;
            const int b_rows = c.tb ? c.N : c.K, b_cols = c.tb ? c.K : c.N;
            const std::size_t na = static_cast<std::size_t>(a_rows) * a_cols;
            const std::size_t nb = static_cast<std::size_t>(b_rows) * b_cols;
            const std::size_t nc = static_cast<std::size_t>(c.M) * c.N;
            const auto A = bench::random_floats(na, 1), B = bench::random_floats(nb, 2);
            std::vector<float> ref(nc), host_c(nc);
            Tensor ta = ctx.tensor({static_cast<std::int64_t>(na)}, DType::f32, "A");
            Tensor tb = ctx.tensor({static_cast<std::int64_t>(nb)}, DType::f32, "B");
            Tensor tc = ctx.tensor({static_cast<std::int64_t>(nc)}, DType::f32, "C");
            Tensor tc2 = ctx.tensor({static_cast<std::int64_t>(nc)}, DType::f32, "C_clblast");
            ctx.write(ta, A);
            ctx.write(tb, B);

            ops::GemmDesc d;
            d.M = c.M;
            d.N = c.N;
            d.K = c.K;
            d.trans_a = c.ta;
            d.trans_b = c.tb;
            auto ours = [&] { ops::gemm(ctx, d, tc, nullptr, nullptr, ta, tb, nullptr, &params); };
            auto openblas = [&] {
                cblas_sgemm(CblasRowMajor, c.ta ? CblasTrans : CblasNoTrans,
                            c.tb ? CblasTrans : CblasNoTrans, c.M, c.N, c.K, 1.f, A.data(), a_cols,
                            B.data(), b_cols, 0.f, host_c.data(), c.N);
            };
            cl_command_queue queue = ctx.queue()();
            auto clblast_gemm = [&] {
                const clblast::StatusCode s = clblast::Gemm<float>(
                    clblast::Layout::kRowMajor,
                    c.ta ? clblast::Transpose::kYes : clblast::Transpose::kNo,
                    c.tb ? clblast::Transpose::kYes : clblast::Transpose::kNo, c.M, c.N, c.K, 1.f,
                    ta.mem(), ta.offset(), a_cols, tb.mem(), tb.offset(), b_cols, 0.f, tc2.mem(),
                    tc2.offset(), c.N, &queue);
                if (s != clblast::StatusCode::kSuccess)
                    throw Error("CLBlast Gemm failed with status " +
                                std::to_string(static_cast<int>(s)));
            };

            // Correctness first (also warms up kernel builds, CLBlast's included).
            openblas();
            ref = host_c;
            ours();
            clblast_gemm();
            ctx.finish();
            // CLBlast takes seconds per call at the larger sizes here: time it fewer times.
            const bench::Timing probe = bench::time_device(ctx, clblast_gemm, 0, 1);
            const int clb_reps =
                probe.median_ms > 300
                    ? std::max(1, std::min(opt.reps, static_cast<int>(1000 / probe.median_ms)))
                    : opt.reps;
            const int clb_warmup = probe.median_ms > 300 ? 0 : opt.warmup;
            const double err_ours = normalised_error(ctx.read<float>(tc), ref);
            const double err_clb = normalised_error(ctx.read<float>(tc2), ref);
            const double tol = 1e-5 * std::sqrt(static_cast<double>(c.K)) + 1e-6;
            if (err_ours > tol || err_clb > tol) {
                std::fprintf(stderr,
                             "result mismatch at %dx%dx%d: ours %.3g, CLBlast %.3g vs OpenBLAS "
                             "(tolerance %.3g); not timing it\n",
                             c.M, c.N, c.K, err_ours, err_clb, tol);
                return 2;
            }

            std::vector<double> t_ours, t_ob, t_clb;
            const bench::CpuSnapshot before = bench::cpu_snapshot();
            for (int r = 0; r < rounds; ++r) {
                const bench::Timing a = bench::time_device(ctx, ours, opt.warmup, opt.reps);
                const bench::Timing b = bench::time_host(openblas, opt.warmup, opt.reps);
                const bench::Timing e = bench::time_device(ctx, clblast_gemm, clb_warmup, clb_reps);
                t_ours.push_back(a.median_ms);
                t_ob.push_back(b.median_ms);
                t_clb.push_back(e.median_ms);
            }
            const double others = bench::others_percent(before, bench::cpu_snapshot());
            const double ms_ours = bench::median(t_ours), ms_ob = bench::median(t_ob),
                         ms_clb = bench::median(t_clb);
            const double flop = 2.0 * c.M * c.N * c.K;
            auto gf = [&](double ms) { return flop / (ms * 1e6); };
            const char* op = c.ta ? (c.tb ? "TT" : "TN") : (c.tb ? "NT" : "NN");
            std::printf("%-6s %5d %5d %5d %2s | %9.3f %7.1f | %9.3f %7.1f | %9.3f %7.1f | %8.2f "
                        "%8.2f | %5.0f%%\n",
                        c.what, c.M, c.N, c.K, op, ms_ours, gf(ms_ours), ms_ob, gf(ms_ob), ms_clb,
                        gf(ms_clb), ms_ob / ms_ours, ms_clb / ms_ours, others);
            std::fflush(stdout);
            const std::vector<std::string> key = {c.what, std::to_string(c.M), std::to_string(c.N),
                                                  std::to_string(c.K), op};
            auto row = [&](const char* impl, double ms) {
                std::vector<std::string> r = key;
                r.insert(r.end(), {impl, bench::fmt(ms, 4), bench::fmt(gf(ms), 2),
                                   bench::fmt(ms / ms_ours, 3), bench::fmt(others, 0)});
                csv.row(r);
            };
            row("ours", ms_ours);
            row("openblas", ms_ob);
            row("clblast", ms_clb);
        }
    } catch (const Error& e) {
        std::fprintf(stderr, "bench_gemm: %s\n", e.what());
        return 3;
    }
    return 0;
}
