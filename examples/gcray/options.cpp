// The shared option parser of the gcray subcommands.
#include "examples/gcray/commands.hpp"

#include <algorithm>
#include <cstdlib>

namespace gcray::cli {

Options::Options(const std::vector<std::string>& args, const std::vector<std::string>& flags,
                 const std::vector<std::string>& valued) {
    auto known = [](const std::vector<std::string>& list, const std::string& n) {
        return std::find(list.begin(), list.end(), n) != list.end();
    };
    for (std::size_t i = 0; i < args.size(); ++i) {
        const std::string& a = args[i];
        if (a.rfind("--", 0) != 0)
            throw UsageError("unexpected argument '" + a + "'");
        std::string name = a.substr(2), value;
        const std::size_t eq = name.find('=');
        const bool inline_value = eq != std::string::npos;
        if (inline_value) {
            value = name.substr(eq + 1);
            name = name.substr(0, eq);
        }
        if (known(flags, name)) {
            if (inline_value)
                throw UsageError("option --" + name + " takes no value");
            values_[name] = "1";
        } else if (known(valued, name)) {
            if (!inline_value) {
                if (i + 1 >= args.size())
                    throw UsageError("option --" + name + " needs a value");
                value = args[++i];
            }
            values_[name] = value;
        } else {
            throw UsageError("unknown option --" + name);
        }
    }
}

std::string Options::get(const std::string& name, const std::string& fallback) const {
    auto it = values_.find(name);
    return it == values_.end() ? fallback : it->second;
}

long Options::get_int(const std::string& name, long fallback) const {
    auto it = values_.find(name);
    if (it == values_.end())
        return fallback;
    char* end = nullptr;
    const long v = std::strtol(it->second.c_str(), &end, 10);
    if (end == it->second.c_str() || *end != '\0')
        throw UsageError("option --" + name + " needs an integer, got '" + it->second + "'");
    return v;
}

double Options::get_double(const std::string& name, double fallback) const {
    auto it = values_.find(name);
    if (it == values_.end())
        return fallback;
    char* end = nullptr;
    const double v = std::strtod(it->second.c_str(), &end);
    if (end == it->second.c_str() || *end != '\0')
        throw UsageError("option --" + name + " needs a number, got '" + it->second + "'");
    return v;
}

} // namespace gcray::cli
