// Launchers for kernels/softmax.cl: argument checks, per-device tunables, launch geometry.
#include "runtime/ops/softmax.hpp"

#include "runtime/tunables.hpp"

#include <algorithm>
#include <climits>
#include <cmath>
#include <string>

namespace gcray::ops {
namespace {

bool is_pow2(int v) {
    return v > 0 && (v & (v - 1)) == 0;
}

void check(const SoftmaxParams& p, const DeviceInfo& d, int rows, int cols, float scale,
           const char* op) {
    if (rows < 0 || cols < 1)
        throw InvalidArgument(std::string(op) + ": needs rows >= 0 and cols >= 1, got rows " +
                              std::to_string(rows) + ", cols " + std::to_string(cols));
    if (static_cast<long long>(rows) * cols > INT_MAX)
        throw InvalidArgument(std::string(op) + ": " + std::to_string(rows) + " x " +
                              std::to_string(cols) +
                              " elements exceed the 32-bit index range of the kernel");
    if (!std::isfinite(scale))
        throw InvalidArgument(std::string(op) + ": scale must be finite");
    if (!is_pow2(p.row_local) || static_cast<std::size_t>(p.row_local) > d.max_work_group_size)
        throw InvalidArgument(std::string(op) + ": row_local " + std::to_string(p.row_local) +
                              " must be a power of two no larger than the device's work-group "
                              "limit of " +
                              std::to_string(d.max_work_group_size));
    if (p.vec != 1 && p.vec != 2 && p.vec != 4 && p.vec != 8 && p.vec != 16)
        throw InvalidArgument(std::string(op) + ": vec must be 1, 2, 4, 8 or 16, got " +
                              std::to_string(p.vec));
    if (p.rows_per_group < 1)
        throw InvalidArgument(std::string(op) + ": rows_per_group must be >= 1");
}

const Kernel& kernel(Context& ctx, const char* name, const SoftmaxParams& p, int row_local) {
    return ctx.kernel("softmax", name,
                      Defines().set("SM_LOCAL", row_local).set("SM_VEC", p.vec).list());
}

Range global_range(int row_local, int rows) {
    return Range(static_cast<std::size_t>(row_local), static_cast<std::size_t>(rows));
}
Range local_range(const SoftmaxParams& p, int row_local) {
    return Range(static_cast<std::size_t>(row_local),
                 row_local == 1 ? static_cast<std::size_t>(p.rows_per_group) : 1);
}

} // namespace

int softmax_row_local(const SoftmaxParams& p, int cols) {
    return row_group_size(p.row_local, p.vec, cols);
}

SoftmaxParams softmax_params(const DeviceInfo& d) {
    const SoftmaxParams cpu{1, 8, 4};
    const SoftmaxParams gpu{256, 4, 1};
    return lookup_defaults<SoftmaxParams>(d,
                                          {
                                              {"pocl", "", "", cpu},
                                              {"pocl", "avx512", "", {1, 16, 4}},
                                              {"nvidia", "", "", gpu},
                                              {"amd", "", "", gpu},
                                              {"intel", "", "", {128, 4, 1}},
                                          },
                                          d.is_cpu() ? cpu : gpu);
}

void softmax_forward(Context& ctx, const Tensor& out, const Tensor& in, int rows, int cols,
                     float scale) {
    softmax_forward(ctx, out, in, rows, cols, scale, softmax_params(ctx.device()));
}

void softmax_forward(Context& ctx, const Tensor& out, const Tensor& in, int rows, int cols,
                     float scale, const SoftmaxParams& p) {
    const char* op = "softmax_forward";
    check(p, ctx.device(), rows, cols, scale, op);
    const std::size_t n = static_cast<std::size_t>(rows) * static_cast<std::size_t>(cols);
    require_elements(out, n, DType::f32, op, "out");
    require_elements(in, n, DType::f32, op, "in");
    const int row_local = softmax_row_local(p, cols);
    ctx.launch(kernel(ctx, "softmax_forward", p, row_local), global_range(row_local, rows),
               local_range(p, row_local), out, in, rows, cols, scale);
}

void softmax_backward(Context& ctx, const Tensor& d_in, const Tensor& d_out, const Tensor& out,
                      int rows, int cols, float scale) {
    softmax_backward(ctx, d_in, d_out, out, rows, cols, scale, softmax_params(ctx.device()));
}

void softmax_backward(Context& ctx, const Tensor& d_in, const Tensor& d_out, const Tensor& out,
                      int rows, int cols, float scale, const SoftmaxParams& p) {
    const char* op = "softmax_backward";
    check(p, ctx.device(), rows, cols, scale, op);
    const std::size_t n = static_cast<std::size_t>(rows) * static_cast<std::size_t>(cols);
    require_elements(d_in, n, DType::f32, op, "d_in");
    require_elements(d_out, n, DType::f32, op, "d_out");
    require_elements(out, n, DType::f32, op, "out");
    const int row_local = softmax_row_local(p, cols);
    ctx.launch(kernel(ctx, "softmax_backward", p, row_local), global_range(row_local, rows),
               local_range(p, row_local), d_in, d_out, out, rows, cols, scale);
}

} // namespace gcray::ops
