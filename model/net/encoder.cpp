// The image encoder (encoder.hpp).
#include "model/net/encoder.hpp"

#include "runtime/error.hpp"
#include "runtime/ops/layout.hpp"
#include "runtime/profiler.hpp"

#include <string>

namespace gcray::net {

Encoder::Encoder(nn::Store& store, const ModelConfig& c, int max_batch)
    : store_(store), image_(c.image_size), patch_(c.patch), grid_(c.image_size / c.patch),
      tokens_(grid_ * grid_), width_(c.encoder.width), stem_channels_(c.encoder.conv_stem),
      max_batch_(max_batch), max_views_(c.max_views),
      embed_(store, "encoder.patch_embed.proj", "encoder.view_embed.weight",
             c.patch * c.patch * (c.encoder.conv_stem > 0 ? c.encoder.conv_stem : 3),
             c.encoder.width, grid_, max_batch, c.max_views),
      norm_(store, "encoder.norm", c.encoder.width, max_batch * c.max_views * tokens_) {
    const std::size_t pixels = static_cast<std::size_t>(max_batch) * c.max_views * image_ * image_;
    if (stem_channels_ > 0) {
        // The 3x3 convolution is a GEMM over the unfolded images, GELU fused (docs/model.md).
        nn::LinearOptions o{true, true};
        o.checkpoint_weight_shape = {stem_channels_, 3, 3, 3};
        stem_ = std::make_unique<nn::Linear>(store, "encoder.stem", 27, stem_channels_,
                                             static_cast<int>(pixels), o);
        cols_ = store.activation("encoder.stem.cols", pixels * 27);
        d_stem_ = store.activation("encoder.stem.grad", pixels * stem_channels_);
    }
    for (int i = 0; i < c.encoder.depth; ++i)
        blocks_.push_back(std::make_unique<nn::Block>(store, "encoder.blocks." + std::to_string(i),
                                                      width_, c.encoder.mlp_ratio,
                                                      max_batch * c.max_views, tokens_));
    const std::size_t rows = static_cast<std::size_t>(max_batch) * c.max_views * tokens_;
    const int in = patch_ * patch_ * channels();
    patches_ = store.activation("encoder.patches", rows * in);
    if (stem_channels_ > 0)
        d_patches_ = store.activation("encoder.patches.grad", rows * in);
    d_res_ = store.shared("grad.encoder_residual", rows * width_);
}

Tensor Encoder::forward(Context& ctx, const Tensor& images, int B, int N) {
    ProfileScope scope(ctx, "encoder");
    if (B < 1 || B > max_batch_ || N < 1 || N > max_views_)
        throw InvalidArgument("net::Encoder: " + std::to_string(B) + " scenes of " +
                              std::to_string(N) + " views exceed the plan (" +
                              std::to_string(max_batch_) + " of " + std::to_string(max_views_) +
                              ")");
    const int rows = B * N * tokens_, C = channels();
    const Tensor patches = store_.act(patches_, {rows, patch_ * patch_ * C});
    Tensor pixels = images;
    if (stem_) {
        const int n = B * N * image_ * image_;
        const Tensor cols = store_.act(cols_, {n, 27});
        ops::im2col3x3(ctx, ops::Im2colDesc{B * N, image_, image_, 3}, cols, images);
        pixels = stem_->forward(ctx, cols, n);
    }
    ops::patchify(ctx, ops::PatchDesc{B * N, image_, image_, C, patch_}, patches, pixels);
    Tensor x = embed_.forward(ctx, patches, B, N);
    for (auto& block : blocks_)
        x = block->forward(ctx, x, B * N, tokens_);
    return norm_.forward(ctx, x, rows);
}

void Encoder::backward(Context& ctx, const Tensor& d_features, int B, int N) {
    ProfileScope scope(ctx, "encoder");
    const int rows = B * N * tokens_;
    const Tensor d_res = store_.act(d_res_, {rows, width_});
    const Tensor last = blocks_.empty() ? embed_output(rows) : blocks_.back()->output(rows);
    norm_.backward(ctx, d_res, d_features, last, rows);
    for (std::size_t i = blocks_.size(); i-- > 0;) {
        const Tensor in = i == 0 ? embed_output(rows) : blocks_[i - 1]->output(rows);
        blocks_[i]->backward(ctx, d_res, in, B * N, tokens_);
    }
    const int C = channels();
    const Tensor patches = store_.act(patches_, {rows, patch_ * patch_ * C});
    if (!stem_) {
        embed_.backward(ctx, nullptr, d_res, patches, B, N);
        return;
    }
    const Tensor d_patches = store_.act(d_patches_, {rows, patch_ * patch_ * C});
    embed_.backward(ctx, &d_patches, d_res, patches, B, N);
    const int n = B * N * image_ * image_;
    const Tensor d_pixels = store_.act(d_stem_, {B * N, image_, image_, C});
    ops::unpatchify(ctx, ops::PatchDesc{B * N, image_, image_, C, patch_}, d_pixels, d_patches);
    stem_->backward(ctx, nullptr, d_pixels.reshaped({n, C}), store_.act(cols_, {n, 27}), n);
}

Tensor Encoder::embed_output(int rows) const {
    return embed_.output(rows);
}

double Encoder::forward_flops(int B, int N) const {
    double f = embed_.forward_flops(B, N);
    if (stem_)
        f += stem_->forward_flops(B * N * image_ * image_);
    for (const auto& b : blocks_)
        f += b->forward_flops(B * N, tokens_);
    return f;
}

} // namespace gcray::net
