// LayerNorm layer over the rows of [rows, C] (eps 1e-5, biased variance), affine (`weight`,
// `bias`, as PyTorch names them) or affine-free (the DiT blocks' norms, which adaLN modulates).
#pragma once

#include "model/nn/store.hpp"

#include <string>

namespace gcray::nn {

class LayerNorm {
  public:
    LayerNorm(Store& store, const std::string& name, int channels, int max_rows,
              bool affine = true);

    // y [rows, C] = normalise(x) * weight + bias, into this layer's output slot (mean and rstd
    // saved for the backward).
    Tensor forward(Context& ctx, const Tensor& x /* [rows, C] */, int rows);
    // d_x [rows, C] ASSIGNED (may be d_y itself); weight/bias gradients accumulate.
    void backward(Context& ctx, const Tensor& d_x, const Tensor& d_y /* [rows, C] */,
                  const Tensor& x /* [rows, C] */, int rows);

    Tensor output(int rows) const;
    int channels() const { return channels_; }

  private:
    Store& store_;
    std::string label_;
    std::string name_;
    int channels_, max_rows_;
    bool affine_;
    Store::Slot weight_, bias_, y_, mean_, rstd_, ones_, zeros_, discard_;
};

} // namespace gcray::nn
