// Arenas: one flat device allocation per role, with named tensors as aligned sub-buffer views.
// A layout is planned first (names, shapes, offsets) and can back several arenas, so parameters,
// their gradients and the AdamW moments share one layout and one fill/update covers each role.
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
    // alignment_bytes: every tensor's offset is a multiple of it (use the device's
    // CL_DEVICE_MEM_BASE_ADDR_ALIGN, which sub-buffers require).
    explicit ArenaLayout(std::size_t alignment_bytes);

    // Adds a tensor and returns its slot index. Names must be unique.
    std::size_t add(const std::string& name, Shape shape, DType dtype = DType::f32);

    struct Slot {
        std::string name;
        Shape shape;
        DType dtype;
        std::size_t offset_bytes;
    };
    const std::vector<Slot>& slots() const { return slots_; }
    std::size_t bytes() const { return bytes_; }
    std::size_t alignment() const { return alignment_; }
    std::size_t find(const std::string& name) const; // throws InvalidArgument if absent

  private:
    std::size_t alignment_;
    std::size_t bytes_ = 0;
    std::vector<Slot> slots_;
    std::map<std::string, std::size_t> by_name_;
};

class Arena {
  public:
    // Allocates layout.bytes() once and creates one view per slot.
    Arena(Context& ctx, const ArenaLayout& layout, std::string role);

    const Tensor& operator[](std::size_t slot) const { return views_.at(slot); }
    const Tensor& get(const std::string& name) const;
    // The whole arena as one flat f32 tensor (for fills, norms and optimizer updates).
    const Tensor& flat() const { return flat_; }
    std::size_t size() const { return views_.size(); }
    const std::string& role() const { return role_; }

  private:
    const ArenaLayout* layout_;
    std::string role_;
    std::shared_ptr<MemObject> buffer_;
    Tensor flat_;
    std::vector<Tensor> views_;
};

} // namespace gcray
