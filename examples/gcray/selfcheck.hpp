// Registry of `gcray selfcheck` entries: each kernel family registers one check, in its own
// selfcheck_<family>.cpp, that runs the family once and returns its error against the host.
#pragma once

#include "runtime/context.hpp"

#include <functional>
#include <string>
#include <vector>

namespace gcray::cli {

struct SelfCheckResult {
    double error = 0;     // the largest error, normalised as the check states
    double tolerance = 0; // pass when error <= tolerance
    std::string detail;   // shapes or what was compared
};

struct SelfCheck {
    std::string name;
    std::function<SelfCheckResult(Context&)> run;
};

std::vector<SelfCheck>& selfcheck_registry();

// Use at namespace scope: static const bool registered = register_selfcheck({...});
bool register_selfcheck(SelfCheck check);

} // namespace gcray::cli
