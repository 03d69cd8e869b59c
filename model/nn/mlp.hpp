// The transformer MLP fc2(GELU(fc1(x))) (PyTorch names `fc1`, `fc2`), GELU fused into fc1's GEMM.
#pragma once

#include "model/nn/linear.hpp"

#include <string>

namespace gcray::nn {

class Mlp {
  public:
    Mlp(Store& store, const std::string& name, int channels, int hidden, int max_rows);

    // out [rows, C] (+)= fc2(GELU(fc1(x))); beta = 1 adds to out.
    void forward_into(Context& ctx, const Tensor& out, const Tensor& x /* [rows, C] */, int rows,
                      float beta = 0.f);
    // The output in fc2's own slot.
    Tensor forward(Context& ctx, const Tensor& x, int rows);
    Tensor output(int rows) const { return fc2_.output(rows); }
    // d_x [rows, C] assigned (or added) from d_out [rows, C].
    void backward(Context& ctx, const Tensor& d_x, const Tensor& d_out, const Tensor& x, int rows,
                  bool accumulate_dx = false);
    double forward_flops(int rows) const {
        return fc1_.forward_flops(rows) + fc2_.forward_flops(rows);
    }

  private:
    Store& store_;
    std::string label_;
    int hidden_;
    Linear fc1_, fc2_;
    Store::Slot d_hidden_;
};

} // namespace gcray::nn
