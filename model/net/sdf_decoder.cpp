// The SDF decoder and its point queries (sdf_decoder.hpp).
#include "model/net/sdf_decoder.hpp"

#include "model/scenes/random.hpp"
#include "runtime/error.hpp"
#include "runtime/profiler.hpp"

#include <cmath>

namespace gcray::net {

ops::SdfDesc sdf_desc(const ModelConfig& c, int batch) {
    ops::SdfDesc d;
    d.plane.channels = c.triplane.channels;
    d.plane.resolution = c.triplane.resolution;
    d.plane.bound = c.triplane.bound;
    d.plane.reduce =
        c.sdf.reduce == "concat" ? ops::TriplaneReduce::concat : ops::TriplaneReduce::sum;
    d.plane.batch = batch;
    d.hidden = c.sdf.hidden;
    d.layers = c.sdf.layers;
    d.beta = c.sdf.beta;
    return d;
}

SdfDecoder::SdfDecoder(nn::Store& store, const ModelConfig& config)
    : store_(store), config_(config) {
    const ops::SdfDesc d = desc(1);
    ops::sdf_check_desc(d, "net::SdfDecoder");
    params_ = store.parameter_block("sdf.params", ops::sdf_param_count(d), nn::Group::no_decay);
    const std::vector<ops::SdfLayerOffsets> layout = ops::sdf_param_layout(d);
    for (std::size_t i = 0; i < layout.size(); ++i) {
        const bool last = i + 1 == layout.size();
        const std::string name = last ? "sdf.out" : "sdf.layers." + std::to_string(i);
        const ops::SdfLayerOffsets& l = layout[i];
        store.add_checkpoint_entry({name + ".weight", Shape{l.out, l.in}, params_.index, l.weight,
                                    /*transposed=*/true});
        store.add_checkpoint_entry({name + ".bias", Shape{l.out}, params_.index, l.bias, false});
    }
}

int SdfDecoder::feature_width() const {
    return ops::sdf_feature_width(desc(1));
}

void SdfDecoder::initialize(std::uint64_t seed) {
    const ops::SdfDesc d = desc(1);
    std::vector<float> host(ops::sdf_param_count(d), 0.f);
    scenes::SplitMix64 rng(scenes::derive_seed(seed, 0x5df));
    for (const ops::SdfLayerOffsets& l : ops::sdf_param_layout(d)) {
        const double a = std::sqrt(6.0 / (l.in + l.out));
        for (int k = 0; k < l.in * l.out; ++k)
            host[l.weight + static_cast<std::size_t>(k)] = static_cast<float>(rng.uniform(-a, a));
    }
    store_.set_parameter(params_, host);
}

SdfQuery::SdfQuery(SdfDecoder& decoder, const std::string& name, int max_batch, int max_points,
                   bool with_features)
    : decoder_(decoder), name_(name), max_batch_(max_batch), max_points_(max_points),
      with_features_(with_features) {
    nn::Store& s = decoder.store();
    const std::size_t n = static_cast<std::size_t>(max_batch) * max_points;
    sdf_ = s.activation(name + ".sdf", n);
    if (with_features)
        features_ = s.activation(name + ".features", n * decoder.feature_width());
    const ops::SdfDesc d = decoder.desc(max_batch);
    s.need_workspace(ops::sdf_backward_workspace_elements(s.context().device(), d, max_points));
}

Tensor SdfQuery::sdf(int B, int P) const {
    return decoder_.store().act(sdf_, {B, P});
}

Tensor SdfQuery::features(int B, int P) const {
    if (!with_features_)
        throw InvalidArgument("net::SdfQuery '" + name_ + "' has no features");
    return decoder_.store().act(features_, {B, P, decoder_.feature_width()});
}

Tensor SdfQuery::forward(Context& ctx, const Tensor& points, const Tensor& planes, int B, int P) {
    ProfileScope scope(ctx, name_);
    if (B < 1 || B > max_batch_ || P < 1 || P > max_points_)
        throw InvalidArgument("net::SdfQuery '" + name_ + "': " + std::to_string(B) + " x " +
                              std::to_string(P) + " points exceed the plan");
    const Tensor s = sdf(B, P);
    const Tensor f = with_features_ ? features(B, P) : Tensor();
    ops::sdf_forward(ctx, decoder_.desc(B), s, with_features_ ? &f : nullptr, points, planes,
                     decoder_.params(), P);
    return s;
}

void SdfQuery::backward(Context& ctx, const Tensor* d_points, const Tensor& d_planes,
                        const Tensor& d_sdf, const Tensor* d_features, const Tensor& points,
                        const Tensor& planes, int B, int P) {
    ProfileScope scope(ctx, name_);
    const ops::SdfDesc d = decoder_.desc(B);
    const Tensor ws =
        decoder_.store().workspace(ops::sdf_backward_workspace_elements(ctx.device(), d, P));
    ops::sdf_backward(ctx, d, d_points, &d_planes, decoder_.grads(), ws, d_sdf, d_features, points,
                      planes, decoder_.params(), P);
}

} // namespace gcray::net
