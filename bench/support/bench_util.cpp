// Implementation of the shared bench helpers.
#include "bench/support/bench_util.hpp"

#include <cblas.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <random>
#include <string>
#include <sys/resource.h>
#include <thread>
#include <unistd.h>

namespace gcray::bench {

BenchOptions parse_options(int argc, char** argv, const char* usage) {
    BenchOptions o;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        auto value = [&](const char* name) -> std::string {
            if (i + 1 >= argc) {
                std::fprintf(stderr, "%s needs a value\n%s", name, usage);
                std::exit(1);
            }
            return argv[++i];
        };
        if (a == "--help" || a == "-h") {
            std::printf("%s", usage);
            std::printf("common options: --device SEL  --csv FILE  --reps N (default 10)  "
                        "--warmup N (default 2)  --quick\n");
            std::exit(0);
        } else if (a == "--device") {
            o.device = value("--device");
        } else if (a == "--csv") {
            o.csv = value("--csv");
        } else if (a == "--reps") {
            o.reps = std::max(1, std::atoi(value("--reps").c_str()));
        } else if (a == "--warmup") {
            o.warmup = std::max(0, std::atoi(value("--warmup").c_str()));
        } else if (a == "--quick") {
            o.quick = true;
        } else {
            o.rest.push_back(a);
        }
    }
    return o;
}

static Timing summarise(std::vector<double> ms) {
    std::sort(ms.begin(), ms.end());
    Timing t;
    t.reps = static_cast<int>(ms.size());
    const std::size_t n = ms.size();
    t.median_ms = n % 2 ? ms[n / 2] : 0.5 * (ms[n / 2 - 1] + ms[n / 2]);
    t.min_ms = ms.front();
    t.max_ms = ms.back();
    return t;
}

Timing time_host(const std::function<void()>& fn, int warmup, int reps) {
    for (int i = 0; i < warmup; ++i)
        fn();
    std::vector<double> ms;
    for (int i = 0; i < reps; ++i) {
        const auto t0 = std::chrono::steady_clock::now();
        fn();
        const auto t1 = std::chrono::steady_clock::now();
        ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    }
    return summarise(ms);
}

Timing time_device(Context& ctx, const std::function<void()>& fn, int warmup, int reps) {
    ctx.finish();
    return time_host(
        [&] {
            fn();
            ctx.finish();
        },
        warmup, reps);
}

static int g_host_threads = 1;

static int online_cpus() {
    return static_cast<int>(std::max(1L, sysconf(_SC_NPROCESSORS_ONLN)));
}

HostThreads match_host_threads(const Context& ctx) {
    HostThreads t;
    const DeviceInfo& d = ctx.device();
    const char* pocl = std::getenv("POCL_MAX_PTHREAD_COUNT");
    const int from_env = pocl ? std::atoi(pocl) : 0;
    if (d.is_pocl() && from_env > 0) {
        t.count = from_env;
        t.source = std::string("POCL_MAX_PTHREAD_COUNT=") + pocl;
    } else {
        // A GPU's compute units are not host cores: no more threads than the host has.
        t.count = std::max(1, std::min(static_cast<int>(d.compute_units), online_cpus()));
        t.source =
            std::to_string(d.compute_units) + " compute units" +
            (static_cast<int>(d.compute_units) > t.count ? ", capped at the online CPUs" : "");
    }
    openblas_set_num_threads(t.count);
    t.openblas = openblas_get_num_threads();
    g_host_threads = t.count;
    return t;
}

int host_threads() {
    return g_host_threads;
}

void parallel_ranges(std::size_t n,
                     const std::function<void(int, std::size_t, std::size_t)>& body) {
    const auto threads = static_cast<std::size_t>(std::max(1, g_host_threads));
    if (threads == 1 || n < threads) {
        body(0, 0, n);
        return;
    }
    std::vector<std::thread> pool;
    for (std::size_t t = 1; t < threads; ++t)
        pool.emplace_back(
            [&, t] { body(static_cast<int>(t), t * n / threads, (t + 1) * n / threads); });
    body(0, 0, n / threads);
    for (std::thread& th : pool)
        th.join();
}

