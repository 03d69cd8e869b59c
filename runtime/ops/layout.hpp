// Layout ops of the model (kernels/layout.cl, DESIGN.md §5): images to patch tokens and back,
// the triplane head's coarse token planes resampled to the lookup resolution, and the 3x3
// unfolding (im2col) of the images for the optional conv stem.
//
// Token grid -> planes: the head's tokens [B, 3 * R^2, C] (plane-major, then row-major texels)
// and the planes [B, 3, R, R, C] the triplane lookup reads (runtime/ops/triplane.hpp: per item
// [3, R, R, C] channel-last, plane 0 = xy, 1 = xz, 2 = yz, texel [row = b][col = a]) are the same
// memory order, so at one resolution a token tensor IS the planes (Tensor::reshaped, no kernel).
// The head has 3 R_q^2 query tokens (R_q = 8-16) and the planes R = 32-64 texels, so
// plane_resample() maps [B, 3, R_q, R_q, C] -> [B, 3, R, R, C] bilinearly, and its adjoint
// carries the gradient back.
#pragma once

#include "runtime/context.hpp"

namespace gcray::ops {

// Images [N, H, W, C] (channel-last) cut into P x P patches.
struct PatchDesc {
    int batch = 0;    // N >= 0
    int height = 0;   // H: a multiple of patch
    int width = 0;    // W: a multiple of patch
    int channels = 3; // C >= 1
    int patch = 0;    // P >= 1
};

// Tokens of all images: N * (H / P) * (W / P).
long patch_tokens(const PatchDesc& d);

// tokens[(n * Sy + sy) * Sx + sx, (py * P + px) * C + c] = images[n, sy * P + py, sx * P + px, c]
// with Sy = H / P, Sx = W / P: tokens row-major over (n, sy, sx), inside a token (py, px, c)
// row-major (the order of a flattened [P, P, C] patch). tokens must not overlap images.
void patchify(Context& ctx, const PatchDesc& d,
              const Tensor& tokens, // [N * Sy * Sx, P * P * C]
              const Tensor& images  // [N, H, W, C]
);
// The adjoint of patchify, which is also its inverse (a permutation): images from tokens, as
// the backward of patchify (d_images from d_tokens, assigned). images must not overlap tokens.
void unpatchify(Context& ctx, const PatchDesc& d,
                const Tensor& images, // [N, H, W, C]
                const Tensor& tokens  // [N * Sy * Sx, P * P * C]
);

// Resampling of B items of 3 planes from src_res to dst_res (either way; equal is a copy).
// Bilinear with aligned corners, like the triplane lookup: destination texel j samples source
// coordinate j (Rs - 1) / (Rd - 1) along each axis, so the corner texels of both grids sit on the
// faces of the same cube [-B, B]^3 and each destination texel equals a lookup of the source
// plane at that texel's position.
struct PlaneResampleDesc {
    int batch = 0;    // B >= 0 items of 3 planes each
    int src_res = 0;  // Rs >= 2
    int dst_res = 0;  // Rd >= 2
    int channels = 0; // C >= 1
};

// dst = bilinear(src). dst must not overlap src.
void plane_resample(Context& ctx, const PlaneResampleDesc& d,
                    const Tensor& dst, // [B, 3, Rd, Rd, C]
                    const Tensor& src  // [B, 3, Rs, Rs, C] (= tokens [B, 3 Rs^2, C])
);
// The adjoint (the backward of plane_resample): d_src = U^T d_dst, ASSIGNED (src is an
// activation: the head's projected tokens). Deterministic: a gather, no atomics. d_src must not
// overlap d_dst.
void plane_resample_adjoint(Context& ctx, const PlaneResampleDesc& d,
                            const Tensor& d_src, // [B, 3, Rs, Rs, C] assigned
                            const Tensor& d_dst  // [B, 3, Rd, Rd, C]
);

// Images [N, H, W, C] (channel-last) for the 3x3 convolution of the optional conv stem
// (docs/model.md Encoder step 0: stride 1, zero padding 1).
struct Im2colDesc {
    int batch = 0;    // N >= 0
    int height = 0;   // H >= 0
    int width = 0;    // W >= 0
    int channels = 3; // C >= 1
};

// cols[(n * H + y) * W + x, c * 9 + ky * 3 + kx] = images[n, y + ky - 1, x + kx - 1, c], 0 where
// that falls outside the image: rows (n, y, x) row-major, inside a row (c, ky, kx) row-major, so a
// PyTorch Conv2d(C, Cout, 3, padding=1) weight [Cout, C, 3, 3] reshaped to [Cout, 9 C] is a Linear
// on cols (gemm with trans_b, bias epilogue) whose output [N * H * W, Cout] is the convolved
// images [N, H, W, Cout], channel-last. No backward: the stem is the first layer and the images
// take no gradient (the stem weight's gradient is cols^T d_out, a plain GEMM). cols must not
// overlap images.
void im2col3x3(Context& ctx, const Im2colDesc& d,
               const Tensor& cols,  // [N * H * W, 9 * C]
               const Tensor& images // [N, H, W, C]
);

} // namespace gcray::ops
