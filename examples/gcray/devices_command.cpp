// `gcray devices`: lists every OpenCL platform/device with its key limits (text or --json).
#include "examples/gcray/commands.hpp"

#include "runtime/device.hpp"
#include "runtime/error.hpp"
#include "runtime/json.hpp"

#include <cstdio>

namespace gcray::cli {

int run_devices(const std::vector<std::string>& args) {
    Options opt(args, {"help", "json"}, {});
    if (opt.has("help")) {
        std::printf(
            "usage: gcray devices [--json]\n\n"
            "Lists every OpenCL platform and device gcray can use, with the index and name\n"
            "that --device and $GCRAY_DEVICE accept.\n");
        return kExitOk;
    }
    const std::vector<DeviceInfo> devices = list_devices();
    if (devices.empty())
        throw DeviceError("no OpenCL device found: install an OpenCL driver (ICD), e.g. "
                          "'apt-get install pocl-opencl-icd' for the CPU");
    if (opt.has("json")) {
        std::printf("[\n");
        for (std::size_t i = 0; i < devices.size(); ++i) {
            const DeviceInfo& d = devices[i];
            std::printf("  {\"index\": %d, \"platform\": %s, \"device\": %s, \"type\": %s, "
                        "\"vendor\": %s, \"driver\": %s, \"opencl_c\": %s, \"compute_units\": %u, "
                        "\"clock_mhz\": %u, \"global_mem_bytes\": %llu, \"local_mem_bytes\": "
                        "%llu, \"max_alloc_bytes\": %llu, \"max_work_group_size\": %zu, "
                        "\"fp64\": %s}%s\n",
                        d.index, json_quote(d.platform_name).c_str(), json_quote(d.name).c_str(),
                        json_quote(d.type_name()).c_str(), json_quote(d.vendor).c_str(),
                        json_quote(d.driver_version).c_str(),
                        json_quote(d.opencl_c_version).c_str(), d.compute_units, d.max_clock_mhz,
                        static_cast<unsigned long long>(d.global_mem_bytes),
                        static_cast<unsigned long long>(d.local_mem_bytes),
                        static_cast<unsigned long long>(d.max_alloc_bytes), d.max_work_group_size,
                        d.has_fp64 ? "true" : "false", i + 1 < devices.size() ? "," : "");
        }
        std::printf("]\n");
        return kExitOk;
    }
    std::string last_platform;
    for (const DeviceInfo& d : devices) {
        if (d.platform_name != last_platform) {
            std::printf("platform: %s (%s)\n", d.platform_name.c_str(), d.platform_version.c_str());
            last_platform = d.platform_name;
        }
        std::printf("  [%d] %s\n", d.index, d.name.c_str());
        std::printf("      type %s, %u compute units at %u MHz, %s\n", d.type_name().c_str(),
                    d.compute_units, d.max_clock_mhz, d.opencl_c_version.c_str());
        std::printf("      global %llu MiB (max alloc %llu MiB), local %llu KiB%s, "
                    "max work-group %zu, fp64 %s\n",
                    static_cast<unsigned long long>(d.global_mem_bytes >> 20),
                    static_cast<unsigned long long>(d.max_alloc_bytes >> 20),
                    static_cast<unsigned long long>(d.local_mem_bytes >> 10),
                    d.local_mem_is_dedicated ? "" : " (emulated)", d.max_work_group_size,
                    d.has_fp64 ? "yes" : "no");
        std::printf("      driver %s\n", d.driver_version.c_str());
    }
    return kExitOk;
}

} // namespace gcray::cli
