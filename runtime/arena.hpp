// Arenas: one flat device allocation per role, with named tensors as views at element offsets.
// A layout is planned first (names, shapes, offsets) and can back several arenas, so parameters,
// their gradients and the AdamW moments share one layout and one fill/update covers each role.
// The activation arena is planned the same way: each layer declares its slots once for the
// largest case it will run (ArenaLayout::add), smaller cases take a prefix of the same slot
// (Arena::view), and nothing is allocated after the arena exists.
#pragma once

#include "runtime/tensor.hpp"

#include <cstddef>
#include <map>
#include <string>
#include <vector>

namespace gcray {

class Context;

class ArenaLayout {
  public:
    // alignment_bytes: every tensor's offset is a multiple of it (at least 4; 64 keeps slots on
    // their own cache lines and lets kernels use aligned vector loads on slot starts).
    explicit ArenaLayout(std::size_t alignment_bytes = 64);

    // Adds a tensor and returns its slot index. Names must be unique.
    std::size_t add(const std::string& name, Shape shape, DType dtype = DType::f32);

    struct Slot {
        std::string name;
        Shape shape; // the largest case
        DType dtype;
        std::size_t offset_bytes;
    };
    const std::vector<Slot>& slots() const { return slots_; }
    std::size_t bytes() const { return bytes_; }
    std::size_t alignment() const { return alignment_; }
    bool contains(const std::string& name) const { return by_name_.count(name) != 0; }
    std::size_t find(const std::string& name) const; // throws InvalidArgument if absent

  private:
    std::size_t alignment_;
    std::size_t bytes_ = 0;
    std::vector<Slot> slots_;
    std::map<std::string, std::size_t> by_name_;
};

class Arena {
  public:
    // Allocates layout.bytes() once (one buffer) and creates one view per slot. The layout is
    // copied: the arena does not depend on the caller's object afterwards.
    Arena(Context& ctx, ArenaLayout layout, std::string role);

    const Tensor& operator[](std::size_t slot) const { return views_.at(slot); }
    const Tensor& get(const std::string& name) const;
    // A slot viewed under a shape no larger than the one it was planned for (a smaller batch, a
    // shorter sequence): the leading elements of the same memory. Throws InvalidArgument when the
    // shape does not fit the slot.
    Tensor view(std::size_t slot, Shape shape) const;
    Tensor view(const std::string& name, Shape shape) const;
    // The whole arena as one flat f32 tensor (for fills, norms and optimizer updates).
    const Tensor& flat() const { return flat_; }
    std::size_t size() const { return views_.size(); }
    const std::string& role() const { return role_; }
    const ArenaLayout& layout() const { return layout_; }

  private:
    ArenaLayout layout_;
    std::string role_;
    cl::Buffer buffer_;
    Tensor flat_;
    std::vector<Tensor> views_;
};

} // namespace gcray
