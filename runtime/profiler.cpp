// Collection of OpenCL profiling timestamps and their summary and trace outputs.
#include "runtime/profiler.hpp"

#include "runtime/error.hpp"
#include "runtime/json.hpp"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

namespace gcray {

Profiler::~Profiler() {
    for (Pending& p : pending_)
        clReleaseEvent(p.event);
}

void Profiler::record(const std::string& name, cl_event event) {
    pending_.push_back({name, event});
}

void Profiler::collect() {
    std::vector<Pending> pending;
    pending.swap(pending_);
    for (std::size_t i = 0; i < pending.size(); ++i) {
        Pending& p = pending[i];
        KernelTiming t;
        t.name = p.name;
        try {
            GCRAY_CL(clWaitForEvents(1, &p.event));
            GCRAY_CL(clGetEventProfilingInfo(p.event, CL_PROFILING_COMMAND_QUEUED,
                                             sizeof(t.queued_ns), &t.queued_ns, nullptr));
            GCRAY_CL(clGetEventProfilingInfo(p.event, CL_PROFILING_COMMAND_START,
                                             sizeof(t.start_ns), &t.start_ns, nullptr));
            GCRAY_CL(clGetEventProfilingInfo(p.event, CL_PROFILING_COMMAND_END, sizeof(t.end_ns),
                                             &t.end_ns, nullptr));
        } catch (...) {
            for (std::size_t j = i; j < pending.size(); ++j)
                clReleaseEvent(pending[j].event);
            throw;
        }
        clReleaseEvent(p.event);
        timings_.push_back(std::move(t));
    }
}

void Profiler::clear() {
    for (Pending& p : pending_)
        clReleaseEvent(p.event);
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

void Profiler::write_chrome_trace(const std::string& path) const {
    std::uint64_t origin = UINT64_MAX;
    for (const KernelTiming& t : timings_)
        origin = std::min(origin, t.start_ns);
    // Written beside the target and renamed, so a reader never sees half a trace.
    const std::string tmp = path + ".tmp";
    {
        std::ofstream out(tmp, std::ios::trunc);
        if (!out)
            throw Error("cannot write profile trace '" + path + "'");
        out << "{\"displayTimeUnit\": \"ms\", \"traceEvents\": [\n";
        for (std::size_t i = 0; i < timings_.size(); ++i) {
            const KernelTiming& t = timings_[i];
            char buf[128];
            std::snprintf(buf, sizeof(buf), "\"ts\": %.3f, \"dur\": %.3f",
                          static_cast<double>(t.start_ns - origin) * 1e-3,
                          static_cast<double>(t.end_ns - t.start_ns) * 1e-3);
            out << "  {\"name\": " << json_quote(t.name)
                << ", \"cat\": \"kernel\", \"ph\": \"X\", \"pid\": 1, \"tid\": 1, " << buf << "}"
                << (i + 1 < timings_.size() ? ",\n" : "\n");
        }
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

} // namespace gcray