void parallel_for(std::size_t n, const std::function<void(std::size_t, std::size_t)>& body) {
    parallel_ranges(n, [&](int, std::size_t begin, std::size_t end) { body(begin, end); });
}

std::string host_cpu() {
    std::ifstream in("/proc/cpuinfo");
    std::string line;
    while (std::getline(in, line))
        if (line.rfind("model name", 0) == 0) {
            const std::size_t colon = line.find(':');
            if (colon != std::string::npos && colon + 2 <= line.size())
                return line.substr(colon + 2);
        }
    return "";
}

void print_banner(const Context& ctx, const char* what) {
    const HostThreads t = match_host_threads(ctx);
    const std::string cpu = host_cpu();
    std::printf("# %s\n# device: %s\n", what, ctx.device().summary().c_str());
    std::printf("# host CPU: %s, %d online CPUs\n", cpu.empty() ? "unknown" : cpu.c_str(),
                online_cpus());
    std::printf("# threads: host peers %d (from %s), OpenBLAS %d (%s)", t.count, t.source.c_str(),
                t.openblas, openblas_get_config());
    if (const char* ob = std::getenv("OPENBLAS_NUM_THREADS"))
        if (std::atoi(ob) != t.count)
            std::printf(" (OPENBLAS_NUM_THREADS=%s overridden)", ob);
    if (t.openblas != t.count)
        std::printf(" -- OpenBLAS did not take %d threads: host rows are not comparable", t.count);
    std::printf("\n# caches: %s\n", describe_caches().c_str());
    std::fflush(stdout);
}

template <class Ref>
static Check check_close_impl(const float* got, const Ref* ref, std::size_t n, double atol,
                              double rtol) {
    Check c;
    c.n = n;
    for (std::size_t i = 0; i < n; ++i) {
        const double g = got[i], r = static_cast<double>(ref[i]);
        const double diff = std::fabs(g - r);
        const double tol = atol + rtol * std::fabs(r);
        // NaN compares false: a NaN result, or an inf where the reference is finite, fails.
        const bool pass = diff <= tol || (g == r);
        const double ratio = pass ? (tol > 0 ? diff / tol : 0.0) : INFINITY;
        if (std::isfinite(diff))
            c.max_abs = std::max(c.max_abs, diff);
        else if (!pass)
            c.max_abs = INFINITY;
        if (ratio > c.worst) {
            c.worst = ratio;
            c.worst_at = i;
        }
        if (!pass) {
            if (c.bad == 0) {
                c.first_bad = i;
                c.got_at_first = g;
                c.ref_at_first = r;
            }
            ++c.bad;
        }
    }
    return c;
}

Check check_close(const float* got, const double* ref, std::size_t n, double atol, double rtol) {
    return check_close_impl(got, ref, n, atol, rtol);
}
Check check_close(const float* got, const float* ref, std::size_t n, double atol, double rtol) {
    return check_close_impl(got, ref, n, atol, rtol);
}

Check worse(const Check& a, const Check& b) {
    if (a.bad != b.bad)
        return a.bad > b.bad ? a : b;
    return a.worst >= b.worst ? a : b;
}

std::string Check::describe() const {
    char buf[256];
    if (ok())
        std::snprintf(buf, sizeof(buf), "max|diff| %.2e, worst %.2f of tolerance", max_abs, worst);
    else
        std::snprintf(buf, sizeof(buf),
                      "%zu of %zu outside tolerance, max|diff| %.2e; first at %zu: %.7g vs "
                      "reference %.7g",
                      bad, n, max_abs, first_bad, got_at_first, ref_at_first);
    return buf;
}

static std::string read_line(const std::string& path) {
    std::ifstream in(path);
    std::string s;
    std::getline(in, s);
    return s;
}

