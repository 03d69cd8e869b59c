// Linear layer on ops::gemm (linear.hpp).
#include "model/nn/linear.hpp"

#include "model/nn/linear_gemm.hpp"
#include "runtime/error.hpp"
#include "runtime/ops/activation.hpp"
#include "runtime/ops/gemm.hpp"
#include "runtime/ops/reduce.hpp"
#include "runtime/profiler.hpp"

namespace gcray::nn {

Linear::Linear(Store& store, const std::string& name, int in, int out, int max_rows,
               LinearOptions options)
    : store_(store), name_(name), in_(in), out_(out), max_rows_(max_rows), options_(options) {
    label_ = scope_label(name);
    if (in < 1 || out < 1 || max_rows < 1)
        throw InvalidArgument("nn::Linear '" + name + "': sizes must be positive");
    if (options.gelu && !options.bias)
        throw InvalidArgument("nn::Linear '" + name + "': the GELU epilogue needs a bias");
    weight_ = store.parameter(name + ".weight", {out, in}, options.weight_init, Group::decay, 0, 0,
                              options.checkpoint_weight_shape);
    if (options.bias)
        bias_ = store.parameter(name + ".bias", {out}, options.bias_init, Group::no_decay);
    const std::size_t out_elems = static_cast<std::size_t>(max_rows) * out;
    y_ = store.activation(name + ".out", out_elems);
    if (options.gelu) {
        pre_ = store.activation(name + ".pre_gelu", out_elems);
        d_pre_ = store.shared("grad.linear_pre", out_elems);
    }
    const DeviceInfo& dev = store.context().device();
    store.need_workspace(ops::gemm_workspace_elements(dev, linear_forward_desc(max_rows, in, out)));
    store.need_workspace(
        ops::gemm_workspace_elements(dev, linear_weight_grad_desc(max_rows, in, out)));
    store.need_workspace(
        ops::gemm_workspace_elements(dev, linear_input_grad_desc(max_rows, in, out)));
}

Tensor Linear::output(int rows) const {
    return store_.act(y_, {rows, out_});
}
Tensor Linear::weight() const {
    return store_.param(weight_, {out_, in_});
}

Tensor Linear::forward(Context& ctx, const Tensor& x, int rows) {
    const Tensor y = output(rows);
    forward_into(ctx, y, x, rows, 0.f);
    return y;
}

void Linear::forward_into(Context& ctx, const Tensor& out, const Tensor& x, int rows, float beta) {
    ProfileScope scope(ctx, label_);
    if (rows < 1 || rows > max_rows_)
        throw InvalidArgument("nn::Linear '" + name_ + "': " + std::to_string(rows) +
                              " rows, planned for 1.." + std::to_string(max_rows_));
    if (options_.gelu && beta != 0.f)
        throw InvalidArgument("nn::Linear '" + name_ + "': cannot accumulate through GELU");
    ops::GemmDesc d = linear_forward_desc(rows, in_, out_, 0, beta);
    d.epilogue = options_.gelu
                     ? ops::GemmEpilogue::bias_gelu
                     : (options_.bias ? ops::GemmEpilogue::bias : ops::GemmEpilogue::none);
    const Tensor ws = store_.workspace(ops::gemm_workspace_elements(ctx.device(), d));
    const Tensor pre = options_.gelu ? store_.act(pre_, {rows, out_}) : Tensor();
    const Tensor b = options_.bias ? store_.param(bias_) : Tensor();
    ops::gemm(ctx, d, out, options_.gelu ? &pre : nullptr, &ws, x, weight(),
              options_.bias ? &b : nullptr);
}

void Linear::backward(Context& ctx, const Tensor* d_x, const Tensor& d_y, const Tensor& x, int rows,
                      bool accumulate_dx) {
    ProfileScope scope(ctx, label_);
    if (rows < 1 || rows > max_rows_)
        throw InvalidArgument("nn::Linear '" + name_ + "': backward of " + std::to_string(rows) +
                              " rows, planned for 1.." + std::to_string(max_rows_));
    Tensor g = d_y;
    if (options_.gelu) {
        g = store_.act(d_pre_, {rows, out_});
        ops::gelu_backward(ctx, g, d_y, store_.act(pre_, {rows, out_}),
                           static_cast<long>(rows) * out_);
    }
    const ops::GemmDesc dw = linear_weight_grad_desc(rows, in_, out_);
    Tensor ws = store_.workspace(ops::gemm_workspace_elements(ctx.device(), dw));
    ops::gemm(ctx, dw, store_.grad(weight_, {out_, in_}), nullptr, &ws, g, x, nullptr);
    if (options_.bias)
        ops::column_sum(ctx, store_.grad(bias_), g, rows, out_);
    if (d_x) {
        const ops::GemmDesc dx =
            linear_input_grad_desc(rows, in_, out_, 0, accumulate_dx ? 1.f : 0.f);
        ws = store_.workspace(ops::gemm_workspace_elements(ctx.device(), dx));
        ops::gemm(ctx, dx, *d_x, nullptr, &ws, g, weight(), nullptr);
    }
}

} // namespace gcray::nn
