// Shared pieces of the bench/ programs: command-line options, median timing of host and device
// work, the device banner, and CSV output.
#pragma once

#include "runtime/context.hpp"

#include <cstdio>
#include <functional>
#include <string>
#include <vector>

namespace gcray::bench {

struct BenchOptions {
    std::string device;            // --device SEL (or $GCRAY_DEVICE)
    std::string csv;               // --csv FILE: append rows there too
    int reps = 10;                 // --reps N: timed repetitions (median reported)
    int warmup = 2;                // --warmup N
    bool quick = false;            // --quick: fewer shapes, for smoke runs
    std::vector<std::string> rest; // options the program handles itself
};

// Parses the common options; prints `usage` and exits 0 on --help (programs, not the library).
BenchOptions parse_options(int argc, char** argv, const char* usage);

struct Timing {
    double median_ms = 0, min_ms = 0, max_ms = 0;
    int reps = 0;
};

// Wall-clock timing of fn, which must not return before its work is done.
Timing time_host(const std::function<void()>& fn, int warmup, int reps);
// Wall-clock timing of device work: fn enqueues, then the queue is drained inside the timing.
Timing time_device(Context& ctx, const std::function<void()>& fn, int warmup, int reps);

// "device: ..." plus the PoCL thread count when set, so a result names what produced it.
void print_banner(const Context& ctx, const char* what);

// Appends rows to a CSV file, writing the header when the file is new or empty.
class Csv {
  public:
    Csv(const std::string& path, const std::string& header);
    ~Csv();
    Csv(const Csv&) = delete;
    Csv& operator=(const Csv&) = delete;
    void row(const std::vector<std::string>& cells);
    bool enabled() const { return file_ != nullptr; }

  private:
    std::FILE* file_ = nullptr;
};

std::string fmt(double v, int precision = 3);

// n floats uniform in [lo, hi) from a fixed seed (inputs for benchmarks).
std::vector<float> random_floats(std::size_t n, unsigned seed, float lo = -1.f, float hi = 1.f);

double median(std::vector<double> v);

// CPU seconds used by the whole machine (/proc/stat) and by this process at one moment, so a
// benchmark row can say how busy other programs kept this shared machine while it was timed.
struct CpuSnapshot {
    double machine_busy_s = 0, self_s = 0, wall_s = 0;
};
CpuSnapshot cpu_snapshot();
// Percent of the machine's CPUs that other processes used between two snapshots.
double others_percent(const CpuSnapshot& a, const CpuSnapshot& b);

// The CPU caches of cpu0 from /sys/devices/system/cpu/cpu0/cache/index*/ (bytes; 0 when unknown),
// so that a bandwidth figure can say whether its data were cache-resident.
struct CacheSizes {
    long l1d = 0, l2 = 0, l3 = 0;
};
CacheSizes cache_sizes();
// Where a working set of `bytes` fits: "L1", "L2", "L3" or "DRAM" (the smallest level that holds
// it; "DRAM" also when the sizes are unknown).
const char* residency(double bytes, const CacheSizes& c);
// "L1d 32K, L2 512K, L3 8192K" for banners.
std::string cache_summary(const CacheSizes& c);

// The thread count the OpenCL CPU device runs with: POCL_MAX_PTHREAD_COUNT when set, else the
// hardware's thread count. Host peers use the same, so ratios compare like with like.
int device_threads();

} // namespace gcray::bench