// CPUs in a list like "0-1,4,6-7".
static int count_cpus(const std::string& list) {
    int n = 0;
    std::size_t pos = 0;
    while (pos < list.size()) {
        const std::size_t comma = std::min(list.find(',', pos), list.size());
        const std::string part = list.substr(pos, comma - pos);
        const std::size_t dash = part.find('-');
        n += dash == std::string::npos
                 ? 1
                 : std::atoi(part.substr(dash + 1).c_str()) - std::atoi(part.c_str()) + 1;
        pos = comma + 1;
    }
    return std::max(1, n);
}

const std::vector<CacheLevel>& data_caches() {
    static const std::vector<CacheLevel> caches = [] {
        std::vector<CacheLevel> v;
        for (int i = 0; i < 16; ++i) {
            const std::string dir = "/sys/devices/system/cpu/cpu0/cache/index" + std::to_string(i);
            const std::string level = read_line(dir + "/level");
            if (level.empty())
                break;
            const std::string type = read_line(dir + "/type");
            if (type != "Data" && type != "Unified")
                continue;
            const std::string size = read_line(dir + "/size"); // "512K", "8192K", "32M"
            double bytes = std::atof(size.c_str());
            if (!size.empty() && (size.back() == 'K' || size.back() == 'k'))
                bytes *= 1024;
            else if (!size.empty() && size.back() == 'M')
                bytes *= 1024 * 1024;
            CacheLevel c;
            c.level = std::atoi(level.c_str());
            c.bytes = static_cast<std::size_t>(bytes);
            c.shared_by = count_cpus(read_line(dir + "/shared_cpu_list"));
            v.push_back(c);
        }
        return v;
    }();
    return caches;
}

// Instances of a cache the host threads reach: one per shared_by CPUs, at least one.
static std::size_t instances(const CacheLevel& c) {
    const int cpus = std::min(std::max(1, g_host_threads), online_cpus());
    return static_cast<std::size_t>((cpus + c.shared_by - 1) / c.shared_by);
}

std::string bytes_text(double bytes) {
    char buf[32];
    if (bytes >= 1024.0 * 1024 * 1024)
        std::snprintf(buf, sizeof(buf), "%.1f GiB", bytes / (1024.0 * 1024 * 1024));
    else if (bytes >= 1024.0 * 1024)
        std::snprintf(buf, sizeof(buf), "%.1f MiB", bytes / (1024.0 * 1024));
    else if (bytes >= 1024.0)
        std::snprintf(buf, sizeof(buf), "%.0f KiB", bytes / 1024.0);
    else
        std::snprintf(buf, sizeof(buf), "%.0f B", bytes);
    return buf;
}

std::string describe_caches() {
    std::string s;
    for (const CacheLevel& c : data_caches())
        s += (s.empty() ? "" : ", ") + std::string("L") + std::to_string(c.level) +
             (c.level == 1 ? "d " : " ") + bytes_text(static_cast<double>(c.bytes)) + " x" +
             std::to_string(instances(c));
    return s.empty() ? "unknown" : s + " (per instance x instances the host threads reach)";
}

std::string fits_in(std::size_t bytes) {
    const std::vector<CacheLevel>& caches = data_caches();
    if (caches.empty())
        return "?";
    for (const CacheLevel& c : caches)
        if (bytes <= c.bytes * instances(c))
            return "L" + std::to_string(c.level);
    return "DRAM";
}

Csv::Csv(const std::string& path, const std::string& header) {
    if (path.empty())
        return;
    file_ = std::fopen(path.c_str(), "a+");
    if (file_ == nullptr) {
        std::fprintf(stderr, "cannot open CSV file '%s': %s\n", path.c_str(), std::strerror(errno));
        std::exit(2);
    }
    std::fseek(file_, 0, SEEK_END);
    if (std::ftell(file_) == 0)
        std::fprintf(file_, "%s\n", header.c_str());
}

Csv::~Csv() {
    if (file_ != nullptr)
        std::fclose(file_);
}

