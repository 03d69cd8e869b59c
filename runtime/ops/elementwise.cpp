// Launchers for kernels/elementwise.cl.
#include "runtime/ops/elementwise.hpp"

#include "runtime/ops/reduce.hpp"
#include "runtime/tunables.hpp"

#include <algorithm>
#include <climits>

namespace gcray::ops {
namespace {

int count(const Tensor& out, long n, const char* op) {
    const std::size_t elems = n < 0 ? out.numel() : static_cast<std::size_t>(n);
    if (elems > static_cast<std::size_t>(INT_MAX))
        throw InvalidArgument(std::string(op) + ": " + std::to_string(elems) +
                              " elements exceed the 32-bit index range of the kernel");
    return static_cast<int>(elems);
}

// Validates a [B * T, C] problem and returns its element count.
std::size_t check_btc(int B, int T, int C, const char* op) {
    if (B < 0 || T < 0 || C < 0)
        throw InvalidArgument(std::string(op) + ": B, T and C must be >= 0, got " +
                              std::to_string(B) + ", " + std::to_string(T) + ", " +
                              std::to_string(C));
    const long long n = static_cast<long long>(B) * T * C;
    if (n > INT_MAX)
        throw InvalidArgument(std::string(op) + ": " + std::to_string(n) +
                              " elements exceed the 32-bit index range of the kernel");
    return static_cast<std::size_t>(n);
}

// Inputs may broadcast one vector to every sample (ld = 0); outputs need a row per sample.
void require_vectors(const RowVectors& v, int B, int C, const char* op, const char* arg,
                     bool output = false) {
    const bool broadcast = v.ld == 0 && !output;
    if ((v.ld < C && !broadcast) || v.offset < 0)
        throw InvalidArgument(std::string(op) + ": argument '" + arg +
                              "' needs ld >= " + std::to_string(C) +
                              (output ? "" : " (or 0: broadcast)") + " and offset >= 0, got ld " +
                              std::to_string(v.ld) + ", offset " + std::to_string(v.offset));
    const long long last = B == 0 ? 0 : v.offset + static_cast<long long>(B - 1) * v.ld + C;
    if (last > INT_MAX)
        throw InvalidArgument(std::string(op) + ": argument '" + arg +
                              "' exceeds the 32-bit index range of the kernel");
    require_elements(v.t, static_cast<std::size_t>(last), DType::f32, op, arg);
}

// Vector width of the broadcast kernels: 16 floats (one AVX-512 register, a cache line) on PoCL
// CPUs with AVX-512, 8 on other CPUs, 4 on GPUs (16-byte loads, coalesced across work-items).
int broadcast_vec(const DeviceInfo& d) {
    if (d.is_cpu())
        return d.name.find("avx512") != std::string::npos ? 16 : 8;
    return 4;
}

const Kernel& broadcast_kernel(Context& ctx, const char* name) {
    return ctx.kernel("elementwise", name,
                      Defines().set("EW_VEC", broadcast_vec(ctx.device())).list());
}

// 2-D launch over (column vectors, rows) with the row uniform in a work-group: 16 work-items
// along the columns on CPUs (a 1 KiB row segment per group with 16-float vectors; fewer, larger
// groups measured up to 2x faster than one work-item per group on PoCL), 64 on GPUs.
Range broadcast_global(const DeviceInfo& d, int cols, std::size_t rows) {
    const auto v = static_cast<std::size_t>(broadcast_vec(d));
    return Range((static_cast<std::size_t>(cols) + v - 1) / v, rows);
}
Range broadcast_local(const DeviceInfo& d) {
    return Range(d.is_cpu() ? 16 : std::min<std::size_t>(64, d.max_work_group_size), 1);
}

} // namespace

std::size_t elementwise_local_size(const DeviceInfo& d) {
    return d.max_work_group_size >= 256 ? 256 : d.max_work_group_size;
}

void fill(Context& ctx, const Tensor& out, float value, long n) {
    const int elems = count(out, n, "fill");
    require_elements(out, elems, DType::f32, "fill", "out");
    const std::size_t local = elementwise_local_size(ctx.device());
    ctx.launch(ctx.kernel("elementwise", "fill_f32"), Range(elems), Range(local), out, value,
               elems);
}

void copy(Context& ctx, const Tensor& out, const Tensor& in, long n) {
    const int elems = count(out, n, "copy");
    require_elements(out, elems, DType::f32, "copy", "out");
    require_elements(in, elems, DType::f32, "copy", "in");
    const std::size_t local = elementwise_local_size(ctx.device());
    ctx.launch(ctx.kernel("elementwise", "copy_f32"), Range(elems), Range(local), out, in, elems);
}

void axpby(Context& ctx, const Tensor& out, float alpha, const Tensor& a, float beta,
           const Tensor& b, long n) {
    const int elems = count(out, n, "axpby");
    require_elements(out, elems, DType::f32, "axpby", "out");
    require_elements(a, elems, DType::f32, "axpby", "a");
    require_elements(b, elems, DType::f32, "axpby", "b");
    const std::size_t local = elementwise_local_size(ctx.device());
    ctx.launch(ctx.kernel("elementwise", "axpby_f32"), Range(elems), Range(local), out, a, b, alpha,
               beta, elems);
}

void mul(Context& ctx, const Tensor& out, const Tensor& a, const Tensor& b, long n) {
    const int elems = count(out, n, "mul");
    require_elements(out, elems, DType::f32, "mul", "out");
    require_elements(a, elems, DType::f32, "mul", "a");
    require_elements(b, elems, DType::f32, "mul", "b");
    const std::size_t local = elementwise_local_size(ctx.device());
    ctx.launch(ctx.kernel("elementwise", "mul_f32"), Range(elems), Range(local), out, a, b, elems);
}

void scale(Context& ctx, const Tensor& out, const Tensor& in, float alpha, long n) {
    const int elems = count(out, n, "scale");
    require_elements(out, elems, DType::f32, "scale", "out");
    require_elements(in, elems, DType::f32, "scale", "in");
    const std::size_t local = elementwise_local_size(ctx.device());
    ctx.launch(ctx.kernel("elementwise", "scale_f32"), Range(elems), Range(local), out, in, alpha,
               elems);
}

void add_rows(Context& ctx, const Tensor& out, const Tensor& x, const Tensor& bias, int rows,
              int cols, int period) {
    const char* op = "add_rows";
    const std::size_t n = check_btc(1, rows, cols, op);
    if (period < 1)
        throw InvalidArgument(std::string(op) + ": period must be >= 1");
    require_elements(out, n, DType::f32, op, "out");
    require_elements(x, n, DType::f32, op, "x");
    require_elements(bias, static_cast<std::size_t>(period) * static_cast<std::size_t>(cols),
                     DType::f32, op, "bias");
    ctx.launch(broadcast_kernel(ctx, "add_rows_f32"),
               broadcast_global(ctx.device(), cols, static_cast<std::size_t>(rows)),
               broadcast_local(ctx.device()), out, x, bias, rows, cols, period);
}

void add_rows_backward(Context& ctx, const Tensor& d_bias, const Tensor& d_out, int rows, int cols,
                       int period) {
    const char* op = "add_rows_backward";
    check_btc(1, rows, cols, op);
    if (period < 1 || rows % period != 0)
        throw InvalidArgument(std::string(op) + ": rows (" + std::to_string(rows) +
                              ") must be a multiple of period (" + std::to_string(period) + ")");
    // Rows r and r + period hit the same bias row: a column sum over [rows / period,
    // period * cols].
    require_elements(d_bias, static_cast<std::size_t>(period) * static_cast<std::size_t>(cols),
                     DType::f32, op, "d_bias");
    column_sum(ctx, d_bias, d_out, rows / period, period * cols);
}

void modulate(Context& ctx, const Tensor& out, const Tensor& x, const RowVectors& shift,
              const RowVectors& scale, int B, int T, int C) {
    const char* op = "modulate";
    const std::size_t n = check_btc(B, T, C, op);
    require_elements(out, n, DType::f32, op, "out");
    require_elements(x, n, DType::f32, op, "x");
    require_vectors(shift, B, C, op, "shift");
    require_vectors(scale, B, C, op, "scale");
    ctx.launch(broadcast_kernel(ctx, "modulate_f32"),
               broadcast_global(ctx.device(), C,
                                static_cast<std::size_t>(B) * static_cast<std::size_t>(T)),
               broadcast_local(ctx.device()), out, x, shift.t, scale.t, B, T, C, shift.ld,
               shift.offset, scale.ld, scale.offset);
}

void modulate_backward(Context& ctx, const Tensor& dx, const RowVectors& d_shift,
                       const RowVectors& d_scale, const Tensor& d_out, const Tensor& x,
                       const RowVectors& scale, int B, int T, int C) {
    const char* op = "modulate_backward";
    const std::size_t n = check_btc(B, T, C, op);
    require_elements(dx, n, DType::f32, op, "dx");
    require_vectors(d_shift, B, C, op, "d_shift", true);
    require_vectors(d_scale, B, C, op, "d_scale", true);
    require_elements(d_out, n, DType::f32, op, "d_out");
    require_elements(x, n, DType::f32, op, "x");
    require_vectors(scale, B, C, op, "scale");
    ctx.launch(broadcast_kernel(ctx, "modulate_backward_f32"),
               broadcast_global(ctx.device(), C, static_cast<std::size_t>(B)),
               broadcast_local(ctx.device()), dx, d_shift.t, d_scale.t, d_out, x, scale.t, B, T, C,
               d_shift.ld, d_shift.offset, d_scale.ld, d_scale.offset, scale.ld, scale.offset);
}

void gated_add(Context& ctx, const Tensor& out, const Tensor& resid, const RowVectors& gate,
               const Tensor& y, int B, int T, int C) {
    const char* op = "gated_add";
    const std::size_t n = check_btc(B, T, C, op);
    require_elements(out, n, DType::f32, op, "out");
    require_elements(resid, n, DType::f32, op, "resid");
    require_vectors(gate, B, C, op, "gate");
    require_elements(y, n, DType::f32, op, "y");
    ctx.launch(broadcast_kernel(ctx, "gated_add_f32"),
               broadcast_global(ctx.device(), C,
                                static_cast<std::size_t>(B) * static_cast<std::size_t>(T)),
               broadcast_local(ctx.device()), out, resid, gate.t, y, B, T, C, gate.ld, gate.offset);
}

void gated_add_backward(Context& ctx, const Tensor& d_y, const RowVectors& d_gate,
                        const Tensor& d_out, const Tensor& y, const RowVectors& gate, int B, int T,
                        int C) {
    const char* op = "gated_add_backward";
    const std::size_t n = check_btc(B, T, C, op);
    require_elements(d_y, n, DType::f32, op, "d_y");
    require_vectors(d_gate, B, C, op, "d_gate", true);
    require_elements(d_out, n, DType::f32, op, "d_out");
    require_elements(y, n, DType::f32, op, "y");
    require_vectors(gate, B, C, op, "gate");
    ctx.launch(broadcast_kernel(ctx, "gated_add_backward_f32"),
               broadcast_global(ctx.device(), C, static_cast<std::size_t>(B)),
               broadcast_local(ctx.device()), d_y, d_gate.t, d_out, y, gate.t, B, T, C, d_gate.ld,
               d_gate.offset, gate.ld, gate.offset);
}

} // namespace gcray::ops
