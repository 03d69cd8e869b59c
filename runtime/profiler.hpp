// Event profiling of kernel launches: a per-kernel summary table and a Chrome-trace JSON file
// (opens in Perfetto or chrome://tracing).
#pragma once

#include "runtime/cl.hpp"

#include <cstdint>
#include <string>
#include <vector>

namespace gcray {

struct KernelTiming {
    std::string name;
    std::uint64_t queued_ns = 0, start_ns = 0, end_ns = 0;
    double ms() const { return static_cast<double>(end_ns - start_ns) * 1e-6; }
};

struct KernelSummary {
    std::string name;
    std::size_t calls = 0;
    double total_ms = 0, median_ms = 0, min_ms = 0, max_ms = 0;
};

class Profiler {
  public:
    Profiler() = default;
    ~Profiler();
    Profiler(const Profiler&) = delete;
    Profiler& operator=(const Profiler&) = delete;

    void set_enabled(bool on) { enabled_ = on; }
    bool enabled() const { return enabled_; }

    // Takes ownership of the event of one launch (released after collect()).
    void record(const std::string& name, cl_event event);
    // Waits for recorded events and moves their timings into timings().
    void collect();
    void clear();

    const std::vector<KernelTiming>& timings() const { return timings_; }
    // Sorted by total time, largest first.
    std::vector<KernelSummary> summary() const;
    std::string summary_table() const;
    // Writes {"traceEvents": [...]} with one complete ("X") event per launch, in microseconds.
    // Throws Error when the file cannot be written.
    void write_chrome_trace(const std::string& path) const;

  private:
    struct Pending {
        std::string name;
        cl_event event;
    };
    bool enabled_ = false;
    std::vector<Pending> pending_;
    std::vector<KernelTiming> timings_;
};

} // namespace gcray
