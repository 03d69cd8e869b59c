// Collection of OpenCL profiling timestamps, scope bookkeeping, and the summary and trace outputs.
#include "runtime/profiler.hpp"

#include "runtime/context.hpp"
#include "runtime/error.hpp"
#include "runtime/json.hpp"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>

namespace gcray {

void Profiler::push_scope(const std::string& name) {
    if (name.empty() || name.find('.') == 0 || name.back() == '.')
        throw InvalidArgument("profile scope name '" + name + "' must be non-empty words");
    const std::string path = current_ < 0 ? name : scopes_[current_].path + "." + name;
    auto it = scope_ids_.find(path);
    int id;
    if (it != scope_ids_.end()) {
        id = it->second;
    } else {
        id = static_cast<int>(scopes_.size());
        const std::size_t dot = path.rfind('.');
        scopes_.push_back({path, dot == std::string::npos ? path : path.substr(dot + 1), current_,
                           current_ < 0 ? 0 : scopes_[current_].depth + 1});
        scope_ids_.emplace(path, id);
    }
    stack_.push_back(current_);
    current_ = id;
}

void Profiler::pop_scope() {
    if (stack_.empty())
        throw Error("Profiler::pop_scope without an open scope");
    current_ = stack_.back();
    stack_.pop_back();
}

void Profiler::record(const std::string& name, cl::Event event) {
    if (pending_.size() >= max_pending_)
        collect();
    pending_.push_back({name, current_, std::move(event)});
}

void Profiler::collect() {
    std::vector<Pending> pending;
    pending.swap(pending_);
    timings_.reserve(timings_.size() + pending.size());
    for (Pending& p : pending) {
        KernelTiming t;
        t.name = std::move(p.name);
        t.scope = p.scope;
        GCRAY_CL(p.event.wait());
        GCRAY_CL(p.event.getProfilingInfo(CL_PROFILING_COMMAND_QUEUED, &t.queued_ns));
        GCRAY_CL(p.event.getProfilingInfo(CL_PROFILING_COMMAND_START, &t.start_ns));
        GCRAY_CL(p.event.getProfilingInfo(CL_PROFILING_COMMAND_END, &t.end_ns));
        timings_.push_back(std::move(t));
    }
}

void Profiler::clear() {
    pending_.clear();
    timings_.clear();
}

std::vector<KernelSummary> Profiler::summary() const {
    std::map<std::string, std::vector<double>> by_name;
    for (const KernelTiming& t : timings_)
        by_name[t.name].push_back(t.ms());
    std::vector<KernelSummary> out;
    for (auto& [name, ms] : by_name) {
        std::sort(ms.begin(), ms.end());
        KernelSummary s;
        s.name = name;
        s.calls = ms.size();
        for (double v : ms)
            s.total_ms += v;
        const std::size_t n = ms.size();
        s.median_ms = n % 2 ? ms[n / 2] : 0.5 * (ms[n / 2 - 1] + ms[n / 2]);
        s.min_ms = ms.front();
        s.max_ms = ms.back();
        out.push_back(s);
    }
    std::sort(out.begin(), out.end(), [](const KernelSummary& a, const KernelSummary& b) {
        return a.total_ms > b.total_ms;
    });
    return out;
}

std::vector<ScopeSummary> Profiler::scope_summary() const {
    const std::size_t n = scopes_.size();
    std::vector<ScopeSummary> by_id(n);
    for (std::size_t i = 0; i < n; ++i) {
        by_id[i].path = scopes_[i].path;
        by_id[i].depth = scopes_[i].depth;
    }
    for (const KernelTiming& t : timings_) {
        if (t.scope < 0)
            continue;
        by_id[t.scope].self_ms += t.ms();
        for (int s = t.scope; s >= 0; s = scopes_[s].parent) {
            by_id[s].total_ms += t.ms();
            ++by_id[s].calls;
        }
    }
    // Depth-first, children in the order their paths first appeared.
    std::vector<std::vector<int>> children(n);
    std::vector<int> roots;
    for (std::size_t i = 0; i < n; ++i)
        (scopes_[i].parent < 0 ? roots : children[scopes_[i].parent])
            .push_back(static_cast<int>(i));
    std::vector<ScopeSummary> out;
    std::function<void(int)> visit = [&](int id) {
        out.push_back(by_id[id]);
        for (int c : children[id])
            visit(c);
    };
    for (int r : roots)
        visit(r);
    return out;
}

std::string Profiler::summary_table() const {
    const std::vector<KernelSummary> rows = summary();
    double all = 0;
    for (const KernelSummary& r : rows)
        all += r.total_ms;
    std::ostringstream s;
    char line[256];
    std::snprintf(line, sizeof(line), "%-32s %7s %11s %6s %10s %10s %10s\n", "kernel", "calls",
                  "total ms", "%", "median ms", "min ms", "max ms");
    s << line;
    for (const KernelSummary& r : rows) {
        std::snprintf(line, sizeof(line), "%-32s %7zu %11.3f %6.1f %10.4f %10.4f %10.4f\n",
                      r.name.c_str(), r.calls, r.total_ms, all > 0 ? 100.0 * r.total_ms / all : 0.0,
                      r.median_ms, r.min_ms, r.max_ms);
        s << line;
    }
    std::snprintf(line, sizeof(line), "%-32s %7zu %11.3f\n", "total", timings_.size(), all);
    s << line;
    return s.str();
}

std::string Profiler::scope_table() const {
    double all = 0, outside = 0;
    std::size_t outside_calls = 0;
    for (const KernelTiming& t : timings_) {
        all += t.ms();
        if (t.scope < 0) {
            outside += t.ms();
            ++outside_calls;
        }
    }
    std::ostringstream s;
    char line[320];
    std::snprintf(line, sizeof(line), "%-44s %7s %11s %6s %11s\n", "scope (inclusive)", "calls",
                  "total ms", "%", "self ms");
    s << line;
    for (const ScopeSummary& r : scope_summary()) {
        const std::string label = std::string(2 * static_cast<std::size_t>(r.depth), ' ') +
                                  scopes_[static_cast<std::size_t>(scope_ids_.at(r.path))].label;
        std::snprintf(line, sizeof(line), "%-44s %7zu %11.3f %6.1f %11.3f\n", label.c_str(),
                      r.calls, r.total_ms, all > 0 ? 100.0 * r.total_ms / all : 0.0, r.self_ms);
        s << line;
    }
    if (outside_calls > 0) {
        std::snprintf(line, sizeof(line), "%-44s %7zu %11.3f %6.1f %11.3f\n", "(no scope)",
                      outside_calls, outside, all > 0 ? 100.0 * outside / all : 0.0, outside);
        s << line;
    }
    std::snprintf(line, sizeof(line), "%-44s %7zu %11.3f\n", "total", timings_.size(), all);
    s << line;
    return s.str();
}

std::string Profiler::scope_kernel_table() const {
    struct Row {
        std::size_t calls = 0;
        double ms = 0;
    };
    std::map<std::pair<int, std::string>, Row> rows;
    for (const KernelTiming& t : timings_) {
        Row& r = rows[{t.scope, t.name}];
        ++r.calls;
        r.ms += t.ms();
    }
    std::vector<std::pair<std::pair<int, std::string>, Row>> sorted(rows.begin(), rows.end());
    std::sort(sorted.begin(), sorted.end(),
              [](const auto& a, const auto& b) { return a.second.ms > b.second.ms; });
    std::ostringstream s;
    char line[320];
    std::snprintf(line, sizeof(line), "%-40s %-28s %7s %11s\n", "scope", "kernel", "calls",
                  "total ms");
    s << line;
    for (const auto& [key, r] : sorted) {
        const std::string scope = key.first < 0 ? "(no scope)" : scopes_[key.first].path;
        std::snprintf(line, sizeof(line), "%-40s %-28s %7zu %11.3f\n", scope.c_str(),
                      key.second.c_str(), r.calls, r.ms);
        s << line;
    }
    return s.str();
}

void Profiler::write_chrome_trace(const std::string& path) const {
    std::uint64_t origin = UINT64_MAX;
    for (const KernelTiming& t : timings_)
        origin = std::min(origin, t.start_ns);
    auto us = [origin](std::uint64_t ns) { return static_cast<double>(ns - origin) * 1e-3; };
    // Scope spans: a scope is open over a run of consecutive launches made inside it (or inside
    // its children); the in-order queue makes those runs contiguous in time, so Perfetto nests the
    // spans and their kernels as a flame chart.
    struct Open {
        int scope;
        std::uint64_t start, end;
    };
    std::vector<std::string> events;
    std::vector<Open> open;
    auto close_to = [&](std::size_t keep) {
        while (open.size() > keep) {
            const Open o = open.back();
            open.pop_back();
            char buf[128];
            std::snprintf(buf, sizeof(buf), "\"ts\": %.3f, \"dur\": %.3f", us(o.start),
                          static_cast<double>(o.end - o.start) * 1e-3);
            events.push_back("{\"name\": " + json_quote(scopes_[o.scope].label) +
                             ", \"cat\": \"scope\", \"ph\": \"X\", \"pid\": 1, \"tid\": 1, " + buf +
                             ", \"args\": {\"scope\": " + json_quote(scopes_[o.scope].path) + "}}");
        }
    };
    for (const KernelTiming& t : timings_) {
        std::vector<int> chain; // root first
        for (int s = t.scope; s >= 0; s = scopes_[s].parent)
            chain.push_back(s);
        std::reverse(chain.begin(), chain.end());
        std::size_t same = 0;
        while (same < open.size() && same < chain.size() && open[same].scope == chain[same])
            ++same;
        close_to(same);
        for (std::size_t i = same; i < chain.size(); ++i)
            open.push_back({chain[i], t.start_ns, t.end_ns});
        for (Open& o : open)
            o.end = std::max(o.end, t.end_ns);
        char buf[128];
        std::snprintf(buf, sizeof(buf), "\"ts\": %.3f, \"dur\": %.3f", us(t.start_ns),
                      static_cast<double>(t.end_ns - t.start_ns) * 1e-3);
        const std::string scope = t.scope < 0 ? "" : scopes_[t.scope].path;
        events.push_back("{\"name\": " + json_quote(t.name) +
                         ", \"cat\": \"kernel\", \"ph\": \"X\", \"pid\": 1, \"tid\": 1, " + buf +
                         ", \"args\": {\"scope\": " + json_quote(scope) + "}}");
    }
    close_to(0);
    // Written beside the target and renamed, so a reader never sees half a trace.
    const std::string tmp = path + ".tmp";
    {
        std::ofstream out(tmp, std::ios::trunc);
        if (!out)
            throw Error("cannot write profile trace '" + path + "'");
        out << "{\"displayTimeUnit\": \"ms\", \"traceEvents\": [\n";
        for (std::size_t i = 0; i < events.size(); ++i)
            out << "  " << events[i] << (i + 1 < events.size() ? ",\n" : "\n");
        out << "]}\n";
        out.flush();
        if (!out)
            throw Error("cannot write profile trace '" + path + "'");
    }
    std::error_code ec;
    std::filesystem::rename(tmp, path, ec);
    if (ec) {
        std::filesystem::remove(tmp, ec);
        throw Error("cannot write profile trace '" + path + "': " + ec.message());
    }
}

ProfileScope::ProfileScope(Context& ctx, const std::string& name)
    : ProfileScope(ctx.profiler(), name) {}

ProfileScope::ProfileScope(Profiler& profiler, const std::string& name) {
    if (!profiler.enabled())
        return;
    profiler.push_scope(name);
    profiler_ = &profiler;
}

ProfileScope::~ProfileScope() {
    if (profiler_ == nullptr)
        return;
    try {
        profiler_->pop_scope();
    } catch (...) { // the stack was cleared under an open scope: nothing left to close
    }
}

} // namespace gcray
