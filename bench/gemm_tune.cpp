// bench_gemm_tune: times GemmParams candidates on given shapes beside OpenBLAS. Every candidate's
// result is checked against OpenBLAS before it is timed; wrong candidates are reported, not timed.
// --profile prints the per-kernel split (packing vs compute) of each candidate.
#include "bench/support/bench_util.hpp"
#include "runtime/ops/gemm.hpp"

#include <cblas.h>

#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

using namespace gcray;

namespace {

const char* kUsage =
    "usage: bench_gemm_tune [--shape MxNxK[:OP]]... [--profile] [CANDIDATE]...\n"
    "  OP is NN (default), NT, TN or TT. A CANDIDATE is a comma-separated list of GemmParams\n"
    "  fields overriding the device defaults, e.g. mr=14,nv=2,group_m=8 or tiled=1,mwg=32;\n"
    "  'default' is the defaults themselves. Without candidates, the defaults are timed.\n";

struct TuneShape {
    int M, N, K;
    bool ta, tb;
};

TuneShape parse_shape(const std::string& s) {
    TuneShape sh{0, 0, 0, false, false};
    char op[3] = "NN";
    if (std::sscanf(s.c_str(), "%dx%dx%d:%2s", &sh.M, &sh.N, &sh.K, op) < 3)
        throw InvalidArgument("bad --shape '" + s + "' (want MxNxK[:OP])");
    sh.ta = op[0] == 'T';
    sh.tb = op[1] == 'T';
    return sh;
}

ops::GemmParams parse_candidate(const std::string& spec, ops::GemmParams p) {
    if (spec == "default")
        return p;
    std::stringstream ss(spec);
    std::string item;
    while (std::getline(ss, item, ',')) {
        const std::size_t eq = item.find('=');
        if (eq == std::string::npos)
            throw InvalidArgument("bad candidate field '" + item + "' (want name=value)");
        const std::string k = item.substr(0, eq);
        const int v = std::atoi(item.c_str() + eq + 1);
        int* field = k == "tiled"      ? &p.tiled
                     : k == "mr"       ? &p.mr
                     : k == "vw"       ? &p.vw
                     : k == "nv"       ? &p.nv
                     : k == "pack_t16" ? &p.pack_t16
                     : k == "wg"       ? &p.wg
                     : k == "group_m"  ? &p.group_m
                     : k == "l2_kib"   ? &p.l2_kib
                     : k == "pack_a"   ? &p.pack_a
                     : k == "mwg"      ? &p.mwg
                     : k == "nwg"      ? &p.nwg
                     : k == "kwg"      ? &p.kwg
                     : k == "mdimc"    ? &p.mdimc
                     : k == "ndimc"    ? &p.ndimc
                                       : nullptr;
        if (field == nullptr)
            throw InvalidArgument("unknown GemmParams field '" + k + "'");
        *field = v;
    }
    return p;
}

double cpu_seconds() {
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
           1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

} // namespace

int main(int argc, char** argv) {
    bench::BenchOptions opt = bench::parse_options(argc, argv, kUsage);
    std::vector<TuneShape> shapes;
    std::vector<std::string> specs;
    bool profile = false;
    try {
        for (std::size_t i = 0; i < opt.rest.size(); ++i) {
            if (opt.rest[i] == "--shape" && i + 1 < opt.rest.size())
                shapes.push_back(parse_shape(opt.rest[++i]));
            else if (opt.rest[i] == "--profile")
                profile = true;
            else
                specs.push_back(opt.rest[i]);
        }
        if (shapes.empty())
            shapes.push_back({1024, 1024, 1024, false, false});
        if (specs.empty())
            specs.push_back("default");

        Context ctx(opt.device);
        bench::print_banner(ctx, "GEMM tuner");
        const ops::GemmParams defaults = ops::gemm_default_params(ctx.device());
        bench::Csv csv(opt.csv, "M,N,K,op,candidate,median_ms,min_ms,gflops,openblas_ms,ratio");
        for (const TuneShape& s : shapes) {
            const int a_cols = s.ta ? s.M : s.K, b_cols = s.tb ? s.K : s.N;
            const std::size_t na = static_cast<std::size_t>(s.M) * s.K;
            const std::size_t nb = static_cast<std::size_t>(s.K) * s.N;
            const std::size_t nc = static_cast<std::size_t>(s.M) * s.N;
            const auto A = bench::random_floats(na, 1), B = bench::random_floats(nb, 2);
            std::vector<float> ref(nc);
            auto openblas = [&] {
                cblas_sgemm(CblasRowMajor, s.ta ? CblasTrans : CblasNoTrans,
                            s.tb ? CblasTrans : CblasNoTrans, s.M, s.N, s.K, 1.f, A.data(), a_cols,
                            B.data(), b_cols, 0.f, ref.data(), s.N);
            };
            openblas();
            double ref_scale = 1;
            for (float x : ref)
                ref_scale = std::max(ref_scale, static_cast<double>(std::fabs(x)));
            Tensor ta = ctx.tensor({static_cast<std::int64_t>(na)});
            Tensor tb = ctx.tensor({static_cast<std::int64_t>(nb)});
            Tensor tc = ctx.tensor({static_cast<std::int64_t>(nc)});
            ctx.write(ta, A);
            ctx.write(tb, B);
            ops::GemmDesc d;
            d.M = s.M;
            d.N = s.N;
            d.K = s.K;
            d.trans_a = s.ta;
            d.trans_b = s.tb;
            const char* op = s.ta ? (s.tb ? "TT" : "TN") : (s.tb ? "NT" : "NN");
            const double flop = 2.0 * s.M * s.N * s.K;
            std::printf("## %dx%dx%d %s\n", s.M, s.N, s.K, op);
            for (const std::string& spec : specs) {
                ops::GemmParams p;
                try {
                    p = parse_candidate(spec, defaults);
                    ops::validate_gemm_params(p);
                    ops::gemm(ctx, d, ta, tb, tc, nullptr, nullptr, p);
                } catch (const InvalidArgument& e) {
                    std::printf("%-40s rejected: %s\n", spec.c_str(), e.what());
                    continue;
                }
                const std::vector<float> got = ctx.read<float>(tc);
                double err = 0;
                for (std::size_t i = 0; i < nc; ++i)
                    err = std::max(err, static_cast<double>(std::fabs(got[i] - ref[i])));
                err /= ref_scale;
                if (!(err <= 1e-5 * std::sqrt(static_cast<double>(s.K)) + 1e-6)) {
                    std::printf("%-40s WRONG: normalised error %.3g\n", spec.c_str(), err);
                    continue;
                }
                auto ours = [&] { ops::gemm(ctx, d, ta, tb, tc, nullptr, nullptr, p); };
                const bench::Timing tob = bench::time_host(openblas, opt.warmup, opt.reps);
                // OpenBLAS's idle threads spin for a while after a call; let them go to sleep.
                std::this_thread::sleep_for(std::chrono::milliseconds(200));
                // Process CPU time per call as well as wall time: on a shared machine the wall
                // time includes time other programs ran, the CPU time mostly does not.
                const double cpu0 = cpu_seconds();
                const bench::Timing t = bench::time_device(ctx, ours, opt.warmup, opt.reps);
                const double cpu_ms =
                    (cpu_seconds() - cpu0) * 1e3 / static_cast<double>(opt.warmup + opt.reps);
                std::printf("%-32s %8.3f ms (min %8.3f, cpu %8.3f) %6.1f GF/s | OpenBLAS %8.3f ms "
                            "(min %8.3f) | ratio %.2f (of minima %.2f)\n",
                            spec.c_str(), t.median_ms, t.min_ms, cpu_ms, flop / (t.median_ms * 1e6),
                            tob.median_ms, tob.min_ms, tob.median_ms / t.median_ms,
                            tob.min_ms / t.min_ms);
                csv.row({std::to_string(s.M), std::to_string(s.N), std::to_string(s.K), op,
                         "\"" + spec + "\"", bench::fmt(t.median_ms, 4), bench::fmt(t.min_ms, 4),
                         bench::fmt(flop / (t.median_ms * 1e6), 2), bench::fmt(tob.median_ms, 4),
                         bench::fmt(tob.median_ms / t.median_ms, 3)});
                if (profile) {
                    ctx.profiler().clear();
                    ctx.profiler().set_enabled(true);
                    for (int r = 0; r < opt.reps; ++r)
                        ours();
                    ctx.finish();
                    ctx.profiler().collect();
                    ctx.profiler().set_enabled(false);
                    for (const KernelSummary& k : ctx.profiler().summary())
                        std::printf("    %-22s median %8.3f ms\n", k.name.c_str(), k.median_ms);
                    ctx.profiler().clear();
                }
                std::fflush(stdout);
            }
        }
    } catch (const Error& e) {
        std::fprintf(stderr, "bench_gemm_tune: %s\n", e.what());
        return 3;
    }
    return 0;
}
