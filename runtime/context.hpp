// The runtime object: one device, its context, one in-order profiling queue, the program cache,
// the profiler, device allocation and typed kernel launches.
#pragma once

#include "runtime/cl.hpp"
#include "runtime/device.hpp"
#include "runtime/error.hpp"
#include "runtime/profiler.hpp"
#include "runtime/program_cache.hpp"
#include "runtime/tensor.hpp"

#include <array>
#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

namespace gcray {

// An NDRange of 1 to 3 dimensions.
struct Range {
    Range(std::size_t x) : dims(1), size{x, 1, 1} {}
    Range(std::size_t x, std::size_t y) : dims(2), size{x, y, 1} {}
    Range(std::size_t x, std::size_t y, std::size_t z) : dims(3), size{x, y, z} {}
    cl_uint dims;
    std::array<std::size_t, 3> size;
};

// A __local buffer argument of this many bytes.
struct LocalBytes {
    std::size_t bytes;
};

// A built kernel and what the launch checks need to know about it.
struct Kernel {
    cl_kernel handle = nullptr;
    std::string name;
    cl_uint num_args = 0;
    std::size_t max_work_group_size = 0; // CL_KERNEL_WORK_GROUP_SIZE on this device
};

class Context {
  public:
    // Opens the device; selector as in select_device() ("" = $GCRAY_DEVICE or the default).
    explicit Context(const std::string& selector = "");
    explicit Context(const DeviceInfo& device);
    ~Context();
    Context(const Context&) = delete;
    Context& operator=(const Context&) = delete;

    const DeviceInfo& device() const { return device_; }
    cl_context cl_ctx() const { return context_; }
    cl_command_queue queue() const { return queue_; }
    ProgramCache& programs() { return *programs_; }
    Profiler& profiler() { return profiler_; }

    // A kernel of a family built with these -D defines; built once, then served from memory.
    const Kernel& kernel(const std::string& family, const std::string& name,
                         const std::vector<std::string>& defines = {});
    // The same for source text that is not an embedded family (tests, tools).
    const Kernel& kernel_from_source(const std::string& label, const std::string& source,
                                     const std::string& name,
                                     const std::vector<std::string>& defines = {});

    // A tensor with a buffer of its own (tests and small tools; models use arenas).
    Tensor tensor(Shape shape, DType dtype = DType::f32, std::string name = "tensor");
    // A raw buffer of `bytes`, rounded up to a non-zero size.
    std::shared_ptr<MemObject> allocate(std::size_t bytes);

    // Scratch memory an op reuses across calls (e.g. packed GEMM panels), owned by this context
    // and keyed by name: the buffer grows (with headroom) when a call needs more, and is
    // otherwise reused. The in-order queue orders every launch that uses it, so reuse by the next
    // call is safe; two live uses of one key within a single call are not.
    Tensor scratch(const std::string& key, std::size_t elements, DType dtype = DType::f32);

    // Blocking host <-> device copies of a whole tensor. Sizes are checked.
    void write(const Tensor& t, const void* host, std::size_t bytes);
    void read(const Tensor& t, void* host, std::size_t bytes);
    template <class T>
    void write(const Tensor& t, const std::vector<T>& host) {
        write(t, host.data(), host.size() * sizeof(T));
    }
    template <class T>
    std::vector<T> read(const Tensor& t) {
        std::vector<T> host(t.bytes() / sizeof(T));
        read(t, host.data(), host.size() * sizeof(T));
        return host;
    }

    // Enqueues a kernel. Arguments are bound in order: Tensor -> its cl_mem, LocalBytes -> local
    // memory, and int, unsigned or float scalars (other scalar types are a compile error). The
    // global size is rounded up to a multiple of the local size; kernels bound-check.
    template <class... Args>
    void launch(const Kernel& k, Range global, Range local, const Args&... args) {
        check_launch(k, global, local, sizeof...(Args));
        cl_uint index = 0;
        (bind(k, index++, args), ...);
        enqueue(k, global, local);
    }

    void flush();
    void finish();

  private:
    void open(const DeviceInfo& device);
    void check_launch(const Kernel& k, const Range& global, const Range& local,
                      std::size_t nargs) const;
    void enqueue(const Kernel& k, Range global, const Range& local);
    void bind_raw(const Kernel& k, cl_uint index, std::size_t size, const void* value);
    void bind(const Kernel& k, cl_uint index, const Tensor& t);
    void bind(const Kernel& k, cl_uint index, const LocalBytes& l) {
        bind_raw(k, index, l.bytes, nullptr);
    }
    template <class T>
    void bind(const Kernel& k, cl_uint index, const T& v) {
        static_assert(std::is_same_v<T, int> || std::is_same_v<T, unsigned> ||
                          std::is_same_v<T, float>,
                      "kernel scalars must be int, unsigned or float (cl_int, cl_uint, cl_float)");
        bind_raw(k, index, sizeof(T), &v);
    }
    const Kernel& make_kernel(cl_program program, const std::string& key, const std::string& name);

    DeviceInfo device_;
    cl_context context_ = nullptr;
    cl_command_queue queue_ = nullptr;
    std::unique_ptr<ProgramCache> programs_;
    Profiler profiler_;
    std::map<std::string, Kernel> kernels_;
    struct ScratchBuffer {
        std::shared_ptr<MemObject> mem;
        std::size_t bytes = 0;
    };
    std::map<std::string, ScratchBuffer> scratch_;
};

// Rounds n up to a multiple of m (m > 0).
inline std::size_t round_up(std::size_t n, std::size_t m) {
    return (n + m - 1) / m * m;
}

} // namespace gcray
