// gcray command-line entry point: dispatches subcommands and maps exceptions to exit codes
// (0 ok, 1 usage, 2 bad input, 3 device error).
#include "examples/gcray/commands.hpp"

#include "runtime/error.hpp"

#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

namespace {

void print_usage(std::FILE* to) {
    std::fprintf(to, "usage: gcray <command> [options]\n\n"
                     "commands:\n"
                     "  devices     list OpenCL platforms and devices\n"
                     "  eval        score pose sources on a dataset (the paper's tables)\n"
                     "  reconstruct cameras and a mesh from 2-8 unposed photos of an object\n"
                     "  render      render procedural or mesh scenes into a dataset folder\n"
                     "  selfcheck   run every kernel once and compare it with a host reference\n"
                     "  train       train the model on procedural scenes (checkpoints, resume)\n\n"
                     "Run 'gcray <command> --help' for a command's options.\n"
                     "Device selection: --device <index|name substring> or $GCRAY_DEVICE.\n");
}

} // namespace

int main(int argc, char** argv) {
    std::vector<std::string> args(argv + 1, argv + argc);
    if (args.empty()) {
        print_usage(stderr);
        return gcray::cli::kExitUsage;
    }
    const std::string command = args.front();
    args.erase(args.begin());
    try {
        if (command == "--help" || command == "-h" || command == "help") {
            print_usage(stdout);
            return gcray::cli::kExitOk;
        }
        if (command == "devices")
            return gcray::cli::run_devices(args);
        if (command == "eval")
            return gcray::cli::run_eval(args);
        if (command == "reconstruct")
            return gcray::cli::run_reconstruct(args);
        if (command == "render")
            return gcray::cli::run_render(args);
        if (command == "train")
            return gcray::cli::run_train(args);
        if (command == "selfcheck")
            return gcray::cli::run_selfcheck(args);
        std::fprintf(stderr, "gcray: unknown command '%s'\n\n", command.c_str());
        print_usage(stderr);
        return gcray::cli::kExitUsage;
    } catch (const gcray::cli::UsageError& e) {
        std::fprintf(stderr, "gcray %s: %s\n", command.c_str(), e.what());
        return gcray::cli::kExitUsage;
    } catch (const gcray::DeviceError& e) {
        std::fprintf(stderr, "gcray %s: device error: %s\n", command.c_str(), e.what());
        return gcray::cli::kExitDevice;
    } catch (const gcray::ClError& e) {
        std::fprintf(stderr, "gcray %s: %s\n", command.c_str(), e.what());
        return gcray::cli::kExitDevice;
    } catch (const gcray::BuildError& e) {
        std::fprintf(stderr, "gcray %s: %s\n", command.c_str(), e.what());
        return gcray::cli::kExitDevice;
    } catch (const gcray::InvalidArgument& e) {
        std::fprintf(stderr, "gcray %s: %s\n", command.c_str(), e.what());
        return gcray::cli::kExitBadInput;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "gcray %s: error: %s\n", command.c_str(), e.what());
        return gcray::cli::kExitBadInput;
    }
}
