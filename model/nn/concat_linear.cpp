// Linear over concatenated inputs (concat_linear.hpp).
#include "model/nn/concat_linear.hpp"

#include "model/nn/linear_gemm.hpp"
#include "runtime/error.hpp"
#include "runtime/ops/gemm.hpp"
#include "runtime/ops/reduce.hpp"
#include "runtime/profiler.hpp"

namespace gcray::nn {

ConcatLinear::ConcatLinear(Store& store, const std::string& name, std::vector<int> widths, int out,
                           int max_rows)
    : store_(store), name_(name), widths_(std::move(widths)), out_(out), max_rows_(max_rows) {
    label_ = scope_label(name);
    if (widths_.empty())
        throw InvalidArgument("nn::ConcatLinear '" + name + "': no inputs");
    for (int w : widths_) {
        if (w < 1)
            throw InvalidArgument("nn::ConcatLinear '" + name + "': empty input");
        offsets_.push_back(in_);
        in_ += w;
    }
    weight_ = store.parameter(name + ".weight", {out, in_}, Init::xavier_uniform, Group::decay);
    bias_ = store.parameter(name + ".bias", {out}, Init::zeros, Group::no_decay);
    y_ = store.activation(name + ".out", static_cast<std::size_t>(max_rows) * out);
    const DeviceInfo& dev = store.context().device();
    for (int w : widths_) {
        store.need_workspace(
            ops::gemm_workspace_elements(dev, linear_forward_desc(max_rows, w, out, in_, 1.f)));
        store.need_workspace(
            ops::gemm_workspace_elements(dev, linear_weight_grad_desc(max_rows, w, out, in_)));
        store.need_workspace(
            ops::gemm_workspace_elements(dev, linear_input_grad_desc(max_rows, w, out, in_)));
    }
}

Tensor ConcatLinear::forward(Context& ctx, const std::vector<Tensor>& x, int rows) {
    ProfileScope scope(ctx, label_);
    if (x.size() != widths_.size() || rows < 1 || rows > max_rows_)
        throw InvalidArgument("nn::ConcatLinear '" + name_ + "': " + std::to_string(x.size()) +
                              " inputs of " + std::to_string(rows) + " rows, planned for " +
                              std::to_string(widths_.size()) + " of up to " +
                              std::to_string(max_rows_));
    const Tensor y = store_.act(y_, {rows, out_});
    const Tensor w = store_.param(weight_);
    const Tensor b = store_.param(bias_);
    for (std::size_t j = 0; j < widths_.size(); ++j) {
        ops::GemmDesc d = linear_forward_desc(rows, widths_[j], out_, in_, j == 0 ? 0.f : 1.f);
        if (j == 0)
            d.epilogue = ops::GemmEpilogue::bias;
        const Tensor ws = store_.workspace(ops::gemm_workspace_elements(ctx.device(), d));
        const Tensor wj =
            w.slice(offsets_[j], {static_cast<std::int64_t>(w.numel() - offsets_[j])});
        ops::gemm(ctx, d, y, nullptr, &ws, x[j], wj, j == 0 ? &b : nullptr);
    }
    return y;
}

void ConcatLinear::backward(Context& ctx, const std::vector<Tensor>& d_x, const Tensor& d_y,
                            const std::vector<Tensor>& x, int rows) {
    ProfileScope scope(ctx, label_);
    const Tensor w = store_.param(weight_);
    const Tensor dw = store_.grad(weight_);
    ops::column_sum(ctx, store_.grad(bias_), d_y, rows, out_);
    for (std::size_t j = 0; j < widths_.size(); ++j) {
        const auto rest = static_cast<std::int64_t>(w.numel() - offsets_[j]);
        const ops::GemmDesc g = linear_weight_grad_desc(rows, widths_[j], out_, in_);
        Tensor ws = store_.workspace(ops::gemm_workspace_elements(ctx.device(), g));
        ops::gemm(ctx, g, dw.slice(offsets_[j], {rest}), nullptr, &ws, d_y, x[j], nullptr);
        if (j < d_x.size() && d_x[j]) {
            const ops::GemmDesc dx = linear_input_grad_desc(rows, widths_[j], out_, in_);
            ws = store_.workspace(ops::gemm_workspace_elements(ctx.device(), dx));
            ops::gemm(ctx, dx, d_x[j], nullptr, &ws, d_y, w.slice(offsets_[j], {rest}), nullptr);
        }
    }
}

} // namespace gcray::nn
