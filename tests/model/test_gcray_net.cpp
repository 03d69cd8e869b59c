// The whole network on the tiny config: finite differences of the total loss for a sample of every
// checkpoint tensor, the switches (x0/eps, SDF conditioning, detach), and a training step that
// allocates nothing and synchronises only to read the losses.
#include "model/net/batch.hpp"
#include "model/net/gcray_net.hpp"
#include "runtime/ops/elementwise.hpp"
#include "runtime/step_io.hpp"
#include "tests/model/tiny_config.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace gcray::test {
namespace {

using net::BatchSize;
using net::GCRayNet;
using net::ModelConfig;

// configs/tiny.toml with a larger eikonal step (f32 central differences of F at h = 0.01 are
// noisy against finite differences of the loss) and a stronger L_surf, so every term is felt.
ModelConfig tiny() {
    ModelConfig c = tiny_config();
    c.loss.eik_step = 0.05f;
    c.loss.lambda_surf = 0.5f;
    return c;
}

// Random parameters everywhere (adaLN and the output layer included, which start at zero), small
// enough that the network stays in its smooth range.
void randomize(Context& ctx, GCRayNet& net, std::uint32_t seed) {
    net.initialize(seed);
    const Tensor& p = net.store().params_flat();
    std::vector<float> v = ctx.read<float>(p);
    const std::vector<float> r = random_floats(v.size(), seed + 1, -0.15f, 0.15f);
    for (std::size_t i = 0; i < v.size(); ++i)
        v[i] += r[i];
    ctx.write(p, v);
}

float total_loss(Context& ctx, GCRayNet& net, const BatchSize& s) {
    net.forward(ctx, s);
    return ctx.read<float>(net.losses())[net::kLossTotal];
}

// Central differences of the total loss against the backward, for a few elements of every
// checkpoint tensor.
void check_gradients(const ModelConfig& c, std::uint32_t seed) {
    Context& ctx = context();
    GCRayNet net(ctx, c, net::Limits{2, 7, 5});
    randomize(ctx, net, seed);
    const BatchSize s{2, 2, 7, 5};
    net::upload_batch(ctx, net.inputs(s), net::synthetic_batch(c, s, seed + 2));
    ops::fill(ctx, net.store().grads_flat(), 0.f);
    net.forward(ctx, s);
    net.backward(ctx, s);
    const std::vector<float> grads = ctx.read<float>(net.store().grads_flat());
    const std::vector<float> loss = ctx.read<float>(net.losses());
    for (int i = 0; i < net::kLossCount; ++i)
        EXPECT_TRUE(std::isfinite(loss[i])) << i;
    std::printf("losses: diff %.5f sdf %.5f eik %.5f surf %.5f total %.5f\n", loss[0], loss[1],
                loss[2], loss[3], loss[4]);

    const nn::Store& st = net.store();
    const std::size_t base = st.params_flat().offset();
    const double h = 3e-3;
    int checked = 0;
    double worst = 0;
    for (const nn::CheckpointEntry& e : st.checkpoint_entries()) {
        const Tensor slot = st.param(nn::Store::Slot{e.slot});
        const std::size_t n = shape_numel(e.shape);
        const std::size_t picks[3] = {0, n / 2, n - 1};
        double scale = 0;
        for (std::size_t k = 0; k < n; ++k)
            scale = std::max(
                scale, std::abs(static_cast<double>(grads[slot.offset() - base + e.offset + k])));
        for (std::size_t k : picks) {
            const std::size_t elem = slot.offset() + e.offset + k;
            const Tensor one = st.params_flat().slice(elem - base, {1});
            const float v = ctx.read<float>(one)[0];
            const double an = grads[elem - base];
            // The L1 terms and the lookup's texel borders are kinks: a step that crosses one
            // misleads the difference quotient, so a mismatch is retried with 4x and 16x smaller
            // steps.
            double err = 0, tol = 0, fd = 0;
            for (double step_size : {h, h / 4, h / 16}) {
                ctx.write(one, std::vector<float>{v + static_cast<float>(step_size)});
                const double up = total_loss(ctx, net, s);
                ctx.write(one, std::vector<float>{v - static_cast<float>(step_size)});
                const double down = total_loss(ctx, net, s);
                ctx.write(one, std::vector<float>{v});
                const double step = static_cast<double>(v + static_cast<float>(step_size)) -
                                    static_cast<double>(v - static_cast<float>(step_size));
                fd = (up - down) / step;
                err = std::abs(an - fd);
                // f32 rounding of the two losses, divided by the step, bounds what FD resolves.
                const double noise = 8 * 6e-8 * std::max(std::abs(up), std::abs(down)) / step;
                tol = 2e-2 * std::max(scale, 1e-3) + 3e-2 * std::abs(fd) + noise;
                if (err <= tol)
                    break;
            }
            worst = std::max(worst, err / std::max(scale, 1e-3));
            EXPECT_LE(err, tol) << e.name << "[" << k << "]: backward " << an
                                << ", finite differences " << fd << " (tensor max |grad| " << scale
                                << ")";
            ++checked;
        }
    }
    std::printf("%d elements of %zu tensors; max |error| / tensor max |grad| = %.2e\n", checked,
                st.checkpoint_entries().size(), worst);
}

TEST(GCRayNet, GradientsMatchFiniteDifferencesX0) {
    check_gradients(tiny(), 11);
}

TEST(GCRayNet, GradientsMatchFiniteDifferencesEpsSumReduce) {
    ModelConfig c = tiny();
    c.denoiser.prediction = "eps";
    c.sdf.reduce = "sum";
    check_gradients(c, 12);
}

TEST(GCRayNet, GradientsMatchFiniteDifferencesConvStem) {
    ModelConfig c = tiny();
    c.encoder.conv_stem = 5;
    check_gradients(c, 13);
}

TEST(GCRayNet, ConditionSwitches) {
    Context& ctx = context();
    const BatchSize s{2, 3, 7, 5};
    for (int mode = 0; mode < 2; ++mode) {
        ModelConfig c = tiny();
        if (mode == 0)
            c.denoiser.sdf_condition = false;
        else
            c.denoiser.detach_condition = true;
        c.loss.lambda_sdf = c.loss.lambda_eik = c.loss.lambda_surf = 0.f;
        GCRayNet net(ctx, c, net::Limits{2, 7, 5});
        randomize(ctx, net, 21);
        net::upload_batch(ctx, net.inputs(s), net::synthetic_batch(c, s, 22));
        ops::fill(ctx, net.store().grads_flat(), 0.f);
        net.forward(ctx, s);
        net.backward(ctx, s);
        if (mode == 0) { // the denoiser sees zeros
            for (float v : ctx.read<float>(net.cond_sdf(s)))
                ASSERT_EQ(v, 0.f);
            for (float v : ctx.read<float>(net.cond_feat(s)))
                ASSERT_EQ(v, 0.f);
        }
        // With only L_diff and no gradient through the conditioning, F_θ's decoder gets none.
        for (float g : ctx.read<float>(net.sdf().grads()))
            ASSERT_EQ(g, 0.f) << "mode " << mode;
    }
}

TEST(GCRayNet, TrainingStepAllocatesNothingAndSyncsOnce) {
    Context& ctx = context();
    const ModelConfig c = tiny();
    GCRayNet net(ctx, c, net::Limits{2, 7, 5});
    net.initialize(5);
    const BatchSize s{2, 3, 7, 5};
    const net::HostBatch batch = net::synthetic_batch(c, s, 6);
    StepIO io(ctx);
    float first = 0, last = 0;
    for (int step = 1; step <= 4; ++step) {
        const RuntimeCounters before = ctx.counters();
        io.reset();
        net::stage_batch(io, net.inputs(s), batch);
        net.train_step(ctx, s, nn::AdamWSettings{1e-3f}, step);
        const std::size_t h = io.download(net.losses());
        io.wait();
        const RuntimeCounters used = ctx.counters() - before;
        if (step > 1) { // the first step may build kernels and grow nothing else
            EXPECT_EQ(used.allocations, 0u) << "step " << step;
            EXPECT_EQ(used.blocking_calls, 1u) << "step " << step;
        }
        const float total = io.result(h)[net::kLossTotal];
        EXPECT_TRUE(std::isfinite(total));
        if (step == 1)
            first = total;
        last = total;
    }
    EXPECT_LT(last, first); // the same batch four times: the loss goes down
}

TEST(GCRayNet, RejectsBatchesBeyondThePlan) {
    Context& ctx = context();
    GCRayNet net(ctx, tiny(), net::Limits{2, 7, 5});
    EXPECT_THROW(net.inputs(BatchSize{3, 2, 7, 5}), InvalidArgument);
    EXPECT_THROW(net.inputs(BatchSize{2, 4, 7, 5}), InvalidArgument);
    EXPECT_THROW(net.inputs(BatchSize{2, 2, 8, 5}), InvalidArgument);
}

} // namespace
} // namespace gcray::test
