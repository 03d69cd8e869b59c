// Linear layer y = x W^T + b (PyTorch nn.Linear layout: W [out, in]), optionally with GELU fused
// into the GEMM epilogue (the MLP's first layer), llm.c-style forward/backward.
#pragma once

#include "model/nn/store.hpp"

#include <string>

namespace gcray::nn {

struct LinearOptions {
    bool bias = true;
    bool gelu = false; // y = GELU(x W^T + b); the pre-activation is saved
    Init weight_init = Init::xavier_uniform;
    Init bias_init = Init::zeros;
    Shape checkpoint_weight_shape =
        {}; // e.g. a 3x3 convolution's [out, in, 3, 3]; empty: [out, in]
};

class Linear {
  public:
    // Plans `name.weight` [out, in] (and `name.bias` [out]), the output [max_rows, out] and the
    // GEMM scratch for up to max_rows rows.
    Linear(Store& store, const std::string& name, int in, int out, int max_rows,
           LinearOptions options = {});

    // y [rows, out] = x W^T + b (GELU'd with options.gelu), into this layer's output slot.
    Tensor forward(Context& ctx, const Tensor& x /* [rows, in] */, int rows);
    // The same into `out` [rows, out] given by the caller; beta = 1 adds to what is there
    // (a residual stream), which needs options.gelu == false.
    void forward_into(Context& ctx, const Tensor& out, const Tensor& x, int rows, float beta = 0.f);

    // d_x [rows, in] = d_y W (assigned, or added with accumulate_dx; skipped when null);
    // dW += d_y^T x and db += column sums of d_y (through GELU' first when gelu).
    void backward(Context& ctx, const Tensor* d_x, const Tensor& d_y /* [rows, out] */,
                  const Tensor& x /* [rows, in] */, int rows, bool accumulate_dx = false);

    Tensor output(int rows) const; // this layer's output slot, [rows, out]
    Tensor weight() const;         // [out, in]
    int in() const { return in_; }
    int out() const { return out_; }
    // Multiply-adds of the forward for `rows` rows (the backward is twice that).
    double forward_flops(int rows) const { return 2.0 * rows * in_ * out_; }

  private:
    Store& store_;
    std::string label_;
    std::string name_;
    int in_, out_, max_rows_;
    LinearOptions options_;
    Store::Slot weight_, bias_, y_, pre_, d_pre_;
};

} // namespace gcray::nn
