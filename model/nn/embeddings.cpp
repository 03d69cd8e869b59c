// Patch, position and timestep embeddings (embeddings.hpp).
#include "model/nn/embeddings.hpp"

#include "runtime/error.hpp"
#include "runtime/ops/activation.hpp"
#include "runtime/ops/elementwise.hpp"
#include "runtime/ops/rows.hpp"
#include "runtime/profiler.hpp"

#include <cmath>

namespace gcray::nn {

std::vector<float> sincos_2d_positions(int grid, int width) {
    if (width % 4 != 0 || width < 4)
        throw InvalidArgument("sincos_2d_positions: width " + std::to_string(width) +
                              " is not a positive multiple of 4");
    const int q = width / 4;
    std::vector<float> out(static_cast<std::size_t>(grid) * grid * width);
    for (int sy = 0; sy < grid; ++sy)
        for (int sx = 0; sx < grid; ++sx) {
            float* row = out.data() + (static_cast<std::size_t>(sy) * grid + sx) * width;
            for (int k = 0; k < q; ++k) {
                const double w = std::pow(10000.0, -static_cast<double>(k) / q);
                row[k] = static_cast<float>(std::sin(sx * w));
                row[q + k] = static_cast<float>(std::cos(sx * w));
                row[2 * q + k] = static_cast<float>(std::sin(sy * w));
                row[3 * q + k] = static_cast<float>(std::cos(sy * w));
            }
        }
    return out;
}

std::vector<float> timestep_frequencies(int steps, int width) {
    if (width % 2 != 0 || width < 2)
        throw InvalidArgument("timestep_frequencies: width " + std::to_string(width) +
                              " is not a positive even number");
    const int h = width / 2;
    std::vector<float> out(static_cast<std::size_t>(steps) * width);
    for (int t = 0; t < steps; ++t)
        for (int k = 0; k < h; ++k) {
            const double w = std::exp(-std::log(10000.0) * k / h);
            out[static_cast<std::size_t>(t) * width + k] = static_cast<float>(std::cos(t * w));
            out[static_cast<std::size_t>(t) * width + h + k] = static_cast<float>(std::sin(t * w));
        }
    return out;
}

PatchEmbedding::PatchEmbedding(Store& store, const std::string& proj_name,
                               const std::string& view_name, int in, int width, int grid,
                               int max_batch, int max_views)
    : store_(store), width_(width), tokens_per_view_(grid * grid), max_batch_(max_batch),
      max_views_(max_views),
      proj_(store, proj_name, in, width, max_batch * max_views * grid * grid) {
    label_ = scope_label("patch_embed");
    view_embed_ = store.parameter(view_name, {2, width}, Init::normal_002, Group::no_decay);
    pos_ = store.constant("const.sincos." + std::to_string(grid) + "." + std::to_string(width),
                          sincos_2d_positions(grid, width));
    const std::size_t rows = static_cast<std::size_t>(max_batch) * max_views * tokens_per_view_;
    marker_ = store.activation(proj_name + ".view_marker", rows * width);
    out_ = store.activation(proj_name + ".tokens", rows * width);
    for (int N = 1; N <= max_views; ++N) {
        std::vector<std::int32_t> idx(static_cast<std::size_t>(max_batch) * N * tokens_per_view_);
        for (std::size_t r = 0; r < idx.size(); ++r)
            idx[r] = (r / tokens_per_view_) % N == 0 ? 1 : 0;
        view_index_.push_back(store.constant_i32("const.view0." + std::to_string(max_batch) + "." +
                                                     std::to_string(N) + "." +
                                                     std::to_string(tokens_per_view_),
                                                 std::move(idx)));
    }
}

Tensor PatchEmbedding::forward(Context& ctx, const Tensor& patches, int B, int N) {
    ProfileScope scope(ctx, label_);
    if (B < 1 || B > max_batch_ || N < 1 || N > max_views_)
        throw InvalidArgument("nn::PatchEmbedding: batch " + std::to_string(B) + " x " +
                              std::to_string(N) + " views exceeds the plan");
    const int rows = B * N * tokens_per_view_;
    const Tensor x = store_.act(out_, {rows, width_});
    proj_.forward_into(ctx, x, patches, rows);
    ops::add_rows(ctx, x, x, store_.act(pos_, {tokens_per_view_, width_}), rows, width_,
                  tokens_per_view_);
    const Tensor marker = store_.act(marker_, {rows, width_});
    ops::gather_rows(ctx, marker, store_.act(view_index_[N - 1], {rows}),
                     store_.param(view_embed_, {2, width_}), rows, 2, width_);
    ops::axpby(ctx, x, 1.f, x, 1.f, marker, static_cast<long>(rows) * width_);
    return x;
}

void PatchEmbedding::backward(Context& ctx, const Tensor* d_patches, const Tensor& d_tokens,
                              const Tensor& patches, int B, int N) {
    ProfileScope scope(ctx, label_);
    const int rows = B * N * tokens_per_view_;
    ops::scatter_add_rows(ctx, store_.grad(view_embed_, {2, width_}), d_tokens,
                          store_.act(view_index_[N - 1], {rows}), rows, 2, width_);
    proj_.backward(ctx, d_patches, d_tokens, patches, rows);
}

TimestepEmbedding::TimestepEmbedding(Store& store, const std::string& name, int width, int steps,
                                     int max_batch)
    : store_(store), width_(width), steps_(steps),
      fc1_(store, name + ".fc1", width, width, max_batch,
           LinearOptions{true, false, Init::normal_002, Init::zeros}),
      fc2_(store, name + ".fc2", width, width, max_batch,
           LinearOptions{true, false, Init::normal_002, Init::zeros}) {
    label_ = scope_label(name);
    table_ =
        store.constant("const.timesteps." + std::to_string(steps) + "." + std::to_string(width),
                       timestep_frequencies(steps, width));
    const std::size_t n = static_cast<std::size_t>(max_batch) * width;
    freq_ = store.activation(name + ".freq", n);
    h1_ = store.activation(name + ".silu1", n);
    temb_ = store.activation(name + ".temb", n);
    c_ = store.activation(name + ".c", n);
    d_h_ = store.shared("grad.temb", 2 * n);
}

Tensor TimestepEmbedding::forward(Context& ctx, const Tensor& t, int B) {
    ProfileScope scope(ctx, label_);
    const long n = static_cast<long>(B) * width_;
    const Tensor freq = store_.act(freq_, {B, width_});
    ops::gather_rows(ctx, freq, t, store_.act(table_, {steps_, width_}), B, steps_, width_);
    const Tensor h1 = store_.act(h1_, {B, width_});
    ops::silu_forward(ctx, h1, fc1_.forward(ctx, freq, B), n);
    const Tensor temb = store_.act(temb_, {B, width_});
    fc2_.forward_into(ctx, temb, h1, B);
    const Tensor c = store_.act(c_, {B, width_});
    ops::silu_forward(ctx, c, temb, n);
    return c;
}

void TimestepEmbedding::backward(Context& ctx, const Tensor& d_c, int B) {
    ProfileScope scope(ctx, label_);
    const long n = static_cast<long>(B) * width_;
    const Tensor d_all = store_.act(d_h_, {2 * B, width_});
    const Tensor d_temb = d_all.rows(0, B), d_h1 = d_all.rows(B, B);
    ops::silu_backward(ctx, d_temb, d_c, store_.act(temb_, {B, width_}), n);
    fc2_.backward(ctx, &d_h1, d_temb, store_.act(h1_, {B, width_}), B);
    ops::silu_backward(ctx, d_h1, d_h1, fc1_.output(B), n);
    fc1_.backward(ctx, nullptr, d_h1, store_.act(freq_, {B, width_}), B);
}

} // namespace gcray::nn
