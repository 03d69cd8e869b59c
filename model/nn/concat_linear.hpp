// A Linear layer over the concatenation of several inputs, y = [x_0 | x_1 | ...] W^T + b, without
// building the concatenation: one GEMM per input against its column block of W [out, sum in_j]
// (a leading-dimension view), accumulated. The denoiser's input layer reads the noisy ray, the
// image feature, the SDF conditioning and the patch position of every token this way.
#pragma once

#include "model/nn/store.hpp"

#include <string>
#include <vector>

namespace gcray::nn {

class ConcatLinear {
  public:
    // `name.weight` [out, sum(widths)], `name.bias` [out].
    ConcatLinear(Store& store, const std::string& name, std::vector<int> widths, int out,
                 int max_rows);

    // y [rows, out] (this layer's slot) from x[j] [rows, widths[j]].
    Tensor forward(Context& ctx, const std::vector<Tensor>& x, int rows);
    // d_x[j] [rows, widths[j]] assigned where d_x[j] is non-empty; dW, db accumulate.
    void backward(Context& ctx, const std::vector<Tensor>& d_x, const Tensor& d_y,
                  const std::vector<Tensor>& x, int rows);
    int in() const { return in_; }
    Tensor output(int rows) const { return store_.act(y_, {rows, out_}); }
    double forward_flops(int rows) const { return 2.0 * rows * in_ * out_; }

  private:
    Store& store_;
    std::string label_;
    std::string name_;
    std::vector<int> widths_, offsets_;
    int in_ = 0, out_, max_rows_;
    Store::Slot weight_, bias_, y_;
};

} // namespace gcray::nn
