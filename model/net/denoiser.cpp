// The ray denoiser (denoiser.hpp).
#include "model/net/denoiser.hpp"

#include "runtime/error.hpp"
#include "runtime/ops/elementwise.hpp"
#include "runtime/profiler.hpp"

#include <string>

namespace gcray::net {

std::vector<float> patch_ndc(int grid) {
    std::vector<float> out(static_cast<std::size_t>(grid) * grid * 2);
    for (int sy = 0; sy < grid; ++sy)
        for (int sx = 0; sx < grid; ++sx) {
            const std::size_t r = static_cast<std::size_t>(sy) * grid + sx;
            out[2 * r] = static_cast<float>((sx + 0.5) / grid * 2 - 1);
            out[2 * r + 1] = static_cast<float>((sy + 0.5) / grid * 2 - 1);
        }
    return out;
}

namespace {

int grid_of(const ModelConfig& c) {
    return c.image_size / c.patch;
}

} // namespace

Denoiser::Denoiser(nn::Store& store, const ModelConfig& c, int feature_width, int max_batch)
    : store_(store), width_(c.denoiser.width), feature_width_(c.encoder.width),
      tokens_per_view_(grid_of(c) * grid_of(c)), max_batch_(max_batch), max_views_(c.max_views),
      input_(store, "denoiser.input", {7, c.encoder.width, 1, feature_width, 2}, c.denoiser.width,
             max_batch * c.max_views * grid_of(c) * grid_of(c)),
      t_embed_(store, "denoiser.t_embed", c.denoiser.width, c.diffusion.steps, max_batch),
      final_(store, "denoiser.final", c.denoiser.width, 7, max_batch,
             c.max_views * grid_of(c) * grid_of(c)) {
    const int max_len = c.max_views * tokens_per_view_;
    for (int i = 0; i < c.denoiser.depth; ++i)
        blocks_.push_back(
            std::make_unique<nn::DiTBlock>(store, "denoiser.blocks." + std::to_string(i), width_,
                                           c.denoiser.mlp_ratio, max_batch, max_len));
    // Token r of any batch sits at patch r % L: one NDC row per token of the largest batch.
    const std::vector<float> grid = patch_ndc(grid_of(c));
    std::vector<float> ndc;
    const int rows = max_batch * max_len;
    ndc.reserve(static_cast<std::size_t>(rows) * 2);
    for (int r = 0; r < rows; ++r) {
        ndc.push_back(grid[2 * static_cast<std::size_t>(r % tokens_per_view_)]);
        ndc.push_back(grid[2 * static_cast<std::size_t>(r % tokens_per_view_) + 1]);
    }
    ndc_ = store.constant("const.ndc." + std::to_string(rows) + "." + std::to_string(grid_of(c)),
                          std::move(ndc));
    d_res_ = store.shared("grad.denoiser_residual", static_cast<std::size_t>(rows) * width_);
    d_c_ = store.activation("denoiser.grad_c", static_cast<std::size_t>(max_batch) * width_);
    d_scratch_ =
        store.shared("grad.denoiser_features", static_cast<std::size_t>(rows) * c.encoder.width);
}

Tensor Denoiser::block_input(std::size_t i, int rows) const {
    return i == 0 ? input_.output(rows) : blocks_[i - 1]->output(rows);
}

Tensor Denoiser::forward(Context& ctx, const DenoiserInputs& in, int B, int N) {
    ProfileScope scope(ctx, "denoiser");
    if (B < 1 || B > max_batch_ || N < 1 || N > max_views_)
        throw InvalidArgument("net::Denoiser: " + std::to_string(B) + " scenes of " +
                              std::to_string(N) + " views exceed the plan");
    const int T = N * tokens_per_view_, rows = B * T;
    Tensor x = input_.forward(
        ctx, {in.rays, in.features, in.cond_sdf, in.cond_feat, store_.act(ndc_, {rows, 2})}, rows);
    const Tensor c = t_embed_.forward(ctx, in.t, B);
    for (auto& b : blocks_)
        x = b->forward(ctx, x, c, B, T);
    return final_.forward(ctx, x, c, B, T);
}

void Denoiser::backward(Context& ctx, const DenoiserGradients& d_in, const Tensor& d_out,
                        const DenoiserInputs& in, int B, int N) {
    ProfileScope scope(ctx, "denoiser");
    const int T = N * tokens_per_view_, rows = B * T;
    const Tensor c = t_embed_.output(B);
    const Tensor d_c = store_.act(d_c_, {B, width_});
    const Tensor d_res = store_.act(d_res_, {rows, width_});
    ops::fill(ctx, d_c, 0.f);
    final_.backward(ctx, d_res, d_c, d_out, block_input(blocks_.size(), rows), c, B, T);
    for (std::size_t i = blocks_.size(); i-- > 0;)
        blocks_[i]->backward(ctx, d_res, d_c, block_input(i, rows), c, B, T);
    t_embed_.backward(ctx, d_c, B);
    // The image features are accumulated into: their gradient from the triplane head is there.
    const int We = feature_width_;
    const Tensor d_feat_tmp = store_.act(d_scratch_, {rows, We});
    input_.backward(ctx, {Tensor(), d_feat_tmp, d_in.cond_sdf, d_in.cond_feat, Tensor()}, d_res,
                    {in.rays, in.features, in.cond_sdf, in.cond_feat, store_.act(ndc_, {rows, 2})},
                    rows);
    ops::axpby(ctx, d_in.features, 1.f, d_in.features, 1.f, d_feat_tmp,
               static_cast<long>(rows) * We);
}

double Denoiser::forward_flops(int B, int N) const {
    const int T = N * tokens_per_view_;
    double f = input_.forward_flops(B * T) + t_embed_.forward_flops(B) + final_.forward_flops(B, T);
    for (const auto& b : blocks_)
        f += b->forward_flops(B, T);
    return f;
}

} // namespace gcray::net
