// The triplane head (triplane_head.hpp).
#include "model/net/triplane_head.hpp"

#include "runtime/error.hpp"
#include "runtime/ops/elementwise.hpp"
#include "runtime/ops/layout.hpp"
#include "runtime/profiler.hpp"

#include <string>

namespace gcray::net {

TriplaneHead::TriplaneHead(nn::Store& store, const ModelConfig& c, int max_batch)
    : store_(store), width_(c.triplane.width), query_res_(c.triplane.query_res),
      queries_(3 * c.triplane.query_res * c.triplane.query_res), channels_(c.triplane.channels),
      resolution_(c.triplane.resolution), feature_width_(c.encoder.width), max_batch_(max_batch),
      norm_(store, "triplane.norm", c.triplane.width,
            max_batch * 3 * c.triplane.query_res * c.triplane.query_res),
      out_(store, "triplane.out", c.triplane.width, c.triplane.channels,
           max_batch * 3 * c.triplane.query_res * c.triplane.query_res) {
    const int max_tokens = c.max_views * (c.image_size / c.patch) * (c.image_size / c.patch);
    query_param_ = store.parameter("triplane.queries", {queries_, width_}, nn::Init::normal_002,
                                   nn::Group::no_decay);
    for (int i = 0; i < c.triplane.cross_blocks; ++i)
        cross_.push_back(std::make_unique<nn::CrossBlock>(
            store, "triplane.cross." + std::to_string(i), width_, feature_width_,
            c.triplane.mlp_ratio, max_batch, queries_, max_tokens));
    for (int i = 0; i < c.triplane.self_blocks; ++i)
        blocks_.push_back(std::make_unique<nn::Block>(store, "triplane.blocks." + std::to_string(i),
                                                      width_, c.triplane.mlp_ratio, max_batch,
                                                      queries_));
    const std::size_t rows = static_cast<std::size_t>(max_batch) * queries_;
    x0_ = store.activation("triplane.x0", rows * width_);
    planes_ = store.activation("triplane.planes", static_cast<std::size_t>(max_batch) * 3 *
                                                      resolution_ * resolution_ * channels_);
    coarse_d_ = store.shared("grad.triplane_coarse", rows * channels_);
    d_res_ = store.shared("grad.triplane_residual", rows * width_);
}

Tensor TriplaneHead::block_input(std::size_t i, int rows) const {
    // Block i of the sequence cross..., blocks... reads the previous one's output.
    if (i == 0)
        return store_.act(x0_, {rows, width_});
    if (i <= cross_.size())
        return cross_[i - 1]->output(rows);
    return blocks_[i - 1 - cross_.size()]->output(rows);
}

Tensor TriplaneHead::forward(Context& ctx, const Tensor& features, int B, int M) {
    ProfileScope scope(ctx, "triplane");
    if (B < 1 || B > max_batch_)
        throw InvalidArgument("net::TriplaneHead: batch " + std::to_string(B) +
                              " exceeds the plan");
    const int rows = B * queries_;
    // Every scene starts from the same learned queries.
    const Tensor x0 = store_.act(x0_, {rows, width_});
    ops::fill(ctx, x0, 0.f);
    ops::add_rows(ctx, x0, x0, store_.param(query_param_, {queries_, width_}), rows, width_,
                  queries_);
    Tensor x = x0;
    for (auto& b : cross_)
        x = b->forward(ctx, x, features, B, queries_, M);
    for (auto& b : blocks_)
        x = b->forward(ctx, x, B, queries_);
    const Tensor coarse = out_.forward(ctx, norm_.forward(ctx, x, rows), rows);
    const Tensor planes = store_.act(planes_, {B, 3, resolution_, resolution_, channels_});
    ops::plane_resample(ctx, ops::PlaneResampleDesc{B, query_res_, resolution_, channels_}, planes,
                        coarse);
    return planes;
}

void TriplaneHead::backward(Context& ctx, const Tensor& d_features, const Tensor& d_planes,
                            const Tensor& features, int B, int M) {
    ProfileScope scope(ctx, "triplane");
    const int rows = B * queries_;
    const Tensor d_coarse = store_.act(coarse_d_, {rows, channels_});
    ops::plane_resample_adjoint(ctx, ops::PlaneResampleDesc{B, query_res_, resolution_, channels_},
                                d_coarse, d_planes);
    const Tensor d_res = store_.act(d_res_, {rows, width_});
    const std::size_t n_blocks = cross_.size() + blocks_.size();
    out_.backward(ctx, &d_res, d_coarse, norm_.output(rows), rows);
    norm_.backward(ctx, d_res, d_res, block_input(n_blocks, rows), rows);
    for (std::size_t i = blocks_.size(); i-- > 0;)
        blocks_[i]->backward(ctx, d_res, block_input(cross_.size() + i, rows), B, queries_);
    for (std::size_t i = cross_.size(); i-- > 0;)
        cross_[i]->backward(ctx, d_res, d_features, block_input(i, rows), features, B, queries_, M);
    ops::add_rows_backward(ctx, store_.grad(query_param_, {queries_, width_}), d_res, rows, width_,
                           queries_);
}

double TriplaneHead::forward_flops(int B, int M) const {
    double f = out_.forward_flops(B * queries_);
    for (const auto& b : cross_)
        f += b->forward_flops(B, queries_, M);
    for (const auto& b : blocks_)
        f += b->forward_flops(B, queries_);
    return f;
}

} // namespace gcray::net
