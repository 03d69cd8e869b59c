// The transformer MLP (mlp.hpp).
#include "model/nn/mlp.hpp"

#include "runtime/profiler.hpp"

namespace gcray::nn {

Mlp::Mlp(Store& store, const std::string& name, int channels, int hidden, int max_rows)
    : store_(store), hidden_(hidden),
      fc1_(store, name + ".fc1", channels, hidden, max_rows, LinearOptions{true, true}),
      fc2_(store, name + ".fc2", hidden, channels, max_rows) {
    label_ = scope_label(name);
    d_hidden_ = store.shared("grad.mlp_hidden", static_cast<std::size_t>(max_rows) * hidden);
}

void Mlp::forward_into(Context& ctx, const Tensor& out, const Tensor& x, int rows, float beta) {
    ProfileScope scope(ctx, label_);
    fc2_.forward_into(ctx, out, fc1_.forward(ctx, x, rows), rows, beta);
}

Tensor Mlp::forward(Context& ctx, const Tensor& x, int rows) {
    ProfileScope scope(ctx, label_);
    return fc2_.forward(ctx, fc1_.forward(ctx, x, rows), rows);
}

void Mlp::backward(Context& ctx, const Tensor& d_x, const Tensor& d_out, const Tensor& x, int rows,
                   bool accumulate_dx) {
    ProfileScope scope(ctx, label_);
    const Tensor d_h = store_.act(d_hidden_, {rows, hidden_});
    fc2_.backward(ctx, &d_h, d_out, fc1_.output(rows), rows);
    fc1_.backward(ctx, &d_x, d_h, x, rows, accumulate_dx);
}

} // namespace gcray::nn
