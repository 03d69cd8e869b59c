// Matching of devices against per-device tunable tables.
#include "runtime/tunables.hpp"

#include <algorithm>
#include <cctype>

namespace gcray {
namespace {
std::string lower(std::string s) {
    std::transform(s.begin(), s.end(), s.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    return s;
}
} // namespace

std::string vendor_family(const DeviceInfo& d) {
    if (d.is_pocl())
        return "pocl";
    const std::string v = lower(d.vendor + " " + d.platform_name);
    if (v.find("nvidia") != std::string::npos)
        return "nvidia";
    if (v.find("advanced micro devices") != std::string::npos || v.find("amd") != std::string::npos)
        return "amd";
    if (v.find("intel") != std::string::npos)
        return "intel";
    return "other";
}

int row_group_size(int max_items, int vector_width, int cols) {
    if (max_items <= 32)
        return max_items;
    const int vectors = (std::max(cols, 1) + vector_width - 1) / vector_width;
    int need = 32;
    while (need < vectors && need < max_items)
        need *= 2;
    return std::min(need, max_items);
}

bool tunable_match(const DeviceInfo& d, const char* vendor, const char* arch, const char* device,
                   int* specificity) {
    const std::string name = lower(d.name);
    int score = 0;
    if (vendor && *vendor) {
        if (vendor_family(d) != vendor)
            return false;
        score += 1;
    }
    if (arch && *arch) {
        if (name.find(lower(arch)) == std::string::npos)
            return false;
        score += 2;
    }
    if (device && *device) {
        if (name.find(lower(device)) == std::string::npos)
            return false;
        score += 4;
    }
    *specificity = score;
    return true;
}

} // namespace gcray
