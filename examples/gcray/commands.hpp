// Subcommands of the gcray tool and the small option parser they share.
#pragma once

#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace gcray::cli {

constexpr int kExitOk = 0, kExitUsage = 1, kExitBadInput = 2, kExitDevice = 3;

// A command line the user got wrong (exit code 1).
class UsageError : public std::runtime_error {
  public:
    using std::runtime_error::runtime_error;
};

// Parses "--name value", "--name=value" and "--flag" options. Unknown options are usage errors.
class Options {
  public:
    // flags: options without a value; valued: options that take one.
    Options(const std::vector<std::string>& args, const std::vector<std::string>& flags,
            const std::vector<std::string>& valued);
    bool has(const std::string& name) const { return values_.count(name) != 0; }
    std::string get(const std::string& name, const std::string& fallback = "") const;
    long get_int(const std::string& name, long fallback) const;
    // The option's value as a number (the whole text must parse), or fallback when absent.
    double get_double(const std::string& name, double fallback) const;

  private:
    std::map<std::string, std::string> values_;
};

// --weights PATH as given, else $GCRAY_WEIGHTS, else the source tree's weights/ (what a fresh
// clone ships), for io::trained_weights_file.
std::string weights_path(const std::string& given);

int run_devices(const std::vector<std::string>& args);
int run_selfcheck(const std::vector<std::string>& args);
int run_render(const std::vector<std::string>& args);
int run_eval(const std::vector<std::string>& args);
int run_train(const std::vector<std::string>& args);
int run_reconstruct(const std::vector<std::string>& args);

} // namespace gcray::cli
