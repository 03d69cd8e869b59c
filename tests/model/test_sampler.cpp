// The diffusion schedule and the samplers (model/diffusion): the schedule's values against the
// formulas, the timestep sequences, DDPM's posterior, and sampled rays that are valid ray bundles,
// reproducible from the seed, with an RNG whose state can be saved.
#include "model/diffusion/sampler.hpp"
#include "model/diffusion/schedule.hpp"
#include "model/net/batch.hpp"
#include "tests/model/tiny_config.hpp"
#include "tests/model/tiny_net.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace gcray::test {
namespace {

TEST(Diffusion, LinearScheduleMatchesTheFormulas) {
    const diffusion::Schedule s = diffusion::linear_schedule(net::DiffusionConfig{});
    ASSERT_EQ(s.steps, 100);
    // The config holds f32 values; the schedule widens them to double.
    EXPECT_EQ(s.beta[0], static_cast<double>(1e-4f));
    EXPECT_EQ(s.beta[99], static_cast<double>(0.2f));
    double prod = 1;
    for (int t = 0; t < 100; ++t) {
        prod *= 1 - s.beta[static_cast<std::size_t>(t)];
        EXPECT_NEAR(s.abar[static_cast<std::size_t>(t)], prod, 1e-15);
    }
    // The posterior of q(x_{t-1} | x_t, x_0) is a weighted mean: for x_0 = x_t = 1 and abar
    // close to 1 it is ~1; c0 at t = 0 is 1 (R_{-1} = R̂_0).
    EXPECT_NEAR(s.posterior_c0(0), 1.0, 1e-12);
    EXPECT_NEAR(s.posterior_ct(0), 0.0, 1e-12);
    EXPECT_NEAR(s.posterior_var(0), 0.0, 1e-15);
    const int t = 50;
    const double var = s.posterior_var(t);
    EXPECT_GT(var, 0);
    EXPECT_LT(var, s.beta[t]);
    EXPECT_NEAR(s.sqrt_abar()[t] * s.sqrt_abar()[t] +
                    s.sqrt_one_minus_abar()[t] * s.sqrt_one_minus_abar()[t],
                1.0, 1e-6);
    EXPECT_NEAR(s.eps_to_x0()[t] * s.sqrt_abar()[t], -s.sqrt_one_minus_abar()[t], 1e-6);
    EXPECT_THROW(diffusion::linear_schedule(net::DiffusionConfig{1, 1e-4f, 0.2f}), InvalidArgument);
}

TEST(Diffusion, TimestepSequences) {
    diffusion::SamplerOptions ddpm;
    const std::vector<int> all = diffusion::sampler_timesteps(100, ddpm);
    ASSERT_EQ(all.size(), 100u);
    EXPECT_EQ(all.front(), 99);
    EXPECT_EQ(all.back(), 0);
    diffusion::SamplerOptions ddim{diffusion::SamplerKind::ddim, 10, 0};
    const std::vector<int> ten = diffusion::sampler_timesteps(100, ddim);
    ASSERT_EQ(ten.size(), 10u);
    EXPECT_EQ(ten.front(), 99);
    EXPECT_EQ(ten.back(), 0);
    for (std::size_t i = 1; i < ten.size(); ++i)
        EXPECT_LT(ten[i], ten[i - 1]);
    // From start_t (diagnostics): DDIM's steps are spread from there, one step is taken at it,
    // DDPM takes every step below it.
    const std::vector<int> five = diffusion::sampler_timesteps(100, {ddim.kind, 5, 0, 50});
    EXPECT_EQ(five, (std::vector<int>{50, 38, 25, 13, 0}));
    EXPECT_EQ(diffusion::sampler_timesteps(100, {ddim.kind, 1, 0, 37}), std::vector<int>{37});
    // One step from noise: the network's R̂_0 at T-1, from the images alone.
    EXPECT_EQ(diffusion::sampler_timesteps(100, {ddim.kind, 1, 0}), std::vector<int>{99});
    const std::vector<int> below = diffusion::sampler_timesteps(100, {ddpm.kind, 0, 0, 30});
    ASSERT_EQ(below.size(), 31u);
    EXPECT_EQ(below.front(), 30);
    EXPECT_EQ(below.back(), 0);
    // start_t = T - 1 is the default sequence.
    EXPECT_EQ(diffusion::sampler_timesteps(100, {ddim.kind, 10, 0, 99}), ten);
    EXPECT_THROW(diffusion::sampler_timesteps(100, {ddim.kind, 10, 0, 100}), InvalidArgument);
}

TEST(Diffusion, NormalRngStateRoundTrips) {
    diffusion::NormalRng a(42);
    for (int i = 0; i < 5; ++i)
        a.next();
    const std::uint64_t state = a.state();
    std::vector<float> first(100), again(100);
    a.fill(first);
    diffusion::NormalRng b(7);
    b.set_state(state);
    b.fill(again);
    EXPECT_TRUE(bit_identical(first, again));
    double mean = 0, var = 0;
    std::vector<float> many(20000);
    diffusion::NormalRng(1).fill(many);
    for (float x : many)
        mean += x;
    mean /= static_cast<double>(many.size());
    for (float x : many)
        var += (x - mean) * (x - mean);
    var /= static_cast<double>(many.size());
    EXPECT_NEAR(mean, 0, 0.03);
    EXPECT_NEAR(var, 1, 0.05);
}

TEST(Diffusion, SampledRaysAreValidAndReproducible) {
    Context& ctx = context();
    const net::ModelConfig c = tiny_config();
    net::GCRayNet net(ctx, c, net::Limits{2, 1, 1});
    net.initialize(3);
    perturb_parameters(ctx, net, 4); // non-zero output layers, so the sampler's updates matter
    const net::BatchSize s{2, 3, 1, 1};
    net::upload_batch(ctx, net.inputs(s), net::synthetic_batch(c, s, 5));
    for (diffusion::SamplerKind kind :
         {diffusion::SamplerKind::ddpm, diffusion::SamplerKind::ddim}) {
        const diffusion::SamplerOptions o{kind, 7, 11};
        const std::vector<float> a = diffusion::sample_rays(ctx, net, s, o);
        const std::vector<float> b = diffusion::sample_rays(ctx, net, s, o);
        ASSERT_EQ(a.size(), static_cast<std::size_t>(2 * 3 * 4 * 7));
        EXPECT_TRUE(bit_identical(a, b));
        for (std::size_t r = 0; r < a.size() / 7; ++r) {
            const float* x = a.data() + 7 * r;
            const double n = std::sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
            EXPECT_NEAR(n, 1.0, 1e-5) << r;
            EXPECT_NEAR(x[0] * x[3] + x[1] * x[4] + x[2] * x[5], 0.0, 1e-4) << r;
        }
        diffusion::SamplerOptions other = o;
        other.seed = 12;
        EXPECT_FALSE(bit_identical(a, diffusion::sample_rays(ctx, net, s, other)));
        // Starting at T - 1 from the seed's own noise is the default sampler, bit for bit (DDPM's
        // ancestral noise after it comes from the same generator state).
        std::vector<float> r_T(a.size());
        diffusion::NormalRng(o.seed).fill(r_T);
        diffusion::SamplerOptions given = o;
        given.start_t = net.schedule().steps - 1;
        given.start_rays = &r_T;
        EXPECT_TRUE(bit_identical(a, diffusion::sample_rays(ctx, net, s, given)));
        // From other rays the result differs; without rays of the right size it is refused.
        std::vector<float> other_start(a.size(), 0.25f);
        given.start_rays = &other_start;
        EXPECT_FALSE(bit_identical(a, diffusion::sample_rays(ctx, net, s, given)));
        std::vector<float> short_start(a.size() - 7, 0.25f);
        given.start_rays = &short_start;
        EXPECT_THROW(diffusion::sample_rays(ctx, net, s, given), InvalidArgument);
        given.start_rays = nullptr;
        EXPECT_THROW(diffusion::sample_rays(ctx, net, s, given), InvalidArgument);
    }
}

} // namespace
} // namespace gcray::test
