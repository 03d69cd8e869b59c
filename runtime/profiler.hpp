// Event profiling of kernel launches, grouped by kernel and by the layer scope that made them
// (ProfileScope s(ctx, "denoiser.block3.attn")): summary tables per kernel and per scope, and a
// Chrome-trace JSON (opens in Perfetto) in which scopes nest around their kernels.
#pragma once

#include "runtime/cl.hpp"

#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace gcray {

class Context;

struct KernelTiming {
    std::string name;
    int scope = -1; // index into Profiler::scopes(), -1 outside any scope
    std::uint64_t queued_ns = 0, start_ns = 0, end_ns = 0;
    double ms() const { return static_cast<double>(end_ns - start_ns) * 1e-6; }
};

// One scope path (interned: reopening a path reuses its record): the full dotted path, the scope
// it was opened in, and its nesting depth.
struct ScopeRecord {
    std::string path;  // "denoiser.block3.attn"
    std::string label; // "attn"
    int parent = -1;
    int depth = 0;
};

struct KernelSummary {
    std::string name;
    std::size_t calls = 0;
    double total_ms = 0, median_ms = 0, min_ms = 0, max_ms = 0;
};

// Time per scope path, including every scope nested inside it (so the root adds up to the whole).
struct ScopeSummary {
    std::string path;
    int depth = 0;
    std::size_t calls = 0; // kernel launches inside, nested scopes included
    double total_ms = 0;   // inclusive
    double self_ms = 0;    // launches made directly in this scope
};

class Profiler {
  public:
    Profiler() = default;
    Profiler(const Profiler&) = delete;
    Profiler& operator=(const Profiler&) = delete;

    void set_enabled(bool on) { enabled_ = on; }
    bool enabled() const { return enabled_; }
    // At most this many launches wait for collection; one more collects them all first (a host
    // wait, only while profiling), so a long run holds bounded driver events.
    void set_max_pending(std::size_t n) { max_pending_ = n == 0 ? 1 : n; }
    std::size_t pending() const { return pending_.size(); }

    // Scopes nest: the path of a new scope is its parent's path + "." + name.
    void push_scope(const std::string& name);
    void pop_scope();
    int current_scope() const { return current_; }

    // Keeps the event of one launch made in the current scope.
    void record(const std::string& name, cl::Event event);
    // Waits for recorded events and moves their timings into timings().
    void collect();
    void clear();

    const std::vector<KernelTiming>& timings() const { return timings_; }
    const std::vector<ScopeRecord>& scopes() const { return scopes_; }
    // Sorted by total time, largest first.
    std::vector<KernelSummary> summary() const;
    // By scope path, in depth-first order of first appearance.
    std::vector<ScopeSummary> scope_summary() const;
    std::string summary_table() const;      // per kernel
    std::string scope_table() const;        // per scope, nested
    std::string scope_kernel_table() const; // per (scope, kernel) pair
    // Writes {"traceEvents": [...]}: one complete ("X") event per launch, and one per opened scope
    // spanning its launches, in microseconds. Throws Error when the file cannot be written.
    void write_chrome_trace(const std::string& path) const;

  private:
    struct Pending {
        std::string name;
        int scope;
        cl::Event event;
    };
    bool enabled_ = false;
    std::size_t max_pending_ = 4096;
    std::vector<Pending> pending_;
    std::vector<KernelTiming> timings_;
    std::vector<ScopeRecord> scopes_;
    std::map<std::string, int> scope_ids_;
    int current_ = -1;
    std::vector<int> stack_;
};

// Opens a profiler scope for its lifetime; free when profiling is off.
class ProfileScope {
  public:
    ProfileScope(Context& ctx, const std::string& name);
    ProfileScope(Profiler& profiler, const std::string& name);
    ~ProfileScope();
    ProfileScope(const ProfileScope&) = delete;
    ProfileScope& operator=(const ProfileScope&) = delete;

  private:
    Profiler* profiler_ = nullptr; // null when profiling was off at construction
};

} // namespace gcray
