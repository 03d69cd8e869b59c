// The memory of a network: every parameter, gradient, AdamW moment and activation, planned by the
// layers as they are constructed and allocated once (DESIGN.md §3). Parameters live in one flat
// arena (gradients and moments in the same layout, so zeroing the gradients is one fill and AdamW
// one launch per group); activations in another, each slot planned for the largest case; the
// scratch an op needs (GEMM panels, attention deltas, ...) is one shared slot sized for the
// largest request, safe because the queue runs ops in order.
#pragma once

#include "runtime/arena.hpp"
#include "runtime/context.hpp"

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace gcray::nn {

// How a parameter is initialised (docs/model.md "Initialisation").
enum class Init {
    zeros,
    ones,
    xavier_uniform, // U(-a, a), a = sqrt(6 / (fan_in + fan_out))
    normal_002,     // N(0, 0.02^2)
};

// AdamW groups: matrices decay, vectors (biases, norms), embeddings and the fused SDF decoder
// block do not. Each group is one contiguous range of the parameter arena.
enum class Group { decay, no_decay };

// One tensor of a checkpoint: a PyTorch-named view of (part of) a parameter slot. `transposed`
// marks a matrix the kernels store [in, out] while PyTorch stores it [out, in] (the SDF decoder).
struct CheckpointEntry {
    std::string name;
    Shape shape;             // the PyTorch shape
    std::size_t slot = 0;    // parameter slot
    std::size_t offset = 0;  // element offset inside the slot
    bool transposed = false; // stored as shape[1] x shape[0] row-major in the slot
};

// The profiler scope a layer named `name` opens (runtime/profiler.hpp): its last component, or the
// last two when the last is an index ("encoder.blocks.3" -> "blocks.3", "....attn.qkv" -> "qkv"),
// so that scopes nest into paths like forward.encoder.blocks.3.attn.qkv.
std::string scope_label(const std::string& name);

class Store {
  public:
    struct Slot {
        std::size_t index = static_cast<std::size_t>(-1);
        bool valid() const { return index != static_cast<std::size_t>(-1); }
    };

    explicit Store(Context& ctx);
    Context& context() const { return ctx_; }

    // ---- planning (before allocate) ----
    // A parameter with its PyTorch name and shape (also its checkpoint entry). fan_in/fan_out are
    // the Xavier fans (0: taken from a 2-D shape as [out, in]). checkpoint_shape: the shape the
    // checkpoint gives the same elements (a convolution's [out, in, kh, kw]); empty = shape.
    Slot parameter(const std::string& name, Shape shape, Init init, Group group, int fan_in = 0,
                   int fan_out = 0, Shape checkpoint_shape = {});
    // A parameter slot of `elements` that the caller describes by checkpoint entries itself
    // (add_checkpoint_entry) and initialises with init_parameter().
    Slot parameter_block(const std::string& name, std::size_t elements, Group group);
    void add_checkpoint_entry(CheckpointEntry entry);
    // An activation slot of its own, planned for the largest case.
    Slot activation(const std::string& name, std::size_t elements, DType dtype = DType::f32);
    // A slot shared by every caller that asks for `name` (gradient scratch reused layer after
    // layer): its size is the largest request.
    Slot shared(const std::string& name, std::size_t elements);
    // A read-only slot holding `values`, written by allocate(). The same name gives the same slot
    // (the values must then agree), so layers of one width share their constants.
    Slot constant(const std::string& name, std::vector<float> values);
    Slot constant_i32(const std::string& name, std::vector<std::int32_t> values);
    // The shared op scratch must hold at least this many f32 elements.
    void need_workspace(std::size_t elements);

    // Lays out and allocates the parameter arenas (values, gradients, AdamW m and v) and the
    // activation arena. After this, no planning call is allowed.
    void allocate();
    bool allocated() const { return allocated_; }

    // ---- views (after allocate) ----
    Tensor param(Slot s) const;
    Tensor grad(Slot s) const;
    Tensor param(Slot s, Shape shape) const { return param(s).reshaped(std::move(shape)); }
    Tensor grad(Slot s, Shape shape) const { return grad(s).reshaped(std::move(shape)); }
    // The leading numel(shape) elements of an activation (or shared) slot.
    Tensor act(Slot s, Shape shape) const;
    // The op scratch as a flat f32 tensor of `elements` (<= the planned size).
    Tensor workspace(std::size_t elements) const;

    // Flat views of a whole role: every parameter, the gradients, and the two AdamW groups.
    const Tensor& params_flat() const;
    const Tensor& grads_flat() const;
    const Tensor& adam_m_flat() const;
    const Tensor& adam_v_flat() const;
    // Elements [begin, end) of the flat arenas that belong to `group`.
    std::pair<std::size_t, std::size_t> group_range(Group g) const;

    // Host-side initialisation of every parameter from `seed` (per-tensor streams, so one
    // tensor's values do not depend on the others), uploaded in one write. Moments zeroed.
    void initialize(std::uint64_t seed);
    // Writes `values` (host, the slot's layout) into a parameter slot.
    void set_parameter(Slot s, const std::vector<float>& values);

    struct ParamInfo {
        std::string name;
        Shape shape;
        Init init;
        Group group;
        int fan_in, fan_out;
        std::size_t elements;
    };
    const std::vector<ParamInfo>& parameters() const { return params_; }
    const std::vector<CheckpointEntry>& checkpoint_entries() const { return entries_; }
    std::size_t parameter_count() const;  // elements in all parameter slots
    std::size_t activation_bytes() const; // the activation arena
    std::size_t parameter_bytes() const;  // the four parameter arenas together

  private:
    void require_planning(const char* what) const;
    void require_allocated(const char* what) const;

    Context& ctx_;
    bool allocated_ = false;
    std::vector<ParamInfo> params_;
    std::vector<CheckpointEntry> entries_;
    struct ActInfo {
        std::string name;
        std::size_t elements;
        DType dtype;
        bool shared;
        std::vector<float> f32; // constants: the values written by allocate()
        std::vector<std::int32_t> i32;
        bool constant = false;
    };
    std::vector<ActInfo> acts_;
    std::size_t workspace_elements_ = 1;
    Slot workspace_slot_;

    std::vector<std::size_t> param_offset_; // element offset of each parameter slot
    std::size_t decay_end_ = 0;             // the decay group is [0, decay_end_)
    std::size_t param_total_ = 0;
    std::unique_ptr<Arena> values_, grads_, m_, v_, acts_arena_;
    std::vector<std::size_t> act_slot_; // arena slot of each activation
};

} // namespace gcray::nn
