// Layout kernels of the model (DESIGN.md §5): images -> patch tokens and back (the adjoint, for
// the backward), the bilinear resampling of the triplane head's coarse token planes to the
// lookup resolution, forward and adjoint, and the 3x3 unfolding (im2col) of the images for the
// optional conv stem. Pure gathers: every output element is written by one
// work-item that reads its inputs in a fixed order, so results are deterministic without atomics.
// Work-items past the end of the problem (global sizes are rounded up) return early.

// ---------------------------------------------------------------------------------------------
// Patches. images [N, H, W, C] channel-last; tokens [N * Sy * Sx, P * P * C] with Sy = H / P,
// Sx = W / P; token (n, sy, sx) row-major, inside a token (py, px, c) row-major. A patch row
// (px, c) is P * C contiguous floats in both layouts, so the range is (P * C, N * Sy * Sx * P):
// one work-item per element of one patch row y = token * P + py.

// First image element of patch row y.
inline size_t patch_row_start(const int y, const int H, const int W, const int C, const int P) {
    const int Sy = H / P, Sx = W / P;
    const int py = y % P, t = y / P;
    const int sx = t % Sx, r = t / Sx;
    const int sy = r % Sy, n = r / Sy;
    return (((size_t)n * H + (size_t)sy * P + py) * W + (size_t)sx * P) * C;
}

__kernel void patchify(__global float* restrict tokens, const uint tokens_off, // [N S S, P P C]
                       __global const float* restrict images, const uint images_off, // [N, H, W, C]
                       const int rows, const int H, const int W, const int C, const int P) {
    tokens += tokens_off;
    images += images_off;
    const int x = get_global_id(0), y = get_global_id(1), run = P * C;
    if (x >= run || y >= rows)
        return;
    tokens[(size_t)y * run + x] = images[patch_row_start(y, H, W, C, P) + x];
}

// The adjoint (and inverse) of patchify: images from tokens, assigned.
__kernel void unpatchify(__global float* restrict images, const uint images_off, // [N, H, W, C]
                         __global const float* restrict tokens,
                         const uint tokens_off, // [N S S, P P C]
                         const int rows, const int H, const int W, const int C, const int P) {
    images += images_off;
    tokens += tokens_off;
    const int x = get_global_id(0), y = get_global_id(1), run = P * C;
    if (x >= run || y >= rows)
        return;
    images[patch_row_start(y, H, W, C, P) + x] = tokens[(size_t)y * run + x];
}

// ---------------------------------------------------------------------------------------------
// Plane resampling. planes [K, Rs, Rs, C] (K = 3 B planes) -> [K, Rd, Rd, C], bilinear with
// aligned corners like the triplane lookup: fine index j samples the coarse coordinate
// u = j (Rs - 1) / (Rd - 1), so texel 0 and texel R - 1 of both grids sit on the cube's faces and
// a fine texel reads exactly what a lookup of the coarse plane at its position returns. The
// fraction is computed from integers (exact rational), shared by forward and adjoint. Range
// (C, K * R * R): one work-item per (texel, channel).

// Lower coarse index and fraction of fine index j (Rs, Rd >= 2); i0 <= Rs - 2, f in [0, 1].
inline void resample_axis(const int j, const int Rs, const int Rd, int* i0, float* f) {
    const int num = j * (Rs - 1), den = Rd - 1;
    int i = num / den;
    float frac = (float)(num - i * den) / (float)den;
    if (i >= Rs - 1) {
        i = Rs - 2;
        frac = 1.f;
    }
    *i0 = i;
    *f = frac;
}

// Weight of coarse index i in the sample of fine index j.
inline float resample_weight(const int j, const int i, const int Rs, const int Rd) {
    int i0;
    float f;
    resample_axis(j, Rs, Rd, &i0, &f);
    return i == i0 ? 1.f - f : i == i0 + 1 ? f : 0.f;
}

