// Kernel sources: embedded at build time from kernels/*.cl, or read from $GCRAY_KERNEL_DIR.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace gcray {

namespace detail {
struct EmbeddedKernel {
    const char* family; // file stem, e.g. "gemm" for kernels/gemm.cl
    const char* source;
    std::size_t size;
};
extern const EmbeddedKernel kEmbeddedKernels[];
extern const std::size_t kEmbeddedKernelCount;
} // namespace detail

// The OpenCL C source of one kernel family. With $GCRAY_KERNEL_DIR set, reads
// $GCRAY_KERNEL_DIR/<family>.cl from disk (for kernel work without rebuilding); otherwise
// returns the embedded copy. Throws InvalidArgument for an unknown family or unreadable file.
std::string kernel_source(const std::string& family);

// Names of every embedded family, sorted.
std::vector<std::string> kernel_families();

} // namespace gcray
