// The three GEMMs of a linear layer y = x W^T with W [out, in] (PyTorch layout), shared by
// nn::Linear and nn::ConcatLinear. `w` columns of W are used (all of them, or one input's column
// block of a concatenation), `ld` is W's row length (0 = w, tight).
#pragma once

#include "runtime/ops/gemm.hpp"

namespace gcray::nn {

// y [rows, out] = x [rows, w] W^T (+ beta y).
inline ops::GemmDesc linear_forward_desc(int rows, int w, int out, int ld = 0, float beta = 0.f) {
    ops::GemmDesc d;
    d.M = rows;
    d.N = out;
    d.K = w;
    d.trans_b = true;
    d.ldb = ld;
    d.beta = beta;
    return d;
}

// dW [out, w] (row length ld) += d_y^T [out, rows] x [rows, w].
inline ops::GemmDesc linear_weight_grad_desc(int rows, int w, int out, int ld = 0) {
    ops::GemmDesc d;
    d.M = out;
    d.N = w;
    d.K = rows;
    d.trans_a = true;
    d.ldc = ld;
    d.beta = 1.f;
    return d;
}

// d_x [rows, w] = d_y [rows, out] W (+ beta d_x).
inline ops::GemmDesc linear_input_grad_desc(int rows, int w, int out, int ld = 0,
                                            float beta = 0.f) {
    ops::GemmDesc d;
    d.M = rows;
    d.N = w;
    d.K = out;
    d.ldb = ld;
    d.beta = beta;
    return d;
}

} // namespace gcray::nn
