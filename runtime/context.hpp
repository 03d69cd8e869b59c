// The runtime object: one device, its cl::Context, one in-order profiling queue, the program
// cache, the profiler, device allocation, blocking and non-blocking transfers, and typed kernel
// launches that bind every Tensor as (buffer, element offset).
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
    mutable cl::Kernel handle; // mutable: binding arguments changes launch state, not the kernel
    std::string name;
    cl_uint num_args = 0;
    std::size_t max_work_group_size = 0; // CL_KERNEL_WORK_GROUP_SIZE on this device
};

// What the context has done since it was opened; a training step reads the difference before and
// after to prove it allocated nothing and synchronised once.
struct RuntimeCounters {
    std::uint64_t launches = 0;       // kernels enqueued
    std::uint64_t allocations = 0;    // device buffers created
    std::uint64_t blocking_calls = 0; // host waits: blocking transfers, wait(), finish()
    std::uint64_t transfers = 0;      // host <-> device copies, blocking or not
};
// What happened between two readings: counters() after minus counters() before.
inline RuntimeCounters operator-(const RuntimeCounters& after, const RuntimeCounters& before) {
    return {after.launches - before.launches, after.allocations - before.allocations,
            after.blocking_calls - before.blocking_calls, after.transfers - before.transfers};
}

class Context {
  public:
    // Opens the device; selector as in select_device() ("" = $GCRAY_DEVICE or the default).
    explicit Context(const std::string& selector = "");
    explicit Context(const DeviceInfo& device);
    // Waits for the queue, then releases kernels, programs, the queue and the context in that
    // order (events the profiler holds first), so nothing outlives what it was made from.
    ~Context();
    Context(const Context&) = delete;
    Context& operator=(const Context&) = delete;

    const DeviceInfo& device() const { return device_; }
    const cl::Context& cl_context() const { return context_; }
    const cl::CommandQueue& queue() const { return queue_; }
    ProgramCache& programs() { return programs_; }
    Profiler& profiler() { return profiler_; }
    const RuntimeCounters& counters() const { return counters_; }

    // A kernel of a family built with these -D defines; built once, then served from memory.
    const Kernel& kernel(const std::string& family, const std::string& name,
                         const std::vector<std::string>& defines = {});
    // The same for source text that is not an embedded family (tests, tools).
    const Kernel& kernel_from_source(const std::string& label, const std::string& source,
                                     const std::string& name,
                                     const std::vector<std::string>& defines = {});

    // A tensor with a buffer of its own (tests and small tools; models use arenas).
    Tensor tensor(Shape shape, DType dtype = DType::f32, std::string name = "tensor");
    // A raw buffer of `bytes`, rounded up to a non-zero size. Counted in counters().allocations.
    cl::Buffer allocate(std::size_t bytes);

    // Scratch memory an op reuses across calls (e.g. packed GEMM panels), owned by this context
    // and keyed by name: the buffer grows (with headroom) when a call needs more, and is
    // otherwise reused. The in-order queue orders every launch that uses it, so reuse by the next
    // call is safe; two live uses of one key within a single call are not.
    Tensor scratch(const std::string& key, std::size_t elements, DType dtype = DType::f32);

    // Blocking host <-> device copies of a whole tensor view (at its offset). Sizes are checked.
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

    // Non-blocking copies: enqueued behind every earlier command (one in-order queue) and
    // returning their event. The host memory must stay valid and untouched until the event has
    // completed (wait(), finish(), or a later blocking call).
    cl::Event write_async(const Tensor& t, const void* host, std::size_t bytes);
    cl::Event read_async(const Tensor& t, void* host, std::size_t bytes);

    // Host waits, counted as blocking calls.
    void wait(const cl::Event& e);
    void wait(const std::vector<cl::Event>& events);
    void flush();
    void finish();

    // Enqueues a kernel. Arguments are bound in order: a Tensor -> two kernel arguments, its
    // buffer and its element offset (cl_uint), matching the kernels' "T* x, const uint x_off"
    // pairs; LocalBytes -> local memory; int, unsigned or float scalars (other scalar types are a
    // compile error). The global size is rounded up to a multiple of the local size; kernels
    // bound-check. Not thread-safe: one host thread drives a Context.
    template <class... Args>
    void launch(const Kernel& k, Range global, Range local, const Args&... args) {
        check_launch(k, global, local, (arity(args) + ... + 0u));
        cl_uint index = 0;
        (bind(k, index, args), ...);
        enqueue(k, global, local);
    }

  private:
    void open(const DeviceInfo& device);
    void check_launch(const Kernel& k, const Range& global, const Range& local,
                      std::size_t nargs) const;
    void enqueue(const Kernel& k, Range global, const Range& local);
    [[noreturn]] void bind_failed(const Kernel& k, cl_uint index, cl_int err) const;
    void bind_raw(const Kernel& k, cl_uint index, std::size_t size, const void* value) {
        const cl_int err = k.handle.setArg(index, size, value);
        if (err != CL_SUCCESS)
            bind_failed(k, index, err);
    }
    void bind(const Kernel& k, cl_uint& index, const Tensor& t);
    void bind(const Kernel& k, cl_uint& index, const LocalBytes& l) {
        bind_raw(k, index++, l.bytes, nullptr);
    }
    template <class T>
    void bind(const Kernel& k, cl_uint& index, const T& v) {
        static_assert(std::is_same_v<T, int> || std::is_same_v<T, unsigned> ||
                          std::is_same_v<T, float>,
                      "kernel scalars must be int, unsigned or float (cl_int, cl_uint, cl_float)");
        bind_raw(k, index++, sizeof(T), &v);
    }
    static constexpr unsigned arity(const Tensor&) { return 2; }
    template <class T>
    static constexpr unsigned arity(const T&) {
        return 1;
    }
    const Kernel& make_kernel(const cl::Program& program, const std::string& key,
                              const std::string& name);

    // Member order is release order in reverse: the profiler's events and the kernels go before
    // the programs, the queue and the context.
    DeviceInfo device_;
    cl::Context context_;
    cl::CommandQueue queue_;
    ProgramCache programs_;
    std::map<std::string, Kernel> kernels_;
    struct ScratchBuffer {
        cl::Buffer mem;
        std::size_t bytes = 0;
    };
    std::map<std::string, ScratchBuffer> scratch_;
    Profiler profiler_;
    RuntimeCounters counters_;
};

// Rounds n up to a multiple of m (m > 0).
inline std::size_t round_up(std::size_t n, std::size_t m) {
    return (n + m - 1) / m * m;
}

} // namespace gcray
