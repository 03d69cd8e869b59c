// Context creation, allocation, transfers and the checked launch path.
#include "runtime/context.hpp"

#include <algorithm>
#include <sstream>

namespace gcray {

Context::Context(const std::string& selector) {
    open(select_device(selector));
}
Context::Context(const DeviceInfo& device) {
    open(device);
}

void Context::open(const DeviceInfo& device) {
    device_ = device;
    cl_int err = CL_SUCCESS;
    const cl_context_properties props[] = {
        CL_CONTEXT_PLATFORM, reinterpret_cast<cl_context_properties>(device_.platform), 0};
    context_ = clCreateContext(props, 1, &device_.device, nullptr, nullptr, &err);
    GCRAY_CL_ERR(err, "clCreateContext");
    // In-order queue with profiling always on: the cost is small and timings are then available
    // for any launch without rebuilding the queue.
    queue_ = clCreateCommandQueue(context_, device_.device, CL_QUEUE_PROFILING_ENABLE, &err);
    if (err != CL_SUCCESS) {
        clReleaseContext(context_);
        GCRAY_CL_ERR(err, "clCreateCommandQueue");
    }
    programs_ = std::make_unique<ProgramCache>(context_, device_,
                                               DiskCachePolicy::from_environment(device_));
}

Context::~Context() {
    if (queue_ != nullptr)
        clFinish(queue_);
    profiler_.clear();
    scratch_.clear();
    for (auto& kv : kernels_)
        clReleaseKernel(kv.second.handle);
    kernels_.clear();
    programs_.reset();
    if (queue_ != nullptr)
        clReleaseCommandQueue(queue_);
    if (context_ != nullptr)
        clReleaseContext(context_);
}

const Kernel& Context::make_kernel(cl_program program, const std::string& key,
                                   const std::string& name) {
    cl_int err = CL_SUCCESS;
    Kernel k;
    k.name = name;
    k.handle = clCreateKernel(program, name.c_str(), &err);
    GCRAY_CL_ERR(err, ("clCreateKernel(" + name + ")").c_str());
    GCRAY_CL(
        clGetKernelInfo(k.handle, CL_KERNEL_NUM_ARGS, sizeof(k.num_args), &k.num_args, nullptr));
    GCRAY_CL(clGetKernelWorkGroupInfo(k.handle, device_.device, CL_KERNEL_WORK_GROUP_SIZE,
                                      sizeof(k.max_work_group_size), &k.max_work_group_size,
                                      nullptr));
    return kernels_.emplace(key, k).first->second;
}

const Kernel& Context::kernel(const std::string& family, const std::string& name,
                              const std::vector<std::string>& defines) {
    std::string key = family + "::" + name;
    for (const std::string& d : defines)
        key += " " + d;
    auto it = kernels_.find(key);
    if (it != kernels_.end())
        return it->second;
    return make_kernel(programs_->get(family, defines), key, name);
}

const Kernel& Context::kernel_from_source(const std::string& label, const std::string& source,
                                          const std::string& name,
                                          const std::vector<std::string>& defines) {
    const std::string key = "src:" + programs_->key(source, defines) + "::" + name;
    auto it = kernels_.find(key);
    if (it != kernels_.end())
        return it->second;
    return make_kernel(programs_->get_source(label, source, defines), key, name);
}

std::shared_ptr<MemObject> Context::allocate(std::size_t bytes) {
    if (bytes > device_.max_alloc_bytes)
        throw InvalidArgument("allocation of " + std::to_string(bytes) +
                              " bytes exceeds the device's maximum single allocation of " +
                              std::to_string(device_.max_alloc_bytes) + " bytes");
    cl_int err = CL_SUCCESS;
    cl_mem m = clCreateBuffer(context_, CL_MEM_READ_WRITE, bytes == 0 ? 4 : bytes, nullptr, &err);
    GCRAY_CL_ERR(err, "clCreateBuffer");
    return std::make_shared<MemObject>(m);
}

Tensor Context::tensor(Shape shape, DType dtype, std::string name) {
    const std::size_t bytes = shape_numel(shape) * dtype_size(dtype);
    return Tensor(allocate(bytes), nullptr, 0, std::move(shape), dtype, std::move(name));
}

Tensor Context::scratch(const std::string& key, std::size_t elements, DType dtype) {
    const std::size_t bytes = std::max<std::size_t>(elements, 1) * dtype_size(dtype);
    ScratchBuffer& b = scratch_[key];
    if (b.bytes < bytes) {
        // A quarter of headroom so a run of slightly growing calls does not reallocate each time.
        const std::size_t want = std::max(
            bytes, std::min(bytes + bytes / 4, static_cast<std::size_t>(device_.max_alloc_bytes)));
        b.mem.reset(); // release the old buffer before allocating the larger one
        b.mem = allocate(want);
        b.bytes = want;
    }
    return Tensor(b.mem, nullptr, 0, {static_cast<std::int64_t>(elements)}, dtype,
                  "scratch." + key);
}

void Context::write(const Tensor& t, const void* host, std::size_t bytes) {
    if (bytes != t.bytes())
        throw InvalidArgument("write to tensor '" + t.name() + "' of " + std::to_string(t.bytes()) +
                              " bytes from a host buffer of " + std::to_string(bytes) + " bytes");
    if (bytes == 0)
        return;
    GCRAY_CL(clEnqueueWriteBuffer(queue_, t.mem(), CL_TRUE, 0, bytes, host, 0, nullptr, nullptr));
}

void Context::read(const Tensor& t, void* host, std::size_t bytes) {
    if (bytes != t.bytes())
        throw InvalidArgument("read of tensor '" + t.name() + "' of " + std::to_string(t.bytes()) +
                              " bytes into a host buffer of " + std::to_string(bytes) + " bytes");
    if (bytes == 0)
        return;
    GCRAY_CL(clEnqueueReadBuffer(queue_, t.mem(), CL_TRUE, 0, bytes, host, 0, nullptr, nullptr));
}

void Context::check_launch(const Kernel& k, const Range& global, const Range& local,
                           std::size_t nargs) const {
    if (nargs != k.num_args)
        throw InvalidArgument("kernel '" + k.name + "' takes " + std::to_string(k.num_args) +
                              " arguments but the launch passes " + std::to_string(nargs));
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

void Context::bind_raw(const Kernel& k, cl_uint index, std::size_t size, const void* value) {
    const cl_int err = clSetKernelArg(k.handle, index, size, value);
    if (err != CL_SUCCESS)
        throw ClError(err, "clSetKernelArg(" + k.name + ", " + std::to_string(index) + ")",
                      __FILE__, __LINE__);
}

void Context::bind(const Kernel& k, cl_uint index, const Tensor& t) {
    if (!t)
        throw InvalidArgument("kernel '" + k.name + "': argument " + std::to_string(index) +
                              " is an empty tensor");
    cl_mem m = t.mem();
    bind_raw(k, index, sizeof(cl_mem), &m);
}

void Context::enqueue(const Kernel& k, Range global, const Range& local) {
    for (cl_uint d = 0; d < global.dims; ++d) {
        if (global.size[d] == 0)
            return; // nothing to do; OpenCL 1.2 rejects empty ranges
        global.size[d] = round_up(global.size[d], local.size[d]);
    }
    cl_event ev = nullptr;
    const cl_int err =
        clEnqueueNDRangeKernel(queue_, k.handle, global.dims, nullptr, global.size.data(),
                               local.size.data(), 0, nullptr, profiler_.enabled() ? &ev : nullptr);
    if (err != CL_SUCCESS)
        throw ClError(err, "clEnqueueNDRangeKernel(" + k.name + ")", __FILE__, __LINE__);
    if (ev != nullptr)
        profiler_.record(k.name, ev);
}

void Context::flush() {
    GCRAY_CL(clFlush(queue_));
}
void Context::finish() {
    GCRAY_CL(clFinish(queue_));
}

} // namespace gcray
