// Shared pieces of the bench/ programs: command-line options, median timing of host and device
// work, the device banner with the host thread count the peers use, result checks run before
// anything is timed, cache sizes for bandwidth rows, and CSV output.
#pragma once

#include "runtime/context.hpp"

#include <algorithm>
#include <cstddef>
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

// Host peers run on as many threads as the device: POCL_MAX_PTHREAD_COUNT when set (PoCL's
// worker threads), else the device's compute units. A peer on more threads than the device would
// make the device look slow, on fewer fast.
struct HostThreads {
    int count = 1;      // threads the host peers use
    std::string source; // where the count came from, for the banner
    int openblas = 0;   // what OpenBLAS reports after being set to `count`
};
// Decides the count, sets OpenBLAS to it (openblas_set_num_threads, which overrides
// OPENBLAS_NUM_THREADS) and remembers it for host_threads() and parallel_for().
HostThreads match_host_threads(const Context& ctx);
// The count of the last match_host_threads() (print_banner calls it); 1 before.
int host_threads();
// body(t, begin, end) for t < host_threads() over [t n / threads, (t + 1) n / threads), one
// thread each (the caller's thread runs t = 0); one range when n < threads.
void parallel_ranges(std::size_t n, const std::function<void(int, std::size_t, std::size_t)>& body);
// The same without the thread index.
void parallel_for(std::size_t n, const std::function<void(std::size_t, std::size_t)>& body);

// The host CPU's model name (/proc/cpuinfo), "" when unknown.
std::string host_cpu();

// "# what", the device, the host CPU and the thread counts of the device and of the host peers
// (OpenBLAS included), so a result names what produced it. Calls match_host_threads(ctx).
void print_banner(const Context& ctx, const char* what);

// Result checks, run once before timing: |got - ref| <= atol + rtol * |ref| element-wise (a NaN
// or inf where the reference is finite fails). `worst` is the largest |got - ref| / (atol + rtol
// |ref|), so <= 1 passes.
struct Check {
    std::size_t n = 0, bad = 0;
    std::size_t first_bad = 0, worst_at = 0;
    double max_abs = 0, worst = 0;
    double got_at_first = 0, ref_at_first = 0;
    bool ok() const { return bad == 0; }
    // "max|diff| 1.2e-06, worst 0.12 of tolerance" or, failing, also the count and first mismatch.
    std::string describe() const;
};
Check check_close(const float* got, const double* ref, std::size_t n, double atol, double rtol);
Check check_close(const float* got, const float* ref, std::size_t n, double atol, double rtol);
inline Check check_close(const std::vector<float>& got, const std::vector<double>& ref, double atol,
                         double rtol) {
    return check_close(got.data(), ref.data(), std::min(got.size(), ref.size()), atol, rtol);
}
inline Check check_close(const std::vector<float>& got, const std::vector<float>& ref, double atol,
                         double rtol) {
    return check_close(got.data(), ref.data(), std::min(got.size(), ref.size()), atol, rtol);
}
// The worse of two checks (more failures, else the larger `worst`), for one verdict over
// several outputs.
Check worse(const Check& a, const Check& b);

// The CPU's data caches (L1d, L2, L3 as /sys/devices/system/cpu/cpu0/cache/index*/ says), so
// a bandwidth row can say whether its working set was cache-resident.
struct CacheLevel {
    int level = 0;
    std::size_t bytes = 0; // one instance
    int shared_by = 1;     // CPUs sharing one instance (shared_cpu_list)
};
const std::vector<CacheLevel>& data_caches();
// "L1d 32 KiB x2, L2 512 KiB x2, L3 8 MiB x1" (sizes per instance x instances in reach).
std::string describe_caches();
// Where a working set of `bytes` fits: "L1", "L2", "L3" (within the total over the instances in
// reach) or "DRAM"; "?" when the caches are unknown.
std::string fits_in(std::size_t bytes);
// "1.5 MiB" style sizes.
std::string bytes_text(double bytes);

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
