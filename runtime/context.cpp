// Context creation, allocation, transfers and the checked launch path.
#include "runtime/context.hpp"

#include <algorithm>
#include <climits>
#include <sstream>

namespace gcray {
namespace {

cl::Context make_context(const DeviceInfo& d) {
    cl_int err = CL_SUCCESS;
    const cl_context_properties props[] = {
        CL_CONTEXT_PLATFORM, reinterpret_cast<cl_context_properties>(d.platform()), 0};
    cl::Context c(std::vector<cl::Device>{d.device}, props, nullptr, nullptr, &err);
    GCRAY_CL_ERR(err, "cl::Context");
    return c;
}

cl::CommandQueue make_queue(const cl::Context& c, const DeviceInfo& d) {
    // In-order queue with profiling always on: the cost is small and timings are then available
    // for any launch without rebuilding the queue.
    cl_int err = CL_SUCCESS;
    cl::CommandQueue q(c, d.device, CL_QUEUE_PROFILING_ENABLE, &err);
    GCRAY_CL_ERR(err, "cl::CommandQueue");
    return q;
}

void check_transfer(const Tensor& t, std::size_t bytes, const char* what) {
    if (!t)
        throw InvalidArgument(std::string(what) + " of an empty tensor");
    if (bytes != t.bytes())
        throw InvalidArgument(std::string(what) + " of tensor '" + t.name() + "' of " +
                              std::to_string(t.bytes()) + " bytes with a host buffer of " +
                              std::to_string(bytes) + " bytes");
}

} // namespace

Context::Context(const std::string& selector) : Context(select_device(selector)) {}

Context::Context(const DeviceInfo& device)
    : device_(device), context_(make_context(device_)), queue_(make_queue(context_, device_)),
      programs_(context_, device_, DiskCachePolicy::from_environment(device_)) {}

Context::~Context() {
    // Nothing may still run on buffers or kernels about to be released; errors cannot escape a
    // destructor and a failed finish leaves nothing better to do than to release.
    if (queue_() != nullptr)
        queue_.finish();
    profiler_.clear();
}

const Kernel& Context::make_kernel(const cl::Program& program, const std::string& key,
                                   const std::string& name) {
    cl_int err = CL_SUCCESS;
    Kernel k;
    k.name = name;
    k.handle = cl::Kernel(program, name.c_str(), &err);
    GCRAY_CL_ERR(err, ("cl::Kernel(" + name + ")").c_str());
    GCRAY_CL(k.handle.getInfo(CL_KERNEL_NUM_ARGS, &k.num_args));
    GCRAY_CL(k.handle.getWorkGroupInfo(device_.device, CL_KERNEL_WORK_GROUP_SIZE,
                                       &k.max_work_group_size));
    return kernels_.emplace(key, std::move(k)).first->second;
}

const Kernel& Context::kernel(const std::string& family, const std::string& name,
                              const std::vector<std::string>& defines) {
    std::string key;
    key.reserve(family.size() + name.size() + 2 + defines.size() * 16);
    key += family;
    key += "::";
    key += name;
    for (const std::string& d : defines) {
        key += ' ';
        key += d;
    }
    auto it = kernels_.find(key);
    if (it != kernels_.end())
        return it->second;
    return make_kernel(programs_.get(family, defines), key, name);
}

const Kernel& Context::kernel_from_source(const std::string& label, const std::string& source,
                                          const std::string& name,
                                          const std::vector<std::string>& defines) {
    const std::string key = "src:" + programs_.key(source, defines) + "::" + name;
    auto it = kernels_.find(key);
    if (it != kernels_.end())
        return it->second;
    return make_kernel(programs_.get_source(label, source, defines), key, name);
}

cl::Buffer Context::allocate(std::size_t bytes) {
    if (bytes > device_.max_alloc_bytes)
        throw InvalidArgument("allocation of " + std::to_string(bytes) +
                              " bytes exceeds the device's maximum single allocation of " +
                              std::to_string(device_.max_alloc_bytes) + " bytes");
    cl_int err = CL_SUCCESS;
    cl::Buffer b(context_, CL_MEM_READ_WRITE, bytes == 0 ? 4 : bytes, nullptr, &err);
    GCRAY_CL_ERR(err, ("cl::Buffer(" + std::to_string(bytes) + " bytes)").c_str());
    ++counters_.allocations;
    return b;
}

Tensor Context::tensor(Shape shape, DType dtype, std::string name) {
    const std::size_t bytes = shape_numel(shape) * dtype_size(dtype);
    return Tensor(allocate(bytes), 0, std::move(shape), dtype, std::move(name));
}

Tensor Context::scratch(const std::string& key, std::size_t elements, DType dtype) {
    const std::size_t bytes = std::max<std::size_t>(elements, 1) * dtype_size(dtype);
    ScratchBuffer& b = scratch_[key];
    if (b.bytes < bytes) {
        // A quarter of headroom so a run of slightly growing calls does not reallocate each time.
        const std::size_t want = std::max(
            bytes, std::min(bytes + bytes / 4, static_cast<std::size_t>(device_.max_alloc_bytes)));
        b.mem = cl::Buffer(); // release the old buffer before allocating the larger one
        b.mem = allocate(want);
        b.bytes = want;
    }
    return Tensor(b.mem, 0, {static_cast<std::int64_t>(elements)}, dtype, "scratch." + key);
}

void Context::write(const Tensor& t, const void* host, std::size_t bytes) {
    check_transfer(t, bytes, "write");
    if (bytes == 0)
        return;
    ++counters_.transfers;
    ++counters_.blocking_calls;
    GCRAY_CL(queue_.enqueueWriteBuffer(t.buffer(), CL_TRUE, t.offset_bytes(), bytes, host));
}

void Context::read(const Tensor& t, void* host, std::size_t bytes) {
    check_transfer(t, bytes, "read");
    if (bytes == 0)
        return;
    ++counters_.transfers;
    ++counters_.blocking_calls;
    GCRAY_CL(queue_.enqueueReadBuffer(t.buffer(), CL_TRUE, t.offset_bytes(), bytes, host));
}

cl::Event Context::write_async(const Tensor& t, const void* host, std::size_t bytes) {
    check_transfer(t, bytes, "write_async");
    cl::Event e;
    if (bytes == 0) {
        GCRAY_CL(queue_.enqueueMarkerWithWaitList(nullptr, &e));
        return e;
    }
    ++counters_.transfers;
    GCRAY_CL(queue_.enqueueWriteBuffer(t.buffer(), CL_FALSE, t.offset_bytes(), bytes, host, nullptr,
                                       &e));
    return e;
}

cl::Event Context::read_async(const Tensor& t, void* host, std::size_t bytes) {
    check_transfer(t, bytes, "read_async");
    cl::Event e;
    if (bytes == 0) {
        GCRAY_CL(queue_.enqueueMarkerWithWaitList(nullptr, &e));
        return e;
    }
    ++counters_.transfers;
    GCRAY_CL(
        queue_.enqueueReadBuffer(t.buffer(), CL_FALSE, t.offset_bytes(), bytes, host, nullptr, &e));
    return e;
}

void Context::wait(const cl::Event& e) {
    ++counters_.blocking_calls;
    GCRAY_CL(e.wait());
}

void Context::wait(const std::vector<cl::Event>& events) {
    if (events.empty())
        return;
    ++counters_.blocking_calls;
    GCRAY_CL(cl::Event::waitForEvents(events));
}

void Context::flush() {
    GCRAY_CL(queue_.flush());
}

void Context::finish() {
    ++counters_.blocking_calls;
    GCRAY_CL(queue_.finish());
}

void Context::check_launch(const Kernel& k, const Range& global, const Range& local,
                           std::size_t nargs) const {
    if (nargs != k.num_args)
        throw InvalidArgument("kernel '" + k.name + "' takes " + std::to_string(k.num_args) +
                              " arguments but the launch binds " + std::to_string(nargs) +
                              " (each tensor binds two: buffer and element offset)");
    if (global.dims != local.dims)
        throw InvalidArgument("kernel '" + k.name + "': global and local ranges differ in rank");
    std::size_t group = 1;
    for (cl_uint d = 0; d < local.dims; ++d) {
        if (local.size[d] == 0 || local.size[d] > device_.max_work_item_sizes[d])
            throw InvalidArgument("kernel '" + k.name + "': local size " +
                                  std::to_string(local.size[d]) + " in dimension " +
                                  std::to_string(d) + " is not supported by the device");
        group *= local.size[d];
    }
    if (group > k.max_work_group_size)
        throw InvalidArgument("kernel '" + k.name + "': work-group of " + std::to_string(group) +
                              " items exceeds this kernel's limit of " +
                              std::to_string(k.max_work_group_size) + " on " + device_.name);
}

void Context::bind_failed(const Kernel& k, cl_uint index, cl_int err) const {
    throw ClError(err, "clSetKernelArg(" + k.name + ", " + std::to_string(index) + ")", __FILE__,
                  __LINE__);
}

void Context::bind(const Kernel& k, cl_uint& index, const Tensor& t) {
    if (!t)
        throw InvalidArgument("kernel '" + k.name + "': argument " + std::to_string(index) +
                              " is an empty tensor");
    if (t.offset() > UINT_MAX)
        throw InvalidArgument("kernel '" + k.name + "': tensor '" + t.name() + "' at element " +
                              std::to_string(t.offset()) +
                              " is beyond the 32-bit offsets kernels take");
    const cl_mem m = t.mem();
    const cl_uint offset = static_cast<cl_uint>(t.offset());
    bind_raw(k, index++, sizeof(cl_mem), &m);
    bind_raw(k, index++, sizeof(cl_uint), &offset);
}

void Context::enqueue(const Kernel& k, Range global, const Range& local) {
    for (cl_uint d = 0; d < global.dims; ++d) {
        if (global.size[d] == 0)
            return; // nothing to do; OpenCL 1.2 rejects empty ranges
        global.size[d] = round_up(global.size[d], local.size[d]);
    }
    const auto range = [](const Range& r) {
        return r.dims == 1   ? cl::NDRange(r.size[0])
               : r.dims == 2 ? cl::NDRange(r.size[0], r.size[1])
                             : cl::NDRange(r.size[0], r.size[1], r.size[2]);
    };
    const bool timed = profiler_.enabled();
    cl::Event ev;
    const cl_int err = queue_.enqueueNDRangeKernel(k.handle, cl::NullRange, range(global),
                                                   range(local), nullptr, timed ? &ev : nullptr);
    if (err != CL_SUCCESS)
        throw ClError(err, "clEnqueueNDRangeKernel(" + k.name + ")", __FILE__, __LINE__);
    ++counters_.launches;
    if (timed)
        profiler_.record(k.name, std::move(ev));
}

} // namespace gcray
