// bench_gemm_tune: times GemmParams candidates on given shapes beside OpenBLAS, and with --search
// looks for this device's best parameters itself; --write FILE stores the winner as this
// device's entry of a tuning database (runtime/tuning_db.hpp), which the runtime reads through
// $GCRAY_TUNING_FILE or, once copied into runtime/tuning/devices.tuning, from the build.
// Every candidate's result is checked against OpenBLAS before it is timed; wrong candidates are
// reported, not timed. A candidate's score is the geometric mean over the shapes of
// OpenBLAS time / our time (fastest repetitions, or medians with --by-median), with OpenBLAS
// timed right after ours on each shape, so slow phases of a shared machine hit both alike.
// --profile prints the per-kernel split of each candidate.
#include "bench/support/bench_util.hpp"
#include "runtime/ops/gemm.hpp"
#include "runtime/ops/gemm_tuning.hpp"
#include "runtime/tunables.hpp"
#include "runtime/tuning_db.hpp"

#include <cblas.h>

#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

using namespace gcray;

namespace {

const char* kUsage =
    "usage: bench_gemm_tune [--shape MxNxK[:OP]]... [--search] [--write FILE] [--profile]\n"
    "                       [CANDIDATE]...\n"
    "  OP is NN (default), NT, TN or TT. A CANDIDATE is a comma-separated list of GemmParams\n"
    "  fields overriding the device defaults, e.g. mr=14,nv=2,group_m=8 or tiled=1,mwg=32;\n"
    "  'default' is the defaults themselves, 'builtin' the built-in table without tuning files.\n"
    "  Without candidates or --search, the defaults are timed.\n"
    "  --search: a staged search (tile shapes, then tile order and cache size, then packing and\n"
    "    work-group size, then a longer confirmation round of the leaders); a few minutes.\n"
    "    Without --shape it scores 1024^3 NN and the model's shapes (as bench_gemm has them).\n"
    "  --write FILE: adds or replaces this device's gemm entry in tuning database FILE (created\n"
    "    when missing) with the best candidate, atomically; use it with GCRAY_TUNING_FILE=FILE.\n"
    "  --exact-driver: key the written entry on this driver version too (default: any driver).\n"
    "  --margin PCT (default 3): a finalist must beat the starting parameters by this much in\n"
    "    the final rounds to replace them.\n"
    "  --by-median: score by median times (default: by the fastest repetition of each side,\n"
    "    which a busy shared machine disturbs least).\n";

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

ops::GemmParams parse_candidate(const std::string& spec, ops::GemmParams p,
                                const ops::GemmParams& builtin) {
    if (spec == "default")
        return p;
    if (spec == "builtin")
        return builtin;
    std::stringstream ss(spec);
    std::string item;
    while (std::getline(ss, item, ',')) {
        const std::size_t eq = item.find('=');
        if (eq == std::string::npos)
            throw InvalidArgument("bad candidate field '" + item + "' (want name=value)");
        int* field = ops::gemm_param_field(p, item.substr(0, eq));
        if (field == nullptr)
            throw InvalidArgument("unknown GemmParams field '" + item.substr(0, eq) + "'");
        *field = std::atoi(item.c_str() + eq + 1);
    }
    return p;
}

// The fields of p that differ from base, as a candidate spec ("default" when none do).
std::string describe(const ops::GemmParams& p, const ops::GemmParams& base) {
    ops::GemmParams b = base;
    std::string out;
    for (const auto& f : ops::gemm_param_fields(p)) {
        if (*ops::gemm_param_field(b, f.first) == f.second)
            continue;
        out += (out.empty() ? "" : ",") + f.first + "=" + std::to_string(f.second);
    }
    return out.empty() ? "default" : out;
}

bool same_params(const ops::GemmParams& a, const ops::GemmParams& b) {
    return ops::gemm_param_fields(a) == ops::gemm_param_fields(b);
}

double cpu_seconds() {
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
           1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

const char* op_name(const TuneShape& s) {
    return s.ta ? (s.tb ? "TT" : "TN") : (s.tb ? "NT" : "NN");
}

// One shape's inputs, device tensors and OpenBLAS reference, set up once for every candidate.
struct ShapeCase {
    TuneShape s{};
    ops::GemmDesc d;
    std::vector<float> A, B, ref;
    double ref_scale = 1, flop = 0;
    Tensor ta, tb, tc;
    int a_cols = 0, b_cols = 0;

    void openblas(std::vector<float>& out) const {
        cblas_sgemm(CblasRowMajor, s.ta ? CblasTrans : CblasNoTrans,
                    s.tb ? CblasTrans : CblasNoTrans, s.M, s.N, s.K, 1.f, A.data(), a_cols,
                    B.data(), b_cols, 0.f, out.data(), s.N);
    }
};

ShapeCase make_case(Context& ctx, const TuneShape& s) {
    ShapeCase c;
    c.s = s;
    c.a_cols = s.ta ? s.M : s.K;
    c.b_cols = s.tb ? s.K : s.N;
    const std::size_t na = static_cast<std::size_t>(s.M) * s.K;
    const std::size_t nb = static_cast<std::size_t>(s.K) * s.N;
    const std::size_t nc = static_cast<std::size_t>(s.M) * s.N;
    c.A = bench::random_floats(na, 1);
    c.B = bench::random_floats(nb, 2);
    c.ref.resize(nc);
    c.openblas(c.ref);
    for (float x : c.ref)
        c.ref_scale = std::max(c.ref_scale, static_cast<double>(std::fabs(x)));
    c.ta = ctx.tensor({static_cast<std::int64_t>(na)});
    c.tb = ctx.tensor({static_cast<std::int64_t>(nb)});
    c.tc = ctx.tensor({static_cast<std::int64_t>(nc)});
    ctx.write(c.ta, c.A);
    ctx.write(c.tb, c.B);
    c.d.M = s.M;
    c.d.N = s.N;
    c.d.K = s.K;
    c.d.trans_a = s.ta;
    c.d.trans_b = s.tb;
    c.flop = 2.0 * s.M * s.N * s.K;
    return c;
}

struct Measured {
    std::string spec;
    ops::GemmParams p;
    bool ok = false;
    std::string why;                     // when not ok
    std::vector<bench::Timing> ours, ob; // per shape
    std::vector<double> cpu_ms;          // per shape: process CPU time per call
    std::vector<double> ratios;          // per shape: OpenBLAS time / ours (as scored)
    double score = 0;                    // geometric mean of ratios over the shapes
    double median_score = 0;             // the same from median times
    double others = 0;                   // % of the machine others used meanwhile
    double ratio(std::size_t i) const { return ratios[i]; }
};

double geomean(const std::vector<double>& v) {
    double log_sum = 0;
    for (double x : v)
        log_sum += std::log(x);
    return std::exp(log_sum / static_cast<double>(v.size()));
}

struct Tuner {
    Context& ctx;
    std::vector<ShapeCase>& cases;
    const bench::BenchOptions& opt;
    bench::Csv& csv;
    bool profile = false;
    // Score from the fastest repetition of each side rather than the median: on a shared machine
    // a repetition is slowed by whoever else runs, OpenBLAS's lock-step threads more than
    // PoCL's work queue, and the minima are the closest either side gets to an idle machine.
    bool by_min = true;
    int candidates_timed = 0;

    // Checks p on every shape, then times it on every shape and OpenBLAS on every shape.
    Measured measure(const std::string& spec, const ops::GemmParams& p, int reps) {
        Measured m;
        m.spec = spec;
        m.p = p;
        try {
            ops::validate_gemm_params(p);
            for (ShapeCase& c : cases) {
                ops::gemm(ctx, c.d, c.tc, nullptr, nullptr, c.ta, c.tb, nullptr, &p);
                const std::vector<float> got = ctx.read<float>(c.tc);
                double err = 0;
                for (std::size_t i = 0; i < got.size(); ++i)
                    err = std::max(err, static_cast<double>(std::fabs(got[i] - c.ref[i])));
                err /= c.ref_scale;
                if (!(err <= 1e-5 * std::sqrt(static_cast<double>(c.s.K)) + 1e-6)) {
                    char buf[128];
                    std::snprintf(buf, sizeof(buf), "WRONG at %dx%dx%d %s: normalised error %.3g",
                                  c.s.M, c.s.N, c.s.K, op_name(c.s), err);
                    m.why = buf;
                    return m;
                }
            }
        } catch (const InvalidArgument& e) {
            m.why = std::string("rejected: ") + e.what();
            return m;
        } catch (const BuildError& e) {
            m.why = "does not build (" + std::to_string(e.log().size()) + " bytes of build log)";
            return m;
        }
        ++candidates_timed;
        const bench::CpuSnapshot before = bench::cpu_snapshot();
        // Each shape: ours, then OpenBLAS right after (so both see the same load), then a pause,
        // because OpenBLAS's idle threads spin for a while after a call and would take CPU from
        // the next timing of ours.
        std::vector<float> out;
        std::vector<double> median_ratios;
        for (ShapeCase& c : cases) {
            auto ours = [&] {
                ops::gemm(ctx, c.d, c.tc, nullptr, nullptr, c.ta, c.tb, nullptr, &p);
            };
            // Process CPU time per call as well as wall time: on a shared machine the wall time
            // includes time other programs ran, the CPU time mostly does not.
            const double cpu0 = cpu_seconds();
            m.ours.push_back(bench::time_device(ctx, ours, opt.warmup, reps));
            m.cpu_ms.push_back((cpu_seconds() - cpu0) * 1e3 /
                               static_cast<double>(opt.warmup + reps));
            out.resize(c.ref.size());
            m.ob.push_back(bench::time_host([&] { c.openblas(out); }, opt.warmup, reps));
            std::this_thread::sleep_for(std::chrono::milliseconds(150));
            const bench::Timing &a = m.ours.back(), &b = m.ob.back();
            m.ratios.push_back(by_min ? b.min_ms / a.min_ms : b.median_ms / a.median_ms);
            median_ratios.push_back(b.median_ms / a.median_ms);
        }
        m.others = bench::others_percent(before, bench::cpu_snapshot());
        m.score = geomean(m.ratios);
        m.median_score = geomean(median_ratios);
        m.ok = true;
        if (profile)
            print_profile(p);
        return m;
    }

    void print(const Measured& m) {
        if (!m.ok) {
            std::printf("%-44s %s\n", m.spec.c_str(), m.why.c_str());
            std::fflush(stdout);
            return;
        }
        if (cases.size() == 1) {
            const ShapeCase& c = cases[0];
            std::printf("%-36s %8.3f ms (min %8.3f, cpu %8.3f) %6.1f GF/s | OpenBLAS %8.3f ms "
                        "(min %8.3f) | ratio %.2f (of minima %.2f) | others %3.0f%%\n",
                        m.spec.c_str(), m.ours[0].median_ms, m.ours[0].min_ms, m.cpu_ms[0],
                        c.flop / (m.ours[0].median_ms * 1e6), m.ob[0].median_ms, m.ob[0].min_ms,
                        m.ob[0].median_ms / m.ours[0].median_ms, m.ob[0].min_ms / m.ours[0].min_ms,
                        m.others);
        } else {
            std::printf("%-44s score %.3f (of medians %.3f) |", m.spec.c_str(), m.score,
                        m.median_score);
            for (std::size_t i = 0; i < cases.size(); ++i)
                std::printf(" %.2f", m.ratio(i));
            std::printf(" | others %3.0f%%\n", m.others);
        }
        std::fflush(stdout);
        for (std::size_t i = 0; i < cases.size(); ++i) {
            const ShapeCase& c = cases[i];
            csv.row({std::to_string(c.s.M), std::to_string(c.s.N), std::to_string(c.s.K),
                     op_name(c.s), "\"" + m.spec + "\"", bench::fmt(m.ours[i].median_ms, 4),
                     bench::fmt(m.ours[i].min_ms, 4),
                     bench::fmt(c.flop / (m.ours[i].median_ms * 1e6), 2),
                     bench::fmt(m.ob[i].median_ms, 4), bench::fmt(m.ob[i].min_ms, 4),
                     bench::fmt(m.ob[i].median_ms / m.ours[i].median_ms, 3),
                     bench::fmt(m.ob[i].min_ms / m.ours[i].min_ms, 3), bench::fmt(m.others, 0)});
        }
    }

    void print_profile(const ops::GemmParams& p) {
        for (ShapeCase& c : cases) {
            ctx.profiler().clear();
            ctx.profiler().set_enabled(true);
            for (int r = 0; r < opt.reps; ++r)
                ops::gemm(ctx, c.d, c.tc, nullptr, nullptr, c.ta, c.tb, nullptr, &p);
            ctx.finish();
            ctx.profiler().collect();
            ctx.profiler().set_enabled(false);
            std::printf("    %dx%dx%d %s:\n", c.s.M, c.s.N, c.s.K, op_name(c.s));
            for (const KernelSummary& k : ctx.profiler().summary())
                std::printf("      %-22s median %8.3f ms\n", k.name.c_str(), k.median_ms);
            ctx.profiler().clear();
        }
    }
};

// Keeps the best `n` measured candidates (by score), skipping duplicates of the same params.
std::vector<Measured> leaders(const std::vector<Measured>& all, std::size_t n) {
    std::vector<Measured> ok;
    for (const Measured& m : all)
        if (m.ok && std::none_of(ok.begin(), ok.end(),
                                 [&](const Measured& o) { return same_params(o.p, m.p); }))
            ok.push_back(m);
    std::sort(ok.begin(), ok.end(),
              [](const Measured& a, const Measured& b) { return a.score > b.score; });
    if (ok.size() > n)
        ok.resize(n);
    return ok;
}

// Register tiles for gemm_reg that fit the vector register file: mr rows of nr / lanes
// accumulator registers, plus the B row and one broadcast register. The largest few mr per
// width: more rows reuse each loaded B vector more, but the tail tile of M wastes more.
std::vector<ops::GemmParams> tile_candidates(const ops::GemmParams& base, int registers,
                                             int lanes) {
    std::vector<ops::GemmParams> out;
    for (int per_row = 1; per_row <= 4; ++per_row) {
        const int mr_max = std::min(16, (registers - per_row - 1) / per_row);
        // One vector per row reloads nothing but B, which reuses each load least: two tries.
        for (int mr = mr_max, taken = 0; mr >= 2 && taken < (per_row == 1 ? 2 : 3);
             mr -= (per_row == 1 ? 4 : 1), ++taken) {
            ops::GemmParams p = base;
            p.mr = mr;
            p.vw = lanes;
            p.nv = per_row;
            out.push_back(p);
        }
    }
    return out;
}

struct SearchResult {
    Measured best;
    Measured start; // the device's parameters before the search, measured in the final round
};

SearchResult search_reg(Tuner& t, const ops::GemmParams& start, const DeviceInfo& dev,
                        double margin) {
    // AVX-512 CPUs have 32 vector registers of 16 floats; assume AVX2's 16 of 8 otherwise.
    const bool avx512 = dev.name.find("avx512") != std::string::npos;
    const int registers = avx512 ? 32 : 16, lanes = avx512 ? 16 : 8;
    const int reps = t.opt.reps;
    std::vector<Measured> all;
    auto run = [&](const ops::GemmParams& p) {
        for (const Measured& m : all)
            if (same_params(m.p, p))
                return;
        all.push_back(t.measure(describe(p, start), p, reps));
        t.print(all.back());
    };

    std::printf("# stage 1: register tiles (%d registers of %d floats)\n", registers, lanes);
    run(start);
    for (const ops::GemmParams& p : tile_candidates(start, registers, lanes))
        run(p);

    std::printf("# stage 2: tile order (group_m, l2_kib) for the best tiles\n");
    for (const Measured& lead : leaders(all, 3)) {
        for (int l2 : {256, 512, 2048}) {
            ops::GemmParams p = lead.p;
            p.group_m = 0;
            p.l2_kib = l2;
            run(p);
        }
        for (int g : {1, 4, 16, 4096}) {
            ops::GemmParams p = lead.p;
            p.group_m = g;
            run(p);
        }
    }

    std::printf("# stage 3: packing, vector width and work-group size for the best\n");
    const ops::GemmParams best3 = leaders(all, 1).at(0).p;
    {
        ops::GemmParams p = best3;
        p.pack_a = 1 - p.pack_a;
        run(p);
        p = best3;
        p.pack_t16 = 1 - p.pack_t16;
        run(p);
        // The same tile with twice (or half) the OpenCL vector width: LLVM splits or joins the
        // vectors itself, and which it schedules better varies.
        if (best3.nv % 2 == 0 && best3.vw * 2 <= 16) {
            p = best3;
            p.vw *= 2;
            p.nv /= 2;
            run(p);
        }
        if (best3.vw / 2 >= 4 && best3.nv * 2 <= 8) {
            p = best3;
            p.vw /= 2;
            p.nv *= 2;
            run(p);
        }
        for (int wg : {2, 4, 8}) {
            p = best3;
            p.wg = wg;
            run(p);
        }
    }

    const int rounds = 3;
    std::printf("# stage 4: the leaders again with %d reps, %d rounds, interleaved\n", reps * 2,
                rounds);
    std::vector<Measured> finalists = leaders(all, 3);
    if (std::none_of(finalists.begin(), finalists.end(),
                     [&](const Measured& m) { return same_params(m.p, start); }))
        finalists.push_back(t.measure(describe(start, start), start, reps));
    std::vector<std::vector<double>> scores(finalists.size());
    std::vector<Measured> last(finalists.size());
    for (int round = 0; round < rounds; ++round)
        for (std::size_t i = 0; i < finalists.size(); ++i) {
            last[i] = t.measure(finalists[i].spec, finalists[i].p, reps * 2);
            t.print(last[i]);
            scores[i].push_back(last[i].score);
        }
    std::size_t best = 0, start_at = 0;
    for (std::size_t i = 0; i < finalists.size(); ++i) {
        if (bench::median(scores[i]) > bench::median(scores[best]))
            best = i;
        if (same_params(finalists[i].p, start))
            start_at = i;
    }
    // A change must earn its place: on a busy machine round-to-round noise is several percent,
    // so a finalist that beats the starting parameters by less than `margin` keeps the start.
    const double best_score = bench::median(scores[best]);
    const double start_score = bench::median(scores[start_at]);
    if (best != start_at && best_score < start_score * (1 + margin)) {
        std::printf("# %s beat the start by %.1f%% only (margin %.0f%%): keeping the start\n",
                    finalists[best].spec.c_str(), 100 * (best_score / start_score - 1),
                    100 * margin);
        best = start_at;
    }
    SearchResult r{last[best], last[start_at]};
    r.best.score = bench::median(scores[best]);
    r.start.score = start_score;
    return r;
}

SearchResult search_tiled(Tuner& t, const ops::GemmParams& start) {
    std::vector<Measured> all;
    auto run = [&](const ops::GemmParams& p) {
        all.push_back(t.measure(describe(p, start), p, t.opt.reps));
        t.print(all.back());
    };
    std::printf("# tiled path: work-group tiles x K slices x work-item grids\n");
    run(start);
    for (int wgt : {32, 64, 128})
        for (int kwg : {8, 16, 32})
            for (int dimc : {8, 16}) {
                ops::GemmParams p = start;
                p.mwg = p.nwg = wgt;
                p.kwg = kwg;
                p.mdimc = p.ndimc = dimc;
                if (wgt / dimc > 8 || same_params(p, start))
                    continue; // more than 8 x 8 accumulators per work-item spill
                run(p);
            }
    const std::vector<Measured> lead = leaders(all, 1);
    if (lead.empty())
        throw Error("no tiled candidate passed its check");
    return {lead[0], all[0]};
}

std::string utc_date() {
    const std::time_t now = std::time(nullptr);
    char buf[32];
    std::strftime(buf, sizeof(buf), "%Y-%m-%d", std::gmtime(&now));
    return buf;
}

void write_entry(const std::string& path, const DeviceInfo& dev, bool exact_driver, bool by_min,
                 const SearchResult& r, const std::vector<ShapeCase>& cases) {
    std::ifstream probe(path);
    TuningDb db = probe.good() ? TuningDb::load(path) : TuningDb();
    TuningEntry e;
    e.op = "gemm";
    e.vendor = vendor_family(dev);
    e.device = dev.name;
    e.driver = exact_driver ? dev.driver_version : "*";
    e.fields = ops::gemm_param_fields(r.best.p);

    std::vector<std::string> notes;
    const char* threads = std::getenv("POCL_MAX_PTHREAD_COUNT");
    const std::string cpu = bench::host_cpu();
    notes.push_back(utc_date() + " by bench_gemm_tune on " + dev.name +
                    (cpu.empty() ? "" : " (host CPU " + cpu + ")") + ", driver " +
                    dev.driver_version + ", " + std::to_string(dev.compute_units) + " CU" +
                    (threads ? std::string(", POCL_MAX_PTHREAD_COUNT=") + threads : "") +
                    ", OpenBLAS " + std::to_string(openblas_get_num_threads()) + " threads");
    char buf[160];
    std::snprintf(
        buf, sizeof(buf), "geomean ratio vs OpenBLAS (its time / ours, %s) %.3f (before: %.3f, %s)",
        by_min ? "fastest reps" : "medians", r.best.score, r.start.score, r.start.spec.c_str());
    notes.push_back(buf);
    std::string per_shape = "per shape:";
    for (std::size_t i = 0; i < cases.size() && i < r.best.ours.size(); ++i) {
        std::snprintf(buf, sizeof(buf), " %dx%dx%d%s %.2f", cases[i].s.M, cases[i].s.N,
                      cases[i].s.K, op_name(cases[i].s), r.best.ratio(i));
        per_shape += buf;
    }
    notes.push_back(per_shape);
    std::snprintf(buf, sizeof(buf), "others used %.0f%% of the machine during the final timing",
                  r.best.others);
    notes.push_back(buf);
    db.upsert(e, notes);
    write_file_atomically(path, db.text());
    std::printf("# wrote %s: %s\n", path.c_str(), format_tuning_entry(e).c_str());
}

} // namespace

int main(int argc, char** argv) {
    bench::BenchOptions opt = bench::parse_options(argc, argv, kUsage);
    std::vector<TuneShape> shapes;
    std::vector<std::string> specs;
    bool profile = false, search = false, exact_driver = false, by_median = false;
    double margin = 0.03;
    std::string write_path;
    try {
        for (std::size_t i = 0; i < opt.rest.size(); ++i) {
            if (opt.rest[i] == "--shape" && i + 1 < opt.rest.size())
                shapes.push_back(parse_shape(opt.rest[++i]));
            else if (opt.rest[i] == "--profile")
                profile = true;
            else if (opt.rest[i] == "--search")
                search = true;
            else if (opt.rest[i] == "--margin" && i + 1 < opt.rest.size())
                margin = std::atof(opt.rest[++i].c_str()) / 100;
            else if (opt.rest[i] == "--by-median")
                by_median = true;
            else if (opt.rest[i] == "--exact-driver")
                exact_driver = true;
            else if (opt.rest[i] == "--write" && i + 1 < opt.rest.size())
                write_path = opt.rest[++i];
            else if (opt.rest[i].rfind("--", 0) == 0) {
                std::fprintf(stderr, "unknown option '%s'\n%s", opt.rest[i].c_str(), kUsage);
                return 1;
            } else
                specs.push_back(opt.rest[i]);
        }
        if (shapes.empty() && search && !opt.quick)
            // 1024^3 and the model's shapes, as bench_gemm has them.
            shapes = {{1024, 1024, 1024, false, false}, {512, 384, 128, false, false},
                      {2048, 128, 384, false, false},   {1024, 768, 256, false, false},
                      {256, 256, 256, false, true},     {2048, 512, 128, false, false},
                      {2048, 384, 384, false, true},    {2048, 384, 384, true, false},
                      {512, 768, 768, false, true},     {768, 768, 512, true, false}};
        if (shapes.empty())
            shapes.push_back({1024, 1024, 1024, false, false});
        if (specs.empty())
            specs.push_back("default");

        Context ctx(opt.device);
        bench::print_banner(ctx, "GEMM tuner");
        const DeviceInfo& dev = ctx.device();
        const ops::GemmParams defaults = ops::gemm_default_params(dev);
        const ops::GemmParams builtin = ops::gemm_builtin_params(dev);
        std::printf("# defaults from %s: %s\n", ops::gemm_params_origin(dev).c_str(),
                    format_tuning_entry({"gemm", vendor_family(dev), dev.name, "*",
                                         ops::gemm_param_fields(defaults), ""})
                        .c_str());
        std::printf("# shapes:");
        for (const TuneShape& s : shapes)
            std::printf(" %dx%dx%d%s", s.M, s.N, s.K, op_name(s));
        std::printf("\n");
        bench::Csv csv(
            opt.csv, "M,N,K,op,candidate,median_ms,min_ms,gflops,openblas_ms,openblas_min_ms,ratio,"
                     "ratio_of_minima,others_pct");
        std::vector<ShapeCase> cases;
        for (const TuneShape& s : shapes)
            cases.push_back(make_case(ctx, s));
        Tuner tuner{ctx, cases, opt, csv, profile, !by_median};

        const auto t0 = std::chrono::steady_clock::now();
        SearchResult result;
        if (search) {
            result = defaults.tiled ? search_tiled(tuner, defaults)
                                    : search_reg(tuner, defaults, dev, margin);
        } else {
            std::vector<Measured> all;
            for (const std::string& spec : specs) {
                ops::GemmParams p;
                try {
                    p = parse_candidate(spec, defaults, builtin);
                } catch (const InvalidArgument& e) {
                    std::printf("%-44s rejected: %s\n", spec.c_str(), e.what());
                    continue;
                }
                all.push_back(tuner.measure(spec, p, opt.reps));
                tuner.print(all.back());
                if (all.back().ok && (!result.start.ok || same_params(p, defaults)))
                    result.start = all.back();
            }
            const std::vector<Measured> lead = leaders(all, 1);
            if (!lead.empty())
                result.best = lead[0];
        }
        const double minutes =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / 60;
        if (result.best.ok) {
            std::printf("# best (%d candidates timed, %.1f min): %s, score %.3f (start %.3f)\n",
                        tuner.candidates_timed, minutes, result.best.spec.c_str(),
                        result.best.score, result.start.score);
            std::printf("#   as entry: %s\n",
                        format_tuning_entry({"gemm", vendor_family(dev), dev.name, "*",
                                             ops::gemm_param_fields(result.best.p), ""})
                            .c_str());
        }
        if (!write_path.empty()) {
            if (!result.best.ok)
                throw Error("no candidate passed its check; nothing written to " + write_path);
            write_entry(write_path, dev, exact_driver, !by_median, result, cases);
        }
    } catch (const Error& e) {
        std::fprintf(stderr, "bench_gemm_tune: %s\n", e.what());
        return 3;
    }
    return 0;
}
