// Device enumeration through the ICD loader and the selection rules of DESIGN.md section 3.
#include "runtime/device.hpp"

#include "runtime/error.hpp"

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <sstream>

namespace gcray {
namespace {

// String and value queries through the bindings, failures as ClError with the query named.
std::string platform_string(const cl::Platform& p, cl_platform_info what) {
    std::string s;
    GCRAY_CL(p.getInfo(what, &s));
    while (!s.empty() && s.back() == '\0')
        s.pop_back();
    return s;
}

std::string device_string(const cl::Device& d, cl_device_info what) {
    std::string s;
    GCRAY_CL(d.getInfo(what, &s));
    while (!s.empty() && s.back() == '\0')
        s.pop_back();
    return s;
}

template <class T>
T device_value(const cl::Device& d, cl_device_info what) {
    T v{};
    GCRAY_CL(d.getInfo(what, &v));
    return v;
}

std::string lower(std::string s) {
    std::transform(s.begin(), s.end(), s.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    return s;
}

bool contains(const std::string& haystack, const std::string& needle) {
    return haystack.find(needle) != std::string::npos;
}

std::string no_device_hint() {
    return "no OpenCL device found: install an OpenCL driver (ICD), e.g. 'apt-get install "
           "pocl-opencl-icd' for the CPU, or your GPU vendor's OpenCL runtime, and check "
           "/etc/OpenCL/vendors";
}

} // namespace

bool DeviceInfo::is_pocl() const {
    return contains(lower(platform_name), "portable computing");
}
bool DeviceInfo::is_nvidia() const {
    return contains(lower(platform_name + vendor), "nvidia");
}

std::string DeviceInfo::type_name() const {
    if (type & CL_DEVICE_TYPE_GPU)
        return "GPU";
    if (type & CL_DEVICE_TYPE_CPU)
        return "CPU";
    if (type & CL_DEVICE_TYPE_ACCELERATOR)
        return "accelerator";
    return "other";
}

std::string DeviceInfo::summary() const {
    std::ostringstream s;
    s << "[" << index << "] " << platform_name << " / " << name << " (" << type_name() << ", "
      << compute_units << " CU, " << (global_mem_bytes >> 20) << " MiB global, "
      << (local_mem_bytes >> 10) << " KiB local, max work-group " << max_work_group_size
      << ", driver " << driver_version << ")";
    return s.str();
}

std::vector<DeviceInfo> list_devices() {
    std::vector<cl::Platform> platforms;
    const cl_int err = cl::Platform::get(&platforms);
    // The ICD loader reports "no platforms" as an error code; that is an empty list, not a failure.
    if (err == -1001 /* CL_PLATFORM_NOT_FOUND_KHR */ || (err == CL_SUCCESS && platforms.empty()))
        return {};
    GCRAY_CL_ERR(err, "cl::Platform::get");

    std::vector<DeviceInfo> out;
    for (const cl::Platform& p : platforms) {
        std::vector<cl::Device> devices;
        const cl_int derr = p.getDevices(CL_DEVICE_TYPE_ALL, &devices);
        if (derr == CL_DEVICE_NOT_FOUND || devices.empty())
            continue;
        GCRAY_CL_ERR(derr, "cl::Platform::getDevices");
        for (const cl::Device& d : devices) {
            DeviceInfo info;
            info.index = static_cast<int>(out.size());
            info.platform = p;
            info.device = d;
            info.platform_name = platform_string(p, CL_PLATFORM_NAME);
            info.platform_version = platform_string(p, CL_PLATFORM_VERSION);
            info.name = device_string(d, CL_DEVICE_NAME);
            info.vendor = device_string(d, CL_DEVICE_VENDOR);
            info.driver_version = device_string(d, CL_DRIVER_VERSION);
            info.device_version = device_string(d, CL_DEVICE_VERSION);
            info.opencl_c_version = device_string(d, CL_DEVICE_OPENCL_C_VERSION);
            info.extensions = device_string(d, CL_DEVICE_EXTENSIONS);
            info.type = device_value<cl_device_type>(d, CL_DEVICE_TYPE);
            info.compute_units = device_value<cl_uint>(d, CL_DEVICE_MAX_COMPUTE_UNITS);
            info.max_clock_mhz = device_value<cl_uint>(d, CL_DEVICE_MAX_CLOCK_FREQUENCY);
            info.max_work_group_size = device_value<std::size_t>(d, CL_DEVICE_MAX_WORK_GROUP_SIZE);
            std::vector<cl::size_type> item_sizes;
            GCRAY_CL(d.getInfo(CL_DEVICE_MAX_WORK_ITEM_SIZES, &item_sizes));
            for (std::size_t i = 0; i < info.max_work_item_sizes.size() && i < item_sizes.size();
                 ++i)
                info.max_work_item_sizes[i] = item_sizes[i];
            info.global_mem_bytes = device_value<cl_ulong>(d, CL_DEVICE_GLOBAL_MEM_SIZE);
            info.local_mem_bytes = device_value<cl_ulong>(d, CL_DEVICE_LOCAL_MEM_SIZE);
            info.max_alloc_bytes = device_value<cl_ulong>(d, CL_DEVICE_MAX_MEM_ALLOC_SIZE);
            info.base_addr_align_bytes =
                device_value<cl_uint>(d, CL_DEVICE_MEM_BASE_ADDR_ALIGN) / 8u;
            info.local_mem_is_dedicated =
                device_value<cl_device_local_mem_type>(d, CL_DEVICE_LOCAL_MEM_TYPE) == CL_LOCAL;
            info.has_fp64 = contains(info.extensions, "cl_khr_fp64");
            out.push_back(std::move(info));
        }
    }
    return out;
}

DeviceInfo select_device(const std::string& selector_in) {
    std::vector<DeviceInfo> devices = list_devices();
    if (devices.empty())
        throw DeviceError(no_device_hint());

    std::string selector = selector_in;
    if (selector.empty()) {
        const char* env = std::getenv("GCRAY_DEVICE");
        if (env != nullptr)
            selector = env;
    }
    if (selector.empty()) {
        for (const DeviceInfo& d : devices)
            if (d.is_gpu())
                return d;
        return devices.front();
    }

    const bool numeric = std::all_of(selector.begin(), selector.end(),
                                     [](unsigned char c) { return std::isdigit(c) != 0; });
    if (numeric) {
        const long i = std::strtol(selector.c_str(), nullptr, 10);
        if (i >= 0 && i < static_cast<long>(devices.size()))
            return devices[static_cast<std::size_t>(i)];
    } else {
        const std::string needle = lower(selector);
        for (const DeviceInfo& d : devices)
            if (contains(lower(d.platform_name + " / " + d.name), needle))
                return d;
    }

    std::ostringstream msg;
    msg << "no OpenCL device matches selector '" << selector
        << "' (give an index or a substring of the platform/device name); devices:";
    for (const DeviceInfo& d : devices)
        msg << "\n  " << d.summary();
    throw DeviceError(msg.str());
}

} // namespace gcray
