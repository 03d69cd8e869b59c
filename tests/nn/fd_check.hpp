// Finite-difference checks for the layers of model/nn: the loss L = sum r .* y for a fixed random
// r, its analytic gradient from the layer's backward (d_y = r), and central differences of L in
// double precision over a sample of every parameter tensor's and every input's elements.
#pragma once

#include "model/nn/store.hpp"
#include "tests/support/test_context.hpp"

#include <functional>
#include <string>
#include <vector>

namespace gcray::test {

struct FdInput {
    std::string name;
    Tensor x;   // the input the forward reads
    Tensor d_x; // where the backward leaves its gradient (empty: not checked)
};

struct FdOptions {
    double step = 1e-2; // central-difference step
    double atol = 1e-3; // tolerance: |analytic - fd| <= atol * scale + rtol * |fd|
    double rtol = 2e-2; // with scale = max |fd| of the tensor (at least 1)
    int samples = 12;   // elements per tensor
    std::uint32_t seed = 7;
};

// forward(): runs the layer, returns its output. backward(d_y): the layer's backward, with
// parameter gradients zeroed before by the check. Fails the test naming the tensor and element.
void fd_check(Context& ctx, nn::Store& store, const std::function<Tensor()>& forward,
              const std::function<void(const Tensor& d_y)>& backward,
              const std::vector<FdInput>& inputs, const FdOptions& options = {});

} // namespace gcray::test
