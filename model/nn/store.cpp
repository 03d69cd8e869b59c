// Planning and allocation of a network's parameter and activation memory (store.hpp).
#include "model/nn/store.hpp"

#include "model/scenes/random.hpp"
#include "runtime/error.hpp"
#include "runtime/ops/elementwise.hpp"

#include <cmath>

namespace gcray::nn {

namespace {

// A standard normal from two uniforms (Box-Muller), deterministic across platforms.
double normal(scenes::SplitMix64& rng) {
    const double u1 = 1.0 - rng.uniform(); // (0, 1]
    const double u2 = rng.uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
}

std::uint64_t name_hash(const std::string& s) {
    std::uint64_t h = 1469598103934665603ull; // FNV-1a
    for (unsigned char c : s)
        h = (h ^ c) * 1099511628211ull;
    return h;
}

} // namespace

std::string scope_label(const std::string& name) {
    const std::size_t last = name.rfind('.');
    if (last == std::string::npos)
        return name;
    const std::string tail = name.substr(last + 1);
    const bool index = !tail.empty() && tail.find_first_not_of("0123456789") == std::string::npos;
    if (!index)
        return tail;
    const std::size_t prev = last == 0 ? std::string::npos : name.rfind('.', last - 1);
    return prev == std::string::npos ? name : name.substr(prev + 1);
}

Store::Store(Context& ctx) : ctx_(ctx) {}

void Store::require_planning(const char* what) const {
    if (allocated_)
        throw InvalidArgument(std::string("nn::Store::") + what +
                              ": the store is already allocated");
}

void Store::require_allocated(const char* what) const {
    if (!allocated_)
        throw InvalidArgument(std::string("nn::Store::") + what + ": allocate() has not run yet");
}

Store::Slot Store::parameter(const std::string& name, Shape shape, Init init, Group group,
                             int fan_in, int fan_out, Shape checkpoint_shape) {
    require_planning("parameter");
    if (fan_in == 0 && shape.size() == 2)
        fan_in = static_cast<int>(shape[1]);
    if (fan_out == 0 && shape.size() == 2)
        fan_out = static_cast<int>(shape[0]);
    const Slot s = parameter_block(name, shape_numel(shape), group);
    params_[s.index].shape = shape;
    params_[s.index].init = init;
    params_[s.index].fan_in = fan_in;
    params_[s.index].fan_out = fan_out;
    if (!checkpoint_shape.empty() && shape_numel(checkpoint_shape) != shape_numel(shape))
        throw InvalidArgument("nn::Store: parameter '" + name + "': checkpoint shape " +
                              shape_string(checkpoint_shape) + " does not hold " +
                              shape_string(shape));
    add_checkpoint_entry({name,
                          checkpoint_shape.empty() ? std::move(shape) : std::move(checkpoint_shape),
                          s.index, 0, false});
    return s;
}

Store::Slot Store::parameter_block(const std::string& name, std::size_t elements, Group group) {
    require_planning("parameter_block");
    for (const ParamInfo& p : params_)
        if (p.name == name)
            throw InvalidArgument("nn::Store: parameter '" + name + "' planned twice");
    if (elements == 0)
        throw InvalidArgument("nn::Store: parameter '" + name + "' has no elements");
    params_.push_back(
        {name, Shape{static_cast<std::int64_t>(elements)}, Init::zeros, group, 0, 0, elements});
    return Slot{params_.size() - 1};
}

void Store::add_checkpoint_entry(CheckpointEntry entry) {
    require_planning("add_checkpoint_entry");
    if (entry.slot >= params_.size())
        throw InvalidArgument("nn::Store: checkpoint entry '" + entry.name + "' has no slot");
    if (entry.offset + shape_numel(entry.shape) > params_[entry.slot].elements)
        throw InvalidArgument("nn::Store: checkpoint entry '" + entry.name +
                              "' does not fit its parameter slot");
    if (entry.transposed && entry.shape.size() != 2)
        throw InvalidArgument("nn::Store: transposed checkpoint entry '" + entry.name +
                              "' must be 2-D");
    for (const CheckpointEntry& e : entries_)
        if (e.name == entry.name)
            throw InvalidArgument("nn::Store: checkpoint name '" + entry.name + "' used twice");
    entries_.push_back(std::move(entry));
}

Store::Slot Store::activation(const std::string& name, std::size_t elements, DType dtype) {
    require_planning("activation");
    for (const ActInfo& a : acts_)
        if (a.name == name)
            throw InvalidArgument("nn::Store: activation '" + name + "' planned twice");
    acts_.push_back({name, std::max<std::size_t>(elements, 1), dtype, false, {}, {}, false});
    return Slot{acts_.size() - 1};
}

Store::Slot Store::shared(const std::string& name, std::size_t elements) {
    require_planning("shared");
    for (std::size_t i = 0; i < acts_.size(); ++i) {
        if (acts_[i].name != name)
            continue;
        if (!acts_[i].shared || acts_[i].constant)
            throw InvalidArgument("nn::Store: '" + name +
                                  "' is an activation of its own, not shared");
        acts_[i].elements = std::max(acts_[i].elements, elements);
        return Slot{i};
    }
    acts_.push_back({name, std::max<std::size_t>(elements, 1), DType::f32, true, {}, {}, false});
    return Slot{acts_.size() - 1};
}

Store::Slot Store::constant(const std::string& name, std::vector<float> values) {
    require_planning("constant");
    for (std::size_t i = 0; i < acts_.size(); ++i) {
        if (acts_[i].name != name)
            continue;
        if (!acts_[i].constant || acts_[i].f32 != values)
            throw InvalidArgument("nn::Store: constant '" + name + "' planned with other values");
        return Slot{i};
    }
    const std::size_t n = values.size();
    acts_.push_back(
        {name, std::max<std::size_t>(n, 1), DType::f32, false, std::move(values), {}, true});
    return Slot{acts_.size() - 1};
}

Store::Slot Store::constant_i32(const std::string& name, std::vector<std::int32_t> values) {
    require_planning("constant_i32");
    for (std::size_t i = 0; i < acts_.size(); ++i) {
        if (acts_[i].name != name)
            continue;
        if (!acts_[i].constant || acts_[i].i32 != values)
            throw InvalidArgument("nn::Store: constant '" + name + "' planned with other values");
        return Slot{i};
    }
    const std::size_t n = values.size();
    acts_.push_back(
        {name, std::max<std::size_t>(n, 1), DType::i32, false, {}, std::move(values), true});
    return Slot{acts_.size() - 1};
}

void Store::need_workspace(std::size_t elements) {
    require_planning("need_workspace");
    workspace_elements_ = std::max(workspace_elements_, elements);
}

void Store::allocate() {
    require_planning("allocate");
    if (params_.empty())
        throw InvalidArgument("nn::Store::allocate: no parameters planned");
    ArenaLayout layout; // 64-byte aligned slots
    param_offset_.assign(params_.size(), 0);
    std::vector<std::size_t> arena_slot(params_.size());
    for (Group g : {Group::decay, Group::no_decay})
        for (std::size_t i = 0; i < params_.size(); ++i)
            if (params_[i].group == g)
                arena_slot[i] = layout.add(params_[i].name,
                                           Shape{static_cast<std::int64_t>(params_[i].elements)});
    for (std::size_t i = 0; i < params_.size(); ++i)
        param_offset_[i] = layout.slots()[arena_slot[i]].offset_bytes / sizeof(float);
    decay_end_ = 0;
    for (std::size_t i = 0; i < params_.size(); ++i)
        if (params_[i].group == Group::no_decay)
            decay_end_ =
                decay_end_ == 0 ? param_offset_[i] : std::min(decay_end_, param_offset_[i]);
    param_total_ = layout.bytes() / sizeof(float);
    bool any_no_decay = false;
    for (const ParamInfo& p : params_)
        any_no_decay |= p.group == Group::no_decay;
    if (!any_no_decay)
        decay_end_ = param_total_;
    values_ = std::make_unique<Arena>(ctx_, layout, "parameters");
    grads_ = std::make_unique<Arena>(ctx_, layout, "gradients");
    m_ = std::make_unique<Arena>(ctx_, layout, "adam_m");
    v_ = std::make_unique<Arena>(ctx_, layout, "adam_v");

    ArenaLayout act_layout;
    act_slot_.assign(acts_.size(), 0);
    for (std::size_t i = 0; i < acts_.size(); ++i)
        act_slot_[i] = act_layout.add(
            acts_[i].name, Shape{static_cast<std::int64_t>(acts_[i].elements)}, acts_[i].dtype);
    const std::size_t ws =
        act_layout.add("op.workspace", Shape{static_cast<std::int64_t>(workspace_elements_)});
    acts_arena_ = std::make_unique<Arena>(ctx_, act_layout, "activations");
    workspace_slot_ = Slot{ws};
    allocated_ = true;
    for (std::size_t i = 0; i < acts_.size(); ++i) {
        if (!acts_[i].constant)
            continue;
        const Tensor& t = (*acts_arena_)[act_slot_[i]];
        if (!acts_[i].f32.empty())
            ctx_.write(t, acts_[i].f32.data(), acts_[i].f32.size() * 4);
        if (!acts_[i].i32.empty())
            ctx_.write(t, acts_[i].i32.data(), acts_[i].i32.size() * 4);
    }
    ops::fill(ctx_, grads_->flat(), 0.f);
    ops::fill(ctx_, m_->flat(), 0.f);
    ops::fill(ctx_, v_->flat(), 0.f);
}

Tensor Store::param(Slot s) const {
    require_allocated("param");
    const ParamInfo& p = params_.at(s.index);
    return values_->flat()
        .slice(param_offset_[s.index], Shape{static_cast<std::int64_t>(p.elements)})
        .named(p.name);
}

Tensor Store::grad(Slot s) const {
    require_allocated("grad");
    const ParamInfo& p = params_.at(s.index);
    return grads_->flat()
        .slice(param_offset_[s.index], Shape{static_cast<std::int64_t>(p.elements)})
        .named("grad." + p.name);
}

Tensor Store::act(Slot s, Shape shape) const {
    require_allocated("act");
    const ActInfo& a = acts_.at(s.index);
    if (shape_numel(shape) > a.elements)
        throw InvalidArgument("nn::Store: activation '" + a.name + "' planned for " +
                              std::to_string(a.elements) + " elements, asked for " +
                              shape_string(shape));
    return (*acts_arena_)[act_slot_[s.index]].prefix(std::move(shape));
}

Tensor Store::workspace(std::size_t elements) const {
    require_allocated("workspace");
    if (elements > workspace_elements_)
        throw InvalidArgument("nn::Store: op workspace planned for " +
                              std::to_string(workspace_elements_) + " elements, asked for " +
                              std::to_string(elements));
    return (*acts_arena_)[workspace_slot_.index].prefix(
        Shape{static_cast<std::int64_t>(std::max<std::size_t>(elements, 1))});
}

const Tensor& Store::params_flat() const {
    require_allocated("params_flat");
    return values_->flat();
}
const Tensor& Store::grads_flat() const {
    require_allocated("grads_flat");
    return grads_->flat();
}
const Tensor& Store::adam_m_flat() const {
    require_allocated("adam_m_flat");
    return m_->flat();
}
const Tensor& Store::adam_v_flat() const {
    require_allocated("adam_v_flat");
    return v_->flat();
}

std::pair<std::size_t, std::size_t> Store::group_range(Group g) const {
    require_allocated("group_range");
    return g == Group::decay ? std::make_pair(std::size_t{0}, decay_end_)
                             : std::make_pair(decay_end_, param_total_);
}

void Store::initialize(std::uint64_t seed) {
    require_allocated("initialize");
    std::vector<float> host(param_total_, 0.f);
    for (std::size_t i = 0; i < params_.size(); ++i) {
        const ParamInfo& p = params_[i];
        scenes::SplitMix64 rng(scenes::derive_seed(seed, name_hash(p.name)));
        float* out = host.data() + param_offset_[i];
        switch (p.init) {
        case Init::zeros:
            break;
        case Init::ones:
            for (std::size_t k = 0; k < p.elements; ++k)
                out[k] = 1.f;
            break;
        case Init::xavier_uniform: {
            if (p.fan_in <= 0 || p.fan_out <= 0)
                throw InvalidArgument("nn::Store: parameter '" + p.name +
                                      "' needs fans for Xavier initialisation");
            const double a = std::sqrt(6.0 / (p.fan_in + p.fan_out));
            for (std::size_t k = 0; k < p.elements; ++k)
                out[k] = static_cast<float>(rng.uniform(-a, a));
            break;
        }
        case Init::normal_002:
            for (std::size_t k = 0; k < p.elements; ++k)
                out[k] = static_cast<float>(0.02 * normal(rng));
            break;
        }
    }
    ctx_.write(values_->flat(), host);
    ops::fill(ctx_, m_->flat(), 0.f);
    ops::fill(ctx_, v_->flat(), 0.f);
}

void Store::set_parameter(Slot s, const std::vector<float>& values) {
    const Tensor t = param(s);
    if (values.size() != t.numel())
        throw InvalidArgument("nn::Store::set_parameter: '" + params_[s.index].name + "' has " +
                              std::to_string(t.numel()) + " elements, got " +
                              std::to_string(values.size()));
    ctx_.write(t, values);
}

std::size_t Store::parameter_count() const {
    std::size_t n = 0;
    for (const ParamInfo& p : params_)
        n += p.elements;
    return n;
}

std::size_t Store::activation_bytes() const {
    require_allocated("activation_bytes");
    return acts_arena_->layout().bytes();
}

std::size_t Store::parameter_bytes() const {
    require_allocated("parameter_bytes");
    return 4 * values_->layout().bytes();
}

} // namespace gcray::nn
