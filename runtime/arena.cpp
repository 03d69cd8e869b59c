// Arena planning and views into one buffer.
#include "runtime/arena.hpp"

#include "runtime/context.hpp"

namespace gcray {

ArenaLayout::ArenaLayout(std::size_t alignment_bytes)
    : alignment_(round_up(alignment_bytes < 4 ? 4 : alignment_bytes, 4)) {}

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

Arena::Arena(Context& ctx, ArenaLayout layout, std::string role)
    : layout_(std::move(layout)), role_(std::move(role)) {
    // Rounded to whole floats so the flat view covers every byte.
    const std::size_t total = round_up(layout_.bytes(), 4);
    buffer_ = ctx.allocate(total);
    flat_ = Tensor(buffer_, 0, {static_cast<std::int64_t>(total / 4)}, DType::f32, role_ + ".flat");
    views_.reserve(layout_.slots().size());
    for (const ArenaLayout::Slot& s : layout_.slots())
        views_.emplace_back(buffer_, s.offset_bytes / dtype_size(s.dtype), s.shape, s.dtype,
                            role_ + "." + s.name);
}

const Tensor& Arena::get(const std::string& name) const {
    return views_.at(layout_.find(name));
}

Tensor Arena::view(std::size_t slot, Shape shape) const {
    const Tensor& t = views_.at(slot);
    if (shape_numel(shape) > t.numel())
        throw InvalidArgument("arena slot '" + t.name() + "' was planned for " +
                              shape_string(t.shape()) + "; " + shape_string(shape) +
                              " does not fit (plan the largest case)");
    return t.prefix(std::move(shape));
}

Tensor Arena::view(const std::string& name, Shape shape) const {
    return view(layout_.find(name), std::move(shape));
}

} // namespace gcray
