// Error names and messages for OpenCL failures.
#include "runtime/error.hpp"

#include <sstream>

namespace gcray {

const char* cl_error_name(cl_int code) {
    switch (code) {
#define GCRAY_CASE(name)                                                                           \
    case name:                                                                                     \
        return #name;
        GCRAY_CASE(CL_SUCCESS)
        GCRAY_CASE(CL_DEVICE_NOT_FOUND)
        GCRAY_CASE(CL_DEVICE_NOT_AVAILABLE)
        GCRAY_CASE(CL_COMPILER_NOT_AVAILABLE)
        GCRAY_CASE(CL_MEM_OBJECT_ALLOCATION_FAILURE)
        GCRAY_CASE(CL_OUT_OF_RESOURCES)
        GCRAY_CASE(CL_OUT_OF_HOST_MEMORY)
        GCRAY_CASE(CL_PROFILING_INFO_NOT_AVAILABLE)
        GCRAY_CASE(CL_MEM_COPY_OVERLAP)
        GCRAY_CASE(CL_IMAGE_FORMAT_MISMATCH)
        GCRAY_CASE(CL_IMAGE_FORMAT_NOT_SUPPORTED)
        GCRAY_CASE(CL_BUILD_PROGRAM_FAILURE)
        GCRAY_CASE(CL_MAP_FAILURE)
        GCRAY_CASE(CL_MISALIGNED_SUB_BUFFER_OFFSET)
        GCRAY_CASE(CL_EXEC_STATUS_ERROR_FOR_EVENTS_IN_WAIT_LIST)
        GCRAY_CASE(CL_COMPILE_PROGRAM_FAILURE)
        GCRAY_CASE(CL_LINKER_NOT_AVAILABLE)
        GCRAY_CASE(CL_LINK_PROGRAM_FAILURE)
        GCRAY_CASE(CL_DEVICE_PARTITION_FAILED)
        GCRAY_CASE(CL_KERNEL_ARG_INFO_NOT_AVAILABLE)
        GCRAY_CASE(CL_INVALID_VALUE)
        GCRAY_CASE(CL_INVALID_DEVICE_TYPE)
        GCRAY_CASE(CL_INVALID_PLATFORM)
        GCRAY_CASE(CL_INVALID_DEVICE)
        GCRAY_CASE(CL_INVALID_CONTEXT)
        GCRAY_CASE(CL_INVALID_QUEUE_PROPERTIES)
        GCRAY_CASE(CL_INVALID_COMMAND_QUEUE)
        GCRAY_CASE(CL_INVALID_HOST_PTR)
        GCRAY_CASE(CL_INVALID_MEM_OBJECT)
        GCRAY_CASE(CL_INVALID_IMAGE_FORMAT_DESCRIPTOR)
        GCRAY_CASE(CL_INVALID_IMAGE_SIZE)
        GCRAY_CASE(CL_INVALID_SAMPLER)
        GCRAY_CASE(CL_INVALID_BINARY)
        GCRAY_CASE(CL_INVALID_BUILD_OPTIONS)
        GCRAY_CASE(CL_INVALID_PROGRAM)
        GCRAY_CASE(CL_INVALID_PROGRAM_EXECUTABLE)
        GCRAY_CASE(CL_INVALID_KERNEL_NAME)
        GCRAY_CASE(CL_INVALID_KERNEL_DEFINITION)
        GCRAY_CASE(CL_INVALID_KERNEL)
        GCRAY_CASE(CL_INVALID_ARG_INDEX)
        GCRAY_CASE(CL_INVALID_ARG_VALUE)
        GCRAY_CASE(CL_INVALID_ARG_SIZE)
        GCRAY_CASE(CL_INVALID_KERNEL_ARGS)
        GCRAY_CASE(CL_INVALID_WORK_DIMENSION)
        GCRAY_CASE(CL_INVALID_WORK_GROUP_SIZE)
        GCRAY_CASE(CL_INVALID_WORK_ITEM_SIZE)
        GCRAY_CASE(CL_INVALID_GLOBAL_OFFSET)
        GCRAY_CASE(CL_INVALID_EVENT_WAIT_LIST)
        GCRAY_CASE(CL_INVALID_EVENT)
        GCRAY_CASE(CL_INVALID_OPERATION)
        GCRAY_CASE(CL_INVALID_GL_OBJECT)
        GCRAY_CASE(CL_INVALID_BUFFER_SIZE)
        GCRAY_CASE(CL_INVALID_MIP_LEVEL)
        GCRAY_CASE(CL_INVALID_GLOBAL_WORK_SIZE)
        GCRAY_CASE(CL_INVALID_PROPERTY)
        GCRAY_CASE(CL_INVALID_IMAGE_DESCRIPTOR)
        GCRAY_CASE(CL_INVALID_COMPILER_OPTIONS)
        GCRAY_CASE(CL_INVALID_LINKER_OPTIONS)
        GCRAY_CASE(CL_INVALID_DEVICE_PARTITION_COUNT)
#undef GCRAY_CASE
    case -1001:
        return "CL_PLATFORM_NOT_FOUND_KHR";
    default:
        return "CL_UNKNOWN_ERROR";
    }
}

static std::string cl_error_message(cl_int code, const std::string& call, const char* file,
                                    int line) {
    std::ostringstream s;
    s << "OpenCL error " << cl_error_name(code) << " (" << code << ") in " << call << " at " << file
      << ":" << line;
    return s.str();
}

ClError::ClError(cl_int code, std::string call, const char* file, int line)
    : Error(cl_error_message(code, call, file, line)), code_(code), call_(std::move(call)) {}

BuildError::BuildError(const std::string& program, const std::string& options,
                       const std::string& log)
    : Error("failed to build OpenCL program '" + program + "' with options [" + options +
            "]; build log:\n" + log),
      log_(log) {}

namespace detail {
void throw_cl_error(cl_int code, const char* call, const char* file, int line) {
    throw ClError(code, call, file, line);
}
} // namespace detail

} // namespace gcray