__kernel void plane_resample(__global float* restrict dst, const uint dst_off, // [K, Rd, Rd, C]
                             __global const float* restrict src,
                             const uint src_off, // [K, Rs, Rs, C]
                             const int K, const int Rs, const int Rd, const int C) {
    dst += dst_off;
    src += src_off;
    const int c = get_global_id(0), t = get_global_id(1);
    if (c >= C || t >= K * Rd * Rd)
        return;
    const int col = t % Rd, row = (t / Rd) % Rd, k = t / (Rd * Rd);
    int ix, iy;
    float fx, fy;
    resample_axis(col, Rs, Rd, &ix, &fx);
    resample_axis(row, Rs, Rd, &iy, &fy);
    __global const float* p = src + (((size_t)k * Rs + iy) * Rs + ix) * C + c;
    const size_t rc = (size_t)Rs * C;
    const float top = (1.f - fx) * p[0] + fx * p[C];
    const float bottom = (1.f - fx) * p[rc] + fx * p[rc + C];
    dst[(size_t)t * C + c] = (1.f - fy) * top + fy * bottom;
}

// First and last fine index whose sample can touch coarse index i (a superset; the weights of the
// extra ones are 0).
inline void resample_span(const int i, const int Rs, const int Rd, int* j0, int* j1) {
    const int den = Rs - 1, num = Rd - 1;
    *j0 = i >= 1 ? ((i - 1) * num) / den : 0;
    *j1 = min(Rd - 1, ((i + 1) * num + den - 1) / den);
}

// Adjoint of plane_resample: d_src[k, i, a, c] = sum over fine (row j, col l) of
// w(j, i) w(l, a) d_dst[k, j, l, c], rows in ascending order, each row summed over ascending
// columns before it is weighted (assigned). Each work-item reads about (2 Rd / Rs + 3)^2 fine
// texels, so the cost is that of reading d_dst a few times over.
__kernel void plane_resample_adjoint(__global float* restrict d_src,
                                     const uint d_src_off, // [K, Rs, Rs, C]
                                     __global const float* restrict d_dst,
                                     const uint d_dst_off, // [K, Rd, Rd, C]
                                     const int K, const int Rs, const int Rd, const int C) {
    d_src += d_src_off;
    d_dst += d_dst_off;
    const int c = get_global_id(0), t = get_global_id(1);
    if (c >= C || t >= K * Rs * Rs)
        return;
    const int a = t % Rs, i = (t / Rs) % Rs, k = t / (Rs * Rs);
    int r0, r1, l0, l1;
    resample_span(i, Rs, Rd, &r0, &r1);
    resample_span(a, Rs, Rd, &l0, &l1);
    __global const float* plane = d_dst + (size_t)k * Rd * Rd * C + c;
    float acc = 0.f;
    for (int j = r0; j <= r1; ++j) {
        const float wy = resample_weight(j, i, Rs, Rd);
        if (wy == 0.f)
            continue;
        float row = 0.f;
        for (int l = l0; l <= l1; ++l) {
            const float wx = resample_weight(l, a, Rs, Rd);
            if (wx != 0.f)
                row += wx * plane[((size_t)j * Rd + l) * C];
        }
        acc += wy * row;
    }
    d_src[(size_t)t * C + c] = acc;
}

// ---------------------------------------------------------------------------------------------
// 3x3 input unfolding (im2col) for the optional conv stem (docs/model.md Encoder step 0): stride
// 1, zero padding 1. images [N, H, W, C] channel-last; cols [N * H * W, C * 9], row (n, y, x)
// row-major, column (c, ky, kx) row-major: cols[(n H + y) W + x, c 9 + ky 3 + kx] =
// images[n, y + ky - 1, x + kx - 1, c], 0 outside the image. Then a PyTorch Conv2d weight
// [Cout, C, 3, 3], reshaped to [Cout, 9 C], multiplies cols as a Linear. Range (9 C, N H W): one
// work-item per element of cols, a row of cols written contiguously.
__kernel void im2col3x3(__global float* restrict cols, const uint cols_off, // [N H W, 9 C]
                        __global const float* restrict images,
                        const uint images_off, // [N, H, W, C]
                        const int rows, const int H, const int W, const int C) {
    cols += cols_off;
    images += images_off;
    const int col = get_global_id(0), row = get_global_id(1);
    if (col >= 9 * C || row >= rows)
        return;
    const int c = col / 9, ky = (col % 9) / 3, kx = col % 3;
    const int x = row % W + kx - 1, y = (row / W) % H + ky - 1, n = row / (W * H);
    const bool inside = x >= 0 && x < W && y >= 0 && y < H;
    cols[(size_t)row * 9 * C + col] = inside ? images[(((size_t)n * H + y) * W + x) * C + c] : 0.f;
}
