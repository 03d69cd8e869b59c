// Lookup of embedded kernel sources with the GCRAY_KERNEL_DIR override.
#include "runtime/kernel_sources.hpp"

#include "runtime/error.hpp"

#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>

namespace gcray {

std::string kernel_source(const std::string& family) {
    const char* dir = std::getenv("GCRAY_KERNEL_DIR");
    if (dir != nullptr && *dir != '\0') {
        const std::string path = std::string(dir) + "/" + family + ".cl";
        std::ifstream in(path, std::ios::binary);
        if (!in)
            throw InvalidArgument("GCRAY_KERNEL_DIR is set but kernel source '" + path +
                                  "' cannot be read");
        std::ostringstream s;
        s << in.rdbuf();
        return s.str();
    }
    for (std::size_t i = 0; i < detail::kEmbeddedKernelCount; ++i)
        if (family == detail::kEmbeddedKernels[i].family)
            return std::string(detail::kEmbeddedKernels[i].source,
                               detail::kEmbeddedKernels[i].size);
    throw InvalidArgument("unknown kernel family '" + family + "' (no kernels/" + family +
                          ".cl was embedded)");
}

std::vector<std::string> kernel_families() {
    std::vector<std::string> names;
    for (std::size_t i = 0; i < detail::kEmbeddedKernelCount; ++i)
        names.emplace_back(detail::kEmbeddedKernels[i].family);
    return names;
}

} // namespace gcray
