// Where the gcray tool looks for trained weights when it is not told (commands.hpp).
#include "examples/gcray/commands.hpp"

#include <cstdlib>

#ifndef GCRAY_DEFAULT_WEIGHTS
#define GCRAY_DEFAULT_WEIGHTS "weights"
#endif

namespace gcray::cli {

std::string weights_path(const std::string& given) {
    if (!given.empty())
        return given;
    const char* env = std::getenv("GCRAY_WEIGHTS");
    return env && *env ? env : GCRAY_DEFAULT_WEIGHTS;
}

} // namespace gcray::cli
