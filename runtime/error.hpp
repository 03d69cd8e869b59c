// Exceptions thrown by the library. The library never exits; tools map these to exit codes.
#pragma once

#include "runtime/cl.hpp"

#include <stdexcept>
#include <string>

namespace gcray {

// Base of every gcray error.
class Error : public std::runtime_error {
  public:
    using std::runtime_error::runtime_error;
};

// No usable OpenCL platform/device, or a selector that matches none (tool exit code 3).
class DeviceError : public Error {
  public:
    using Error::Error;
};

// A failed OpenCL call: keeps the error code, its name, the call text and where it was made.
class ClError : public Error {
  public:
    ClError(cl_int code, std::string call, const char* file, int line);
    cl_int code() const { return code_; }
    const std::string& call() const { return call_; }

  private:
    cl_int code_;
    std::string call_;
};

// A kernel program that failed to compile; what() includes the full build log.
class BuildError : public Error {
  public:
    BuildError(const std::string& program, const std::string& options, const std::string& log);
    const std::string& log() const { return log_; }

  private:
    std::string log_;
};

// A call into the library with arguments that cannot work (wrong shape, undersized buffer).
class InvalidArgument : public Error {
  public:
    using Error::Error;
};

// Symbolic name of an OpenCL error code, e.g. "CL_OUT_OF_RESOURCES".
const char* cl_error_name(cl_int code);

namespace detail {
[[noreturn]] void throw_cl_error(cl_int code, const char* call, const char* file, int line);
inline void check_cl(cl_int code, const char* call, const char* file, int line) {
    if (code != CL_SUCCESS)
        throw_cl_error(code, call, file, line);
}
} // namespace detail

} // namespace gcray

// Checks an OpenCL call that returns cl_int.
#define GCRAY_CL(call) ::gcray::detail::check_cl((call), #call, __FILE__, __LINE__)
// Checks the error code written by an OpenCL call that returns an object.
#define GCRAY_CL_ERR(err, what) ::gcray::detail::check_cl((err), (what), __FILE__, __LINE__)
