// LayerNorm layer on ops::layernorm_* (layernorm.hpp).
#include "model/nn/layernorm.hpp"

#include "runtime/error.hpp"
#include "runtime/ops/layernorm.hpp"
#include "runtime/profiler.hpp"

namespace gcray::nn {

LayerNorm::LayerNorm(Store& store, const std::string& name, int channels, int max_rows, bool affine)
    : store_(store), name_(name), channels_(channels), max_rows_(max_rows), affine_(affine) {
    label_ = scope_label(name);
    if (channels < 1 || max_rows < 1)
        throw InvalidArgument("nn::LayerNorm '" + name + "': sizes must be positive");
    if (affine) {
        weight_ = store.parameter(name + ".weight", {channels}, Init::ones, Group::no_decay);
        bias_ = store.parameter(name + ".bias", {channels}, Init::zeros, Group::no_decay);
    } else {
        // The kernels always apply an affine map: affine-free norms read a shared unit scale and
        // zero shift, and send their parameter gradients to a shared sink nobody reads.
        const std::string c = std::to_string(channels);
        ones_ = store.constant("const.ones." + c, std::vector<float>(channels, 1.f));
        zeros_ = store.constant("const.zeros." + c, std::vector<float>(channels, 0.f));
        discard_ = store.shared("grad.discard", 2 * static_cast<std::size_t>(channels));
    }
    const std::size_t n = static_cast<std::size_t>(max_rows) * channels;
    y_ = store.activation(name + ".out", n);
    mean_ = store.activation(name + ".mean", max_rows);
    rstd_ = store.activation(name + ".rstd", max_rows);
    store.need_workspace(
        ops::layernorm_backward_workspace(store.context().device(), max_rows, channels));
}

Tensor LayerNorm::output(int rows) const {
    return store_.act(y_, {rows, channels_});
}

Tensor LayerNorm::forward(Context& ctx, const Tensor& x, int rows) {
    ProfileScope scope(ctx, label_);
    if (rows < 1 || rows > max_rows_)
        throw InvalidArgument("nn::LayerNorm '" + name_ + "': " + std::to_string(rows) +
                              " rows, planned for 1.." + std::to_string(max_rows_));
    const Tensor y = output(rows);
    const Tensor g = affine_ ? store_.param(weight_) : store_.act(ones_, {channels_});
    const Tensor b = affine_ ? store_.param(bias_) : store_.act(zeros_, {channels_});
    ops::layernorm_forward(ctx, y, store_.act(mean_, {rows}), store_.act(rstd_, {rows}), x, g, b,
                           rows, channels_);
    return y;
}

void LayerNorm::backward(Context& ctx, const Tensor& d_x, const Tensor& d_y, const Tensor& x,
                         int rows) {
    ProfileScope scope(ctx, label_);
    if (rows < 1 || rows > max_rows_)
        throw InvalidArgument("nn::LayerNorm '" + name_ + "': backward of " + std::to_string(rows) +
                              " rows, planned for 1.." + std::to_string(max_rows_));
    const Tensor ws =
        store_.workspace(ops::layernorm_backward_workspace(ctx.device(), rows, channels_));
    const Tensor g = affine_ ? store_.param(weight_) : store_.act(ones_, {channels_});
    const Tensor dg = affine_ ? store_.grad(weight_) : store_.act(discard_, {channels_});
    const Tensor db = affine_ ? store_.grad(bias_)
                              : store_.act(discard_, {2 * channels_}).slice(channels_, {channels_});
    ops::layernorm_backward(ctx, d_x, dg, db, ws, d_y, x, store_.act(mean_, {rows}),
                            store_.act(rstd_, {rows}), g, rows, channels_);
}

} // namespace gcray::nn
