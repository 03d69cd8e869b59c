// Implementation of the shared bench helpers.
#include "bench/support/bench_util.hpp"

#include <algorithm>
#include <cerrno>
#include <chrono>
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

void print_banner(const Context& ctx, const char* what) {
    std::printf("# %s\n# device: %s\n", what, ctx.device().summary().c_str());
    if (const char* t = std::getenv("POCL_MAX_PTHREAD_COUNT"))
        std::printf("# POCL_MAX_PTHREAD_COUNT=%s\n", t);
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
