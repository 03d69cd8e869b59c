// Arena planning and sub-buffer creation.
#include "runtime/arena.hpp"

#include "runtime/context.hpp"

namespace gcray {

ArenaLayout::ArenaLayout(std::size_t alignment_bytes)
    : alignment_(alignment_bytes < 4 ? 4 : alignment_bytes) {}

std::size_t ArenaLayout::add(const std::string& name, Shape shape, DType dtype) {
    if (by_name_.count(name))
        throw InvalidArgument("arena already has a tensor named '" + name + "'");
    const std::size_t bytes = shape_numel(shape) * dtype_size(dtype);
    const std::size_t offset = round_up(bytes_, alignment_);
    slots_.push_back({name, std::move(shape), dtype, offset});
    bytes_ = offset + bytes;
    by_name_[name] = slots_.size() - 1;
    return slots_.size() - 1;
}

std::size_t ArenaLayout::find(const std::string& name) const {
    auto it = by_name_.find(name);
    if (it == by_name_.end())
        throw InvalidArgument("arena has no tensor named '" + name + "'");
    return it->second;
}

Arena::Arena(Context& ctx, const ArenaLayout& layout, std::string role)
    : layout_(&layout), role_(std::move(role)) {
    const std::size_t align = ctx.device().base_addr_align_bytes;
    if (align != 0 && layout.alignment() % align != 0)
        throw InvalidArgument(
            "arena '" + role_ + "': layout alignment " + std::to_string(layout.alignment()) +
            " is not a multiple of the device's base address alignment " + std::to_string(align));
    // Rounded to whole floats so the flat view covers every byte.
    const std::size_t total = round_up(layout.bytes(), 4);
    buffer_ = ctx.allocate(total);
    flat_ = Tensor(buffer_, nullptr, 0, {static_cast<std::int64_t>(total / 4)}, DType::f32,
                   role_ + ".flat");
    for (const ArenaLayout::Slot& s : layout.slots()) {
        const std::size_t bytes = shape_numel(s.shape) * dtype_size(s.dtype);
        cl_buffer_region region{s.offset_bytes, bytes == 0 ? dtype_size(s.dtype) : bytes};
        cl_int err = CL_SUCCESS;
        cl_mem sub = clCreateSubBuffer(buffer_->get(), CL_MEM_READ_WRITE,
                                       CL_BUFFER_CREATE_TYPE_REGION, &region, &err);
        GCRAY_CL_ERR(err, ("clCreateSubBuffer(" + role_ + "." + s.name + ")").c_str());
        views_.emplace_back(std::make_shared<MemObject>(sub), buffer_, s.offset_bytes, s.shape,
                            s.dtype, role_ + "." + s.name);
    }
}

const Tensor& Arena::get(const std::string& name) const {
    return views_.at(layout_->find(name));
}

} // namespace gcray
