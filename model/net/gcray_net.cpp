// The whole network's training forward and backward (gcray_net.hpp).
#include "model/net/gcray_net.hpp"

#include "runtime/error.hpp"
#include "runtime/ops/elementwise.hpp"
#include "runtime/ops/loss.hpp"
#include "runtime/ops/rays.hpp"
#include "runtime/ops/reduce.hpp"
#include "runtime/ops/rows.hpp"
#include "runtime/profiler.hpp"

namespace gcray::net {

namespace {

std::size_t sz(long long v) {
    return static_cast<std::size_t>(v);
}

} // namespace

GCRayNet::GCRayNet(Context& ctx, const ModelConfig& config, Limits limits)
    : config_(config), limits_(limits), schedule_(diffusion::linear_schedule(config.diffusion)),
      store_(ctx) {
    validate(config_);
    if (limits.batch < 1 || limits.sdf_points < 1 || limits.eik_points < 1)
        throw InvalidArgument("net::GCRayNet: limits must be positive");
    const int B = limits.batch, I = config.image_size;
    encoder_ = std::make_unique<Encoder>(store_, config_, B);
    head_ = std::make_unique<TriplaneHead>(store_, config_, B);
    sdf_ = std::make_unique<SdfDecoder>(store_, config_);
    cf_ = sdf_->feature_width();
    denoiser_ = std::make_unique<Denoiser>(store_, config_, cf_, B);
    const int M = config.max_views * encoder_->tokens_per_view();
    const int Q = limits.sdf_points, E = limits.eik_points;
    q_sdf_ = std::make_unique<SdfQuery>(*sdf_, "loss.sdf", B, Q, false);
    q_eik_ = std::make_unique<SdfQuery>(*sdf_, "loss.eik", B, 6 * E, false);
    q_cond_ = std::make_unique<SdfQuery>(*sdf_, "cond", B, M, true);
    q_surf_ = std::make_unique<SdfQuery>(*sdf_, "loss.surf", B, M, false);

    const std::size_t rows = sz(B) * M;
    images_ = store_.activation("in.images", sz(B) * config.max_views * I * I * 3);
    rays_ = store_.activation("in.rays", rows * 7);
    fg_ = store_.activation("in.fg", rows);
    t_ = store_.activation("in.t", sz(B), DType::i32);
    noise_ = store_.activation("in.noise", rows * 7);
    sdf_points_ = store_.activation("in.sdf_points", sz(B) * Q * 3);
    sdf_values_ = store_.activation("in.sdf_values", sz(B) * Q);
    eik_points_ = store_.activation("in.eik_points", sz(B) * E * 3);

    sqrt_abar_ = store_.constant("schedule.sqrt_abar", schedule_.sqrt_abar());
    sqrt_1m_abar_ =
        store_.constant("schedule.sqrt_one_minus_abar", schedule_.sqrt_one_minus_abar());
    inv_sqrt_abar_ = store_.constant("schedule.inv_sqrt_abar", schedule_.inv_sqrt_abar());
    eps_to_x0_ = store_.constant("schedule.eps_to_x0", schedule_.eps_to_x0());
    loss_weights_ =
        store_.constant("loss.weights", {1.f, config.loss.lambda_sdf, config.loss.lambda_eik,
                                         config.loss.lambda_surf});

    coef_a_ = store_.activation("noising.a", sz(B));
    coef_s_ = store_.activation("noising.s", sz(B));
    coef_inv_ = store_.activation("noising.inv_a", sz(B));
    coef_e2x_ = store_.activation("noising.eps_to_x0", sz(B));
    rays_t_ = store_.activation("rays_t", rows * 7);
    ends_t_ = store_.activation("rays_t.endpoints", rows * 3);
    zeros_sdf_ = store_.activation("cond.zeros_sdf", rows);
    zeros_feat_ = store_.activation("cond.zeros_feat", rows * cf_);
    r0_hat_ = store_.activation("r0_hat", rows * 7);
    ends_0_ = store_.activation("r0_hat.endpoints", rows * 3);
    diff_ = store_.activation("loss.diff.residual", rows * 7);
    sdf_resid_ = store_.activation("loss.sdf.residual", sz(B) * Q);
    eik6_ = store_.activation("loss.eik.points", sz(B) * E * 18);
    losses_ = store_.activation("losses", kLossCount);
    wsum_sdf_ = store_.activation("loss.sdf.weight_sum", 1);
    wsum_surf_ = store_.activation("loss.surf.weight_sum", 1);

    d_features_ = store_.activation("grad.features", rows * config.encoder.width);
    d_planes_ =
        store_.activation("grad.planes", sz(B) * 3 * config.triplane.resolution *
                                             config.triplane.resolution * config.triplane.channels);
    d_out_ = store_.activation("grad.denoiser_out", rows * 7);
    d_r0_ = store_.activation("grad.r0_hat", rows * 7);
    d_ends_ = store_.activation("grad.r0_hat.endpoints", rows * 3);
    d_surf_ = store_.activation("grad.surf_sdf", rows);
    d_cond_sdf_ = store_.activation("grad.cond_sdf", rows);
    d_cond_feat_ = store_.activation("grad.cond_feat", rows * cf_);
    d_sdf_ = store_.activation("grad.sdf", sz(B) * Q);
    d_eik6_ = store_.activation("grad.eik6", sz(B) * E * 6);

    optimizer_ = std::make_unique<nn::AdamW>(store_);
    const DeviceInfo& dev = ctx.device();
    store_.need_workspace(ops::reduce_workspace(dev));
    store_.need_workspace(ops::masked_abs_mean_workspace_elements(dev));
    store_.need_workspace(ops::eikonal_loss_workspace_elements(dev));
    store_.allocate();
    ops::fill(ctx, store_.act(zeros_sdf_, {static_cast<std::int64_t>(rows)}), 0.f);
    ops::fill(ctx, store_.act(zeros_feat_, {static_cast<std::int64_t>(rows * cf_)}), 0.f);
}

void GCRayNet::initialize(std::uint64_t seed) {
    store_.initialize(seed);
    sdf_->initialize(seed);
}

void GCRayNet::check(const BatchSize& s) const {
    if (s.B < 1 || s.B > limits_.batch || s.N < 1 || s.N > config_.max_views || s.Q < 1 ||
        s.Q > limits_.sdf_points || s.E < 1 || s.E > limits_.eik_points)
        throw InvalidArgument(
            "net::GCRayNet: batch of " + std::to_string(s.B) + " x " + std::to_string(s.N) +
            " views, " + std::to_string(s.Q) + " SDF and " + std::to_string(s.E) +
            " eikonal points exceeds the plan (" + std::to_string(limits_.batch) + " x " +
            std::to_string(config_.max_views) + ", " + std::to_string(limits_.sdf_points) + ", " +
            std::to_string(limits_.eik_points) + ")");
}

BatchTensors GCRayNet::inputs(const BatchSize& s) const {
    check(s);
    const int I = config_.image_size, M = s.N * tokens_per_view(), rows = s.B * M;
    BatchTensors b;
    b.images = store_.act(images_, {s.B * s.N, I, I, 3}).named("images");
    b.rays = store_.act(rays_, {rows, 7}).named("rays");
    b.fg = store_.act(fg_, {rows}).named("fg");
    b.t = store_.act(t_, {s.B}).named("t");
    b.noise = store_.act(noise_, {rows, 7}).named("noise");
    b.sdf_points = store_.act(sdf_points_, {s.B, s.Q, 3}).named("sdf_points");
    b.sdf_values = store_.act(sdf_values_, {s.B, s.Q}).named("sdf_values");
    b.eik_points = store_.act(eik_points_, {s.B, s.E, 3}).named("eik_points");
    return b;
}

Tensor GCRayNet::losses() const {
    return store_.act(losses_, {kLossCount});
}

Tensor GCRayNet::image_features(const BatchSize& s) const {
    const int M = s.N * tokens_per_view();
    return encoder_->output(s.B * M).reshaped({s.B, M, config_.encoder.width});
}

Tensor GCRayNet::planes(const BatchSize& s) const {
    return head_->planes(s.B);
}

Tensor GCRayNet::cond_sdf(const BatchSize& s) const {
    const int M = s.N * tokens_per_view();
    return config_.denoiser.sdf_condition ? q_cond_->sdf(s.B, M) : store_.act(zeros_sdf_, {s.B, M});
}

Tensor GCRayNet::cond_feat(const BatchSize& s) const {
    const int M = s.N * tokens_per_view();
    return config_.denoiser.sdf_condition ? q_cond_->features(s.B, M)
                                          : store_.act(zeros_feat_, {s.B, M, cf_});
}

Tensor GCRayNet::output(const BatchSize& s) const {
    const int M = s.N * tokens_per_view();
    return denoiser_->output(s.B * M).reshaped({s.B, M, 7});
}

Tensor GCRayNet::r0_hat(const BatchSize& s) const {
    const int M = s.N * tokens_per_view();
    return config_.denoiser.prediction == "x0" ? output(s) : store_.act(r0_hat_, {s.B, M, 7});
}

void GCRayNet::encode(Context& ctx, const BatchSize& s) {
    ProfileScope scope(ctx, "encode");
    check(s);
    const Tensor F = encoder_->forward(ctx, inputs(s).images, s.B, s.N);
    head_->forward(ctx, F, s.B, s.N * tokens_per_view());
}

Tensor GCRayNet::rays_t(const BatchSize& s) const {
    return store_.act(rays_t_, {s.B * s.N * tokens_per_view(), 7});
}

Tensor GCRayNet::denoise(Context& ctx, const BatchSize& s) {
    ProfileScope scope(ctx, "denoise");
    check(s);
    const BatchTensors in = inputs(s);
    const int B = s.B, M = s.N * tokens_per_view(), rows = B * M, T = schedule_.steps;
    const Tensor P = planes(s), R = rays_t(s);
    // The SDF conditioning at the noisy rays' endpoints.
    DenoiserInputs din{R, image_features(s).reshaped({rows, config_.encoder.width}),
                       store_.act(zeros_sdf_, {rows, 1}), store_.act(zeros_feat_, {rows, cf_}),
                       in.t};
    if (config_.denoiser.sdf_condition) {
        const Tensor ends = store_.act(ends_t_, {B, M, 3});
        ops::ray_endpoints(ctx, ends, R, rows);
        q_cond_->forward(ctx, ends, P, B, M);
        din.cond_sdf = q_cond_->sdf(B, M).reshaped({rows, 1});
        din.cond_feat = q_cond_->features(B, M).reshaped({rows, cf_});
    }
    const Tensor out = denoiser_->forward(ctx, din, B, s.N);
    if (config_.denoiser.prediction != "eps")
        return out;
    // R̂_0 = (R_t - sqrt(1 - abar) eps-hat) / sqrt(abar), per scene.
    const Tensor ia = store_.act(coef_inv_, {B}), e2x = store_.act(coef_e2x_, {B});
    ops::gather_rows(ctx, ia, in.t, store_.act(inv_sqrt_abar_, {T}), B, T, 1);
    ops::gather_rows(ctx, e2x, in.t, store_.act(eps_to_x0_, {T}), B, T, 1);
    const Tensor r0 = store_.act(r0_hat_, {rows, 7});
    ops::axpby_rows(ctx, r0, ia, R, e2x, out, B, M * 7);
    return r0;
}

void GCRayNet::forward(Context& ctx, const BatchSize& s) {
    ProfileScope scope(ctx, "forward");
    check(s);
    const BatchTensors in = inputs(s);
    const int B = s.B, M = s.N * tokens_per_view(), rows = B * M, T = schedule_.steps;
    const Tensor L = losses();

    encode(ctx, s);
    const Tensor P = planes(s);

    // L_sdf = mean |F(x) - s(x)|.
    const Tensor sdf = q_sdf_->forward(ctx, in.sdf_points, P, B, s.Q);
    const Tensor resid = store_.act(sdf_resid_, {B, s.Q});
    ops::axpby(ctx, resid, 1.f, sdf, -1.f, in.sdf_values);
    ops::masked_abs_mean(ctx, L.slice(kLossSdf, {1}), store_.act(wsum_sdf_, {1}),
                         store_.workspace(ops::masked_abs_mean_workspace_elements(ctx.device())),
                         resid, Tensor(), static_cast<long>(B) * s.Q);

    // L_eik = mean (|g| - 1)^2, g by central differences of F at 6 points around each sample.
    const Tensor p6 = store_.act(eik6_, {B, 6 * s.E, 3});
    ops::eikonal_points(ctx, p6, in.eik_points, config_.loss.eik_step, static_cast<long>(B) * s.E);
    const Tensor f6 = q_eik_->forward(ctx, p6, P, B, 6 * s.E);
    ops::eikonal_loss(ctx, L.slice(kLossEik, {1}),
                      store_.workspace(ops::eikonal_loss_workspace_elements(ctx.device())), f6,
                      config_.loss.eik_step, static_cast<long>(B) * s.E);

    // Forward noising R_t = sqrt(abar_t) R_0 + sqrt(1 - abar_t) eps, per scene.
    const Tensor a = store_.act(coef_a_, {B}), sd = store_.act(coef_s_, {B});
    ops::gather_rows(ctx, a, in.t, store_.act(sqrt_abar_, {T}), B, T, 1);
    ops::gather_rows(ctx, sd, in.t, store_.act(sqrt_1m_abar_, {T}), B, T, 1);
    ops::axpby_rows(ctx, rays_t(s), a, in.rays, sd, in.noise, B, M * 7);

    const Tensor r0 = denoise(ctx, s);
    const Tensor out = denoiser_->output(rows);

    // L_diff.
    const bool eps = config_.denoiser.prediction == "eps";
    const Tensor diff = store_.act(diff_, {rows, 7});
    ops::axpby(ctx, diff, 1.f, out, -1.f, eps ? in.noise : in.rays);
    ops::sum_squares(ctx, L.slice(kLossDiff, {1}),
                     store_.workspace(ops::reduce_workspace(ctx.device())), diff, -1,
                     1.f / static_cast<float>(rows * 7));

    // L_surf = mean over foreground rays of |F(e(R̂_0))|.
    const Tensor ends0 = store_.act(ends_0_, {B, M, 3});
    ops::ray_endpoints(ctx, ends0, r0, rows);
    const Tensor fs = q_surf_->forward(ctx, ends0, P, B, M);
    ops::masked_abs_mean(ctx, L.slice(kLossSurf, {1}), store_.act(wsum_surf_, {1}),
                         store_.workspace(ops::masked_abs_mean_workspace_elements(ctx.device())),
                         fs, in.fg, rows);

    // L = L_diff + lambda_sdf L_sdf + lambda_eik L_eik + lambda_surf L_surf.
    const Tensor total = L.slice(kLossTotal, {1});
    const LossConfig& lc = config_.loss;
    ops::axpby(ctx, total, 1.f, L.slice(kLossDiff, {1}), lc.lambda_sdf, L.slice(kLossSdf, {1}));
    ops::axpby(ctx, total, 1.f, total, lc.lambda_eik, L.slice(kLossEik, {1}));
    ops::axpby(ctx, total, 1.f, total, lc.lambda_surf, L.slice(kLossSurf, {1}));
}

void GCRayNet::backward(Context& ctx, const BatchSize& s) {
    ProfileScope scope(ctx, "backward");
    check(s);
    const BatchTensors in = inputs(s);
    const int B = s.B, M = s.N * tokens_per_view(), rows = B * M, We = config_.encoder.width;
    const Tensor weights = store_.act(loss_weights_, {4});
    const Tensor F = image_features(s);
    const Tensor P = planes(s);
    const Tensor d_F = store_.act(d_features_, {rows, We});
    const Tensor d_P =
        store_.act(d_planes_, {B, 3, config_.triplane.resolution, config_.triplane.resolution,
                               config_.triplane.channels});
    ops::fill(ctx, d_F, 0.f);
    ops::fill(ctx, d_P, 0.f);
    const bool eps = config_.denoiser.prediction == "eps";
    const Tensor out = denoiser_->output(rows);
    const Tensor r0 = eps ? store_.act(r0_hat_, {rows, 7}) : out;

    // L_surf: through F at e(R̂_0) into the planes, the decoder and R̂_0.
    const Tensor d_fs = store_.act(d_surf_, {B, M});
    ops::masked_abs_mean_backward(ctx, d_fs, weights.slice(3, {1}), q_surf_->sdf(B, M), in.fg,
                                  store_.act(wsum_surf_, {1}), rows);
    const Tensor ends0 = store_.act(ends_0_, {B, M, 3});
    const Tensor d_ends0 = store_.act(d_ends_, {B, M, 3});
    q_surf_->backward(ctx, &d_ends0, d_P, d_fs, nullptr, ends0, P, B, M);
    const Tensor d_r0 = store_.act(d_r0_, {rows, 7});
    ops::ray_endpoints_backward(ctx, d_r0, d_ends0, r0, rows);

    // L_diff: d out = 2 (out - target) / n, plus what R̂_0 passes back.
    const Tensor d_out = store_.act(d_out_, {rows, 7});
    ops::scale(ctx, d_out, store_.act(diff_, {rows, 7}), 2.f / static_cast<float>(rows * 7));
    if (eps) // R̂_0 = R_t / sqrt(abar) - sqrt(1 - abar) / sqrt(abar) eps-hat
        ops::scale_rows(ctx, d_r0, d_r0, store_.act(coef_e2x_, {B}), B, M * 7);
    ops::axpby(ctx, d_out, 1.f, d_out, 1.f, d_r0);

    // The denoiser, and through its conditioning into F (unless detached).
    const bool cond_grad = config_.denoiser.sdf_condition && !config_.denoiser.detach_condition;
    DenoiserInputs din{store_.act(rays_t_, {rows, 7}), F.reshaped({rows, We}),
                       cond_sdf(s).reshaped({rows, 1}), cond_feat(s).reshaped({rows, cf_}), in.t};
    DenoiserGradients dg{d_F, Tensor(), Tensor()};
    if (cond_grad) {
        dg.cond_sdf = store_.act(d_cond_sdf_, {rows, 1});
        dg.cond_feat = store_.act(d_cond_feat_, {rows, cf_});
    }
    denoiser_->backward(ctx, dg, d_out, din, B, s.N);
    if (cond_grad) {
        const Tensor d_cf = dg.cond_feat.reshaped({B, M, cf_});
        q_cond_->backward(ctx, nullptr, d_P, dg.cond_sdf.reshaped({B, M}), &d_cf,
                          store_.act(ends_t_, {B, M, 3}), P, B, M);
    }

    // L_eik and L_sdf into the planes and the decoder.
    const Tensor d_f6 = store_.act(d_eik6_, {B, 6 * s.E});
    ops::eikonal_loss_backward(ctx, d_f6, weights.slice(2, {1}), q_eik_->sdf(B, 6 * s.E),
                               config_.loss.eik_step, static_cast<long>(B) * s.E);
    q_eik_->backward(ctx, nullptr, d_P, d_f6, nullptr, store_.act(eik6_, {B, 6 * s.E, 3}), P, B,
                     6 * s.E);
    const Tensor d_sdf = store_.act(d_sdf_, {B, s.Q});
    ops::masked_abs_mean_backward(ctx, d_sdf, weights.slice(1, {1}),
                                  store_.act(sdf_resid_, {B, s.Q}), Tensor(),
                                  store_.act(wsum_sdf_, {1}), static_cast<long>(B) * s.Q);
    q_sdf_->backward(ctx, nullptr, d_P, d_sdf, nullptr, in.sdf_points, P, B, s.Q);

    // The triplane head and the encoder.
    head_->backward(ctx, d_F.reshaped({B, M, We}), d_P, F, B, M);
    encoder_->backward(ctx, d_F, B, s.N);
}

void GCRayNet::train_step(Context& ctx, const BatchSize& s, const nn::AdamWSettings& settings,
                          int step) {
    ops::fill(ctx, store_.grads_flat(), 0.f);
    forward(ctx, s);
    backward(ctx, s);
    optimizer_->step(ctx, settings, step);
}

double GCRayNet::forward_flops(const BatchSize& s) const {
    const int M = s.N * tokens_per_view();
    // The SDF decoder's multiply-adds at every point it is evaluated at: the L_sdf samples, the
    // 6 L_eik stencil points per sample, the conditioning endpoints and the L_surf endpoints.
    const double H = config_.sdf.hidden;
    const double per_point = 2.0 * (cf_ * H + (config_.sdf.layers - 1) * H * H + H);
    const double points = s.Q + 6.0 * s.E + (config_.denoiser.sdf_condition ? M : 0) + M;
    return encoder_->forward_flops(s.B, s.N) + head_->forward_flops(s.B, M) +
           denoiser_->forward_flops(s.B, s.N) + s.B * points * per_point;
}

} // namespace gcray::net