void Csv::row(const std::vector<std::string>& cells) {
    if (file_ == nullptr)
        return;
    for (std::size_t i = 0; i < cells.size(); ++i)
        std::fprintf(file_, "%s%s", i ? "," : "", cells[i].c_str());
    std::fprintf(file_, "\n");
    std::fflush(file_);
}

std::string fmt(double v, int precision) {
    char buf[64];
    std::snprintf(buf, sizeof(buf), "%.*f", precision, v);
    return buf;
}

std::vector<float> random_floats(std::size_t n, unsigned seed, float lo, float hi) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(lo, hi);
    std::vector<float> v(n);
    for (float& x : v)
        x = u(rng);
    return v;
}

double median(std::vector<double> v) {
    if (v.empty())
        return 0;
    std::sort(v.begin(), v.end());
    const std::size_t n = v.size();
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

CpuSnapshot cpu_snapshot() {
    CpuSnapshot c;
    if (std::FILE* f = std::fopen("/proc/stat", "r")) {
        unsigned long long v[8] = {};
        // user nice system idle iowait irq softirq steal: busy excludes idle and iowait.
        if (std::fscanf(f, "cpu %llu %llu %llu %llu %llu %llu %llu %llu", &v[0], &v[1], &v[2],
                        &v[3], &v[4], &v[5], &v[6], &v[7]) == 8)
            c.machine_busy_s = static_cast<double>(v[0] + v[1] + v[2] + v[5] + v[6] + v[7]) /
                               static_cast<double>(sysconf(_SC_CLK_TCK));
        std::fclose(f);
    }
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    c.self_s = static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
               1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
    c.wall_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
    return c;
}

double others_percent(const CpuSnapshot& a, const CpuSnapshot& b) {
    const double cpus = static_cast<double>(std::max(1L, sysconf(_SC_NPROCESSORS_ONLN)));
    const double others = (b.machine_busy_s - a.machine_busy_s) - (b.self_s - a.self_s);
    const double wall = b.wall_s - a.wall_s;
    return wall > 0 ? std::max(0.0, 100.0 * others / (wall * cpus)) : 0.0;
}

CacheSizes cache_sizes() {
    CacheSizes c;
    for (int i = 0; i < 8; ++i) {
        const std::string dir =
            "/sys/devices/system/cpu/cpu0/cache/index" + std::to_string(i) + "/";
        std::ifstream level(dir + "level"), type(dir + "type"), size(dir + "size");
        int lv = 0;
        std::string ty, sz;
        if (!(level >> lv) || !(type >> ty) || !(size >> sz))
            continue;
        long bytes = std::atol(sz.c_str());
        if (!sz.empty() && (sz.back() == 'K' || sz.back() == 'k'))
            bytes *= 1024;
        else if (!sz.empty() && (sz.back() == 'M' || sz.back() == 'm'))
            bytes *= 1024 * 1024;
        if (lv == 1 && ty == "Data")
            c.l1d = bytes;
        else if (lv == 2 && ty != "Instruction")
            c.l2 = bytes;
        else if (lv == 3)
            c.l3 = bytes;
    }
    return c;
}

const char* residency(double bytes, const CacheSizes& c) {
    if (c.l1d > 0 && bytes <= static_cast<double>(c.l1d))
        return "L1";
    if (c.l2 > 0 && bytes <= static_cast<double>(c.l2))
        return "L2";
    if (c.l3 > 0 && bytes <= static_cast<double>(c.l3))
        return "L3";
    return "DRAM";
}

std::string cache_summary(const CacheSizes& c) {
    return "L1d " + std::to_string(c.l1d / 1024) + "K, L2 " + std::to_string(c.l2 / 1024) +
           "K, L3 " + std::to_string(c.l3 / 1024) + "K (cpu0)";
}

int device_threads() {
    if (const char* t = std::getenv("POCL_MAX_PTHREAD_COUNT")) {
        const int n = std::atoi(t);
        if (n > 0)
            return n;
    }
    const unsigned hw = std::thread::hardware_concurrency();
    return hw > 0 ? static_cast<int>(hw) : 1;
}

} // namespace gcray::bench
