// OpenCL device discovery and selection (by index or platform/device name substring).
#pragma once

#include "runtime/cl.hpp"

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace gcray {

// Everything gcray needs to know about one device, read once at discovery.
struct DeviceInfo {
    int index = -1; // position in list_devices()
    cl::Platform platform;
    cl::Device device;
    std::string platform_name;
    std::string platform_version;
    std::string name;
    std::string vendor;
    std::string driver_version;
    std::string device_version;
    std::string opencl_c_version;
    std::string extensions;
    cl_device_type type = 0;
    cl_uint compute_units = 0;
    cl_uint max_clock_mhz = 0;
    std::size_t max_work_group_size = 0;
    std::array<std::size_t, 3> max_work_item_sizes{};
    std::uint64_t global_mem_bytes = 0;
    std::uint64_t local_mem_bytes = 0;
    std::uint64_t max_alloc_bytes = 0;
    std::size_t base_addr_align_bytes = 0; // sub-buffer offsets must be multiples of this
    bool local_mem_is_dedicated = false;   // CL_LOCAL, not emulated in global memory
    bool has_fp64 = false;

    bool is_gpu() const { return (type & CL_DEVICE_TYPE_GPU) != 0; }
    bool is_cpu() const { return (type & CL_DEVICE_TYPE_CPU) != 0; }
    bool is_pocl() const;
    bool is_nvidia() const;
    std::string type_name() const;
    // One line: "[0] Portable Computing Language / pthread-... (CPU, 2 CU, ...)".
    std::string summary() const;
};

// Every device of every platform. Returns an empty list when no ICD is installed.
std::vector<DeviceInfo> list_devices();

// Picks a device. selector: "" uses $GCRAY_DEVICE, and if that is unset too, the first GPU or else
// the first device. A selector of only digits is an index into list_devices(); anything else is a
// case-insensitive substring of "platform name / device name". Throws DeviceError when nothing
// matches, naming the selector and the devices that exist (or what to install when there are none).
DeviceInfo select_device(const std::string& selector = "");

} // namespace gcray
