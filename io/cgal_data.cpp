// The CGAL data archive's location (cgal_data.hpp).
#include "io/cgal_data.hpp"

#include <cstdlib>
#include <vector>

namespace gcray::io {

std::optional<std::filesystem::path> cgal_data_archive() {
    std::vector<std::filesystem::path> candidates;
    if (const char* env = std::getenv("GCRAY_CGAL_DATA"); env && *env)
        candidates.emplace_back(env);
    candidates.emplace_back("/usr/share/doc/libcgal-dev/data.tar.gz");
    candidates.emplace_back("/var/cache/gcray/cgal-data.tar.gz");
    for (const auto& c : candidates)
        if (std::filesystem::exists(c))
            return c;
    return std::nullopt;
}

} // namespace gcray::io
