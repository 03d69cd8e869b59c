// Kernel tunables: each op family has a parameter struct whose fields become -D defines, with
// per-device defaults looked up vendor -> architecture -> device (the most specific match wins).
#pragma once

#include "runtime/device.hpp"

#include <initializer_list>
#include <string>
#include <vector>

namespace gcray {

// Builds the -D list for a program from named integer tunables.
class Defines {
  public:
    Defines& set(const std::string& name, long value) {
        list_.push_back("-D" + name + "=" + std::to_string(value));
        return *this;
    }
    Defines& flag(const std::string& name) {
        list_.push_back("-D" + name);
        return *this;
    }
    const std::vector<std::string>& list() const { return list_; }

  private:
    std::vector<std::string> list_;
};

// The device's vendor family used for default lookups: "pocl", "nvidia", "amd", "intel", "other".
std::string vendor_family(const DeviceInfo& d);

// Work-items for one row of a row-wise op (layernorm, softmax) whose tunable allows up to
// max_items per row: max_items itself when it is 32 or fewer (CPUs: one work-item per row), else
// the smallest power of two from 32 up that covers the row's vectors of vector_width, capped at
// max_items, so short rows on GPUs do not leave most of a large work-group idle.
int row_group_size(int max_items, int vector_width, int cols);

// One row of a per-device defaults table. Empty strings match anything; arch and device are
// case-insensitive substrings of the device name (arch of e.g. "avx512" or "sm_90"-like names).
template <class Params>
struct TunedDefault {
    const char* vendor;
    const char* arch;
    const char* device;
    Params params;
};

// Returns the params of the most specific matching row (device > arch > vendor), else fallback.
template <class Params>
Params lookup_defaults(const DeviceInfo& d, std::initializer_list<TunedDefault<Params>> table,
                       const Params& fallback);

bool tunable_match(const DeviceInfo& d, const char* vendor, const char* arch, const char* device,
                   int* specificity);

template <class Params>
Params lookup_defaults(const DeviceInfo& d, std::initializer_list<TunedDefault<Params>> table,
                       const Params& fallback) {
    Params best = fallback;
    int best_score = -1;
    for (const TunedDefault<Params>& row : table) {
        int score = 0;
        if (tunable_match(d, row.vendor, row.arch, row.device, &score) && score > best_score) {
            best = row.params;
            best_score = score;
        }
    }
    return best;
}

} // namespace gcray
