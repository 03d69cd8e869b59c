// Launchers for kernels/layout.cl: descriptor and size checks, launch geometry.
#include "runtime/ops/layout.hpp"

#include <algorithm>
#include <climits>
#include <string>

namespace gcray::ops {
namespace {

std::string str(long long v) {
    return std::to_string(v);
}

// Work-group shape for a (contiguous, rows) range whose contiguous extent is `width`. GPUs: 64
// along the row (coalesced). CPUs: PoCL runs a group as one loop vectorised across work-items
// and pays a fixed cost per group, so groups span several rows: up to 16 along the row (the
// smallest power of two covering `width`) times enough rows for 256 work-items. With one row per
// group, patchify at 8 x 5 views of 64^2 pixels was 41k groups and ~15 ms, 7 % of a step.
Range row_local(const DeviceInfo& d, std::size_t width) {
    const std::size_t max_wg = d.max_work_group_size;
    if (!d.is_cpu())
        return Range(std::min<std::size_t>(64, max_wg), 1);
    std::size_t x = 1;
    while (x < width && x < 16)
        x *= 2;
    x = std::min(x, max_wg);
    return Range(x, std::max<std::size_t>(1, std::min<std::size_t>(256, max_wg) / x));
}

std::size_t check_patch(const PatchDesc& d, const char* op) {
    if (d.batch < 0 || d.channels < 1 || d.patch < 1 || d.height < 0 || d.width < 0 ||
        d.height % d.patch != 0 || d.width % d.patch != 0)
        throw InvalidArgument(std::string(op) +
                              ": needs batch >= 0, channels >= 1, patch >= 1 and height, width "
                              "multiples of patch; got N " +
                              str(d.batch) + ", H " + str(d.height) + ", W " + str(d.width) +
                              ", C " + str(d.channels) + ", P " + str(d.patch));
    const long long n = static_cast<long long>(d.batch) * d.height * d.width * d.channels;
    if (n > INT_MAX)
        throw InvalidArgument(std::string(op) + ": " + str(n) +
                              " elements exceed the 32-bit index range of the kernel");
    return static_cast<std::size_t>(n);
}

void launch_patches(Context& ctx, const PatchDesc& d, const Tensor& out, const Tensor& in,
                    const char* kernel) {
    // One range row per patch row: N * Sy * Sx tokens of P rows = N * H * (W / P) rows.
    const int rows = d.batch * d.height * (d.width / d.patch);
    if (rows == 0)
        return;
    ctx.launch(ctx.kernel("layout", kernel),
               Range(static_cast<std::size_t>(d.patch) * static_cast<std::size_t>(d.channels),
                     static_cast<std::size_t>(rows)),
               row_local(ctx.device(), static_cast<std::size_t>(d.patch * d.channels)), out, in,
               rows, d.height, d.width, d.channels, d.patch);
}

std::size_t check_resample(const PlaneResampleDesc& d, const char* op, std::size_t* src_elems) {
    if (d.batch < 0 || d.src_res < 2 || d.dst_res < 2 || d.channels < 1)
        throw InvalidArgument(std::string(op) +
                              ": needs batch >= 0, src_res >= 2, dst_res >= 2, channels >= 1; "
                              "got B " +
                              str(d.batch) + ", Rs " + str(d.src_res) + ", Rd " + str(d.dst_res) +
                              ", C " + str(d.channels));
    const long long planes = 3LL * d.batch;
    const long long dst = planes * d.dst_res * d.dst_res * d.channels;
    const long long src = planes * d.src_res * d.src_res * d.channels;
    if (std::max(dst, src) > INT_MAX)
        throw InvalidArgument(std::string(op) + ": " + str(std::max(dst, src)) +
                              " elements exceed the 32-bit index range of the kernel");
    *src_elems = static_cast<std::size_t>(src);
    return static_cast<std::size_t>(dst);
}

void require_disjoint(const Tensor& a, const Tensor& b, const char* op, const char* an,
                      const char* bn) {
    if (a.overlaps(b))
        throw InvalidArgument(std::string(op) + ": '" + an + "' must not overlap '" + bn + "'");
}

} // namespace

long patch_tokens(const PatchDesc& d) {
    return d.patch < 1 ? 0
                       : static_cast<long>(d.batch) * (d.height / d.patch) * (d.width / d.patch);
}

void patchify(Context& ctx, const PatchDesc& d, const Tensor& tokens, const Tensor& images) {
    const char* op = "patchify";
    const std::size_t n = check_patch(d, op);
    require_elements(tokens, n, DType::f32, op, "tokens");
    require_elements(images, n, DType::f32, op, "images");
    require_disjoint(tokens, images, op, "tokens", "images");
    launch_patches(ctx, d, tokens, images, "patchify");
}

void unpatchify(Context& ctx, const PatchDesc& d, const Tensor& images, const Tensor& tokens) {
    const char* op = "unpatchify";
    const std::size_t n = check_patch(d, op);
    require_elements(images, n, DType::f32, op, "images");
    require_elements(tokens, n, DType::f32, op, "tokens");
    require_disjoint(images, tokens, op, "images", "tokens");
    launch_patches(ctx, d, images, tokens, "unpatchify");
}

void plane_resample(Context& ctx, const PlaneResampleDesc& d, const Tensor& dst,
                    const Tensor& src) {
    const char* op = "plane_resample";
    std::size_t src_n = 0;
    const std::size_t dst_n = check_resample(d, op, &src_n);
    require_elements(dst, dst_n, DType::f32, op, "dst");
    require_elements(src, src_n, DType::f32, op, "src");
    require_disjoint(dst, src, op, "dst", "src");
    const int K = 3 * d.batch;
    if (K == 0)
        return;
    ctx.launch(
        ctx.kernel("layout", "plane_resample"),
        Range(static_cast<std::size_t>(d.channels), dst_n / static_cast<std::size_t>(d.channels)),
        row_local(ctx.device(), static_cast<std::size_t>(d.channels)), dst, src, K, d.src_res,
        d.dst_res, d.channels);
}

void plane_resample_adjoint(Context& ctx, const PlaneResampleDesc& d, const Tensor& d_src,
                            const Tensor& d_dst) {
    const char* op = "plane_resample_adjoint";
    std::size_t src_n = 0;
    const std::size_t dst_n = check_resample(d, op, &src_n);
    require_elements(d_src, src_n, DType::f32, op, "d_src");
    require_elements(d_dst, dst_n, DType::f32, op, "d_dst");
    require_disjoint(d_src, d_dst, op, "d_src", "d_dst");
    const int K = 3 * d.batch;
    if (K == 0)
        return;
    ctx.launch(
        ctx.kernel("layout", "plane_resample_adjoint"),
        Range(static_cast<std::size_t>(d.channels), src_n / static_cast<std::size_t>(d.channels)),
        row_local(ctx.device(), static_cast<std::size_t>(d.channels)), d_src, d_dst, K, d.src_res,
        d.dst_res, d.channels);
}

void im2col3x3(Context& ctx, const Im2colDesc& d, const Tensor& cols, const Tensor& images) {
    const char* op = "im2col3x3";
    if (d.batch < 0 || d.height < 0 || d.width < 0 || d.channels < 1)
        throw InvalidArgument(std::string(op) +
                              ": needs batch, height, width >= 0 and channels >= 1; got N " +
                              str(d.batch) + ", H " + str(d.height) + ", W " + str(d.width) +
                              ", C " + str(d.channels));
    const long long rows = static_cast<long long>(d.batch) * d.height * d.width;
    const long long n = rows * d.channels;
    if (9 * n > INT_MAX)
        throw InvalidArgument(std::string(op) + ": " + str(9 * n) +
                              " elements exceed the 32-bit index range of the kernel");
    require_elements(cols, 9 * static_cast<std::size_t>(n), DType::f32, op, "cols");
    require_elements(images, static_cast<std::size_t>(n), DType::f32, op, "images");
    require_disjoint(cols, images, op, "cols", "images");
    if (rows == 0)
        return;
    ctx.launch(ctx.kernel("layout", "im2col3x3"),
               Range(9 * static_cast<std::size_t>(d.channels), static_cast<std::size_t>(rows)),
               row_local(ctx.device(), static_cast<std::size_t>(9 * d.channels)), cols, images,
               static_cast<int>(rows), d.height, d.width, d.channels);
}

} // namespace gcray::ops
