// Launchers for kernels/rows.cl: size, dtype and overlap checks, per-device tunables, launch
// geometry.
#include "runtime/ops/rows.hpp"

#include "runtime/tunables.hpp"

#include <algorithm>
#include <climits>
#include <string>

namespace gcray::ops {
namespace {

std::string str(long long v) {
    return std::to_string(v);
}

std::size_t elems(int rows, int cols) {
    return static_cast<std::size_t>(rows) * static_cast<std::size_t>(cols);
}

void check_shape(int rows, int cols, const char* op, const char* what) {
    if (rows < 0 || cols < 0 || static_cast<long long>(rows) * cols > INT_MAX)
        throw InvalidArgument(std::string(op) + ": " + what + " must be >= 0 and within the " +
                              "32-bit index range, got " + str(rows) + " x " + str(cols));
}

void require_disjoint(const Tensor& a, const Tensor& b, const char* op, const char* an,
                      const char* bn) {
    if (a.overlaps(b))
        throw InvalidArgument(std::string(op) + ": '" + an + "' must not overlap '" + bn + "'");
}

void require_same_or_disjoint(const Tensor& out, const Tensor& in, const char* op, const char* on,
                              const char* in_name) {
    if (out.overlaps(in) && out.offset() != in.offset())
        throw InvalidArgument(std::string(op) + ": '" + on + "' must be '" + in_name +
                              "' itself or not overlap it");
}

// (cols, rows) launches: 16 work-items along a row on CPUs, 64 on GPUs, within the device limit.
Range row_local(const DeviceInfo& d) {
    return Range(std::min<std::size_t>(d.is_cpu() ? 16 : 64, d.max_work_group_size), 1);
}
Range grid(int cols, int rows) {
    return Range(static_cast<std::size_t>(cols), static_cast<std::size_t>(rows));
}

} // namespace

RowsParams rows_params(const DeviceInfo& d) {
    // CPUs: one work-item streams a row (no barriers); GPUs: 128 work-items and a tree per row.
    const RowsParams cpu{1}, gpu{128};
    return lookup_defaults<RowsParams>(d, {{"pocl", "", "", cpu}}, d.is_cpu() ? cpu : gpu);
}

void gather_rows(Context& ctx, const Tensor& out, const Tensor& idx, const Tensor& table, int n,
                 int rows, int cols) {
    const char* op = "gather_rows";
    check_shape(n, cols, op, "n x cols");
    check_shape(rows, cols, op, "rows x cols");
    require_elements(out, elems(n, cols), DType::f32, op, "out");
    require_elements(idx, static_cast<std::size_t>(n), DType::i32, op, "idx");
    require_elements(table, elems(rows, cols), DType::f32, op, "table");
    require_disjoint(out, table, op, "out", "table");
    require_disjoint(out, idx, op, "out", "idx");
    if (n == 0 || cols == 0)
        return;
    ctx.launch(ctx.kernel("rows", "gather_rows"), grid(cols, n), row_local(ctx.device()), out, idx,
               table, n, rows, cols);
}

void scatter_add_rows(Context& ctx, const Tensor& d_table, const Tensor& d_out, const Tensor& idx,
                      int n, int rows, int cols) {
    const char* op = "scatter_add_rows";
    check_shape(n, cols, op, "n x cols");
    check_shape(rows, cols, op, "rows x cols");
    require_elements(d_table, elems(rows, cols), DType::f32, op, "d_table");
    require_elements(d_out, elems(n, cols), DType::f32, op, "d_out");
    require_elements(idx, static_cast<std::size_t>(n), DType::i32, op, "idx");
    require_disjoint(d_table, d_out, op, "d_table", "d_out");
    require_disjoint(d_table, idx, op, "d_table", "idx");
    if (rows == 0 || cols == 0 || n == 0)
        return; // adds nothing
    ctx.launch(ctx.kernel("rows", "scatter_add_rows"), grid(cols, rows), row_local(ctx.device()),
               d_table, d_out, idx, n, rows, cols);
}

void scale_rows(Context& ctx, const Tensor& out, const Tensor& x, const Tensor& s, int rows,
                int cols) {
    const char* op = "scale_rows";
    check_shape(rows, cols, op, "rows x cols");
    require_elements(out, elems(rows, cols), DType::f32, op, "out");
    require_elements(x, elems(rows, cols), DType::f32, op, "x");
    require_elements(s, static_cast<std::size_t>(rows), DType::f32, op, "s");
    require_same_or_disjoint(out, x, op, "out", "x");
    require_disjoint(out, s, op, "out", "s");
    if (rows == 0 || cols == 0)
        return;
    ctx.launch(ctx.kernel("rows", "scale_rows"), grid(cols, rows), row_local(ctx.device()), out, x,
               s, rows, cols);
}

void scale_rows_backward(Context& ctx, const Tensor& d_x, const Tensor& d_s, const Tensor& d_out,
                         const Tensor& x, const Tensor& s, int rows, int cols) {
    scale_rows_backward(ctx, d_x, d_s, d_out, x, s, rows, cols, rows_params(ctx.device()));
}

void scale_rows_backward(Context& ctx, const Tensor& d_x, const Tensor& d_s, const Tensor& d_out,
                         const Tensor& x, const Tensor& s, int rows, int cols,
                         const RowsParams& p) {
    const char* op = "scale_rows_backward";
    const int L = p.backward_local;
    if (L < 1 || (L & (L - 1)) != 0 ||
        static_cast<std::size_t>(L) > ctx.device().max_work_group_size)
        throw InvalidArgument(std::string(op) + ": backward_local " + str(L) +
                              " must be a power of two within the work-group limit");
    check_shape(rows, cols, op, "rows x cols");
    require_elements(d_x, elems(rows, cols), DType::f32, op, "d_x");
    require_elements(d_s, static_cast<std::size_t>(rows), DType::f32, op, "d_s");
    require_elements(d_out, elems(rows, cols), DType::f32, op, "d_out");
    require_elements(x, elems(rows, cols), DType::f32, op, "x");
    require_elements(s, static_cast<std::size_t>(rows), DType::f32, op, "s");
    require_same_or_disjoint(d_x, d_out, op, "d_x", "d_out");
    require_disjoint(d_x, x, op, "d_x", "x");
    require_disjoint(d_x, s, op, "d_x", "s");
    require_disjoint(d_s, d_x, op, "d_s", "d_x");
    require_disjoint(d_s, d_out, op, "d_s", "d_out");
    require_disjoint(d_s, x, op, "d_s", "x");
    require_disjoint(d_s, s, op, "d_s", "s");
    if (rows == 0)
        return;
    const auto local = static_cast<std::size_t>(L);
    ctx.launch(ctx.kernel("rows", "scale_rows_backward", Defines().set("RW_LOCAL", L).list()),
               Range(static_cast<std::size_t>(rows) * local), Range(local), d_x, d_s, d_out, x, s,
               rows, cols);
}

void axpby_rows(Context& ctx, const Tensor& out, const Tensor& a, const Tensor& x, const Tensor& b,
                const Tensor& y, int rows, int cols) {
    const char* op = "axpby_rows";
    check_shape(rows, cols, op, "rows x cols");
    require_elements(out, elems(rows, cols), DType::f32, op, "out");
    require_elements(a, static_cast<std::size_t>(rows), DType::f32, op, "a");
    require_elements(x, elems(rows, cols), DType::f32, op, "x");
    require_elements(b, static_cast<std::size_t>(rows), DType::f32, op, "b");
    require_elements(y, elems(rows, cols), DType::f32, op, "y");
    require_same_or_disjoint(out, x, op, "out", "x");
    require_same_or_disjoint(out, y, op, "out", "y");
    require_disjoint(out, a, op, "out", "a");
    require_disjoint(out, b, op, "out", "b");
    if (rows == 0 || cols == 0)
        return;
    ctx.launch(ctx.kernel("rows", "axpby_rows"), grid(cols, rows), row_local(ctx.device()), out, a,
               x, b, y, rows, cols);
}

} // namespace gcray::ops
