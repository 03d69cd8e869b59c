// Non-blocking transfers and the step pattern: a sequence of launches standing in for a training
// step over a planned arena (GEMM with bias+GELU, layernorm, its backward, a reduction to a loss)
// runs with no device allocation, one host wait and exactly the transfers it asked for; its loss
// matches a double-precision host computation, so the single wait really covered the launches.
#include "runtime/arena.hpp"
#include "runtime/ops/elementwise.hpp"
#include "runtime/ops/gemm.hpp"
#include "runtime/ops/layernorm.hpp"
#include "runtime/ops/reduce.hpp"
#include "runtime/step_io.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

using namespace gcray;

TEST(AsyncTransfers, WriteThenReadAtOffsetsWithEvents) {
    Context& ctx = test::context();
    Tensor t = ctx.tensor({40});
    const std::vector<float> a = test::random_floats(13, 7);
    std::vector<float> back(13, 0.f);
    const RuntimeCounters before = ctx.counters();
    cl::Event w = ctx.write_async(t.slice(9, {13}), a.data(), a.size() * sizeof(float));
    cl::Event r = ctx.read_async(t.slice(9, {13}), back.data(), back.size() * sizeof(float));
    const RuntimeCounters queued = ctx.counters() - before;
    EXPECT_EQ(queued.blocking_calls, 0u);
    EXPECT_EQ(queued.transfers, 2u);
    ctx.wait(r);
    EXPECT_EQ(back, a);
    EXPECT_EQ((ctx.counters() - before).blocking_calls, 1u);
    cl_int status = CL_QUEUED;
    ASSERT_EQ(w.getInfo(CL_EVENT_COMMAND_EXECUTION_STATUS, &status), CL_SUCCESS);
    EXPECT_EQ(status, CL_COMPLETE);
    // Zero bytes: an event that completes, no transfer counted.
    Tensor empty = ctx.tensor({0});
    cl::Event z = ctx.write_async(empty, nullptr, 0);
    ctx.wait(z);
    EXPECT_THROW(ctx.write_async(t, a.data(), 8), InvalidArgument);
}

namespace {

// The stand-in step: h = gelu(x W + b); y = layernorm(h); loss = sum(y^2) / n; dy = 2y/n through
// the layernorm backward; plus gradient zeroing in one fill.
struct StandInStep {
    static constexpr int M = 37, K = 29, N = 45;
    Context& ctx;
    Arena act, params, grads;
    StepIO io;

    static ArenaLayout activations(Context& c) {
        ArenaLayout l;
        l.add("x", {M, K});
        l.add("pre", {M, N});
        l.add("h", {M, N});
        l.add("y", {M, N});
        l.add("mean", {M});
        l.add("rstd", {M});
        l.add("dy", {M, N});
        l.add("dh", {M, N});
        l.add("loss", {1});
        l.add("ln_ws",
              {static_cast<std::int64_t>(ops::layernorm_backward_workspace(c.device(), M, N))});
        l.add("red_ws", {static_cast<std::int64_t>(ops::reduce_workspace(c.device()))});
        return l;
    }
    static ArenaLayout parameters() {
        ArenaLayout l;
        l.add("w", {K, N});
        l.add("b", {N});
        l.add("gamma", {N});
        l.add("beta", {N});
        return l;
    }

    explicit StandInStep(Context& c)
        : ctx(c), act(c, activations(c), "act"), params(c, parameters(), "param"),
          grads(c, parameters(), "grad"), io(c) {
        ctx.write(params.get("w"), test::random_floats(K * N, 1, -0.3f, 0.3f));
        ctx.write(params.get("b"), test::random_floats(N, 2));
        ctx.write(params.get("gamma"), test::random_floats(N, 3, 0.5f, 1.5f));
        ctx.write(params.get("beta"), test::random_floats(N, 4));
    }

    // One step; returns the loss read back after the step's single wait.
    float run(const std::vector<float>& x) {
        io.reset();
        io.upload(act.get("x"), x);
        ops::fill(ctx, grads.flat(), 0.f);
        ops::GemmDesc d;
        d.M = M;
        d.N = N;
        d.K = K;
        d.epilogue = ops::GemmEpilogue::bias_gelu;
        const Tensor& b = params.get("b");
        const Tensor& pre = act.get("pre");
        ops::gemm(ctx, d, act.get("h"), &pre, nullptr, act.get("x"), params.get("w"), &b);
        ops::layernorm_forward(ctx, act.get("y"), act.get("mean"), act.get("rstd"), act.get("h"),
                               params.get("gamma"), params.get("beta"), M, N);
        ops::sum_squares(ctx, act.get("loss"), act.get("red_ws"), act.get("y"), -1, 1.f / (M * N));
        ops::scale(ctx, act.get("dy"), act.get("y"), 2.f / (M * N));
        ops::layernorm_backward(ctx, act.get("dh"), grads.get("gamma"), grads.get("beta"),
                                act.get("ln_ws"), act.get("dy"), act.get("h"), act.get("mean"),
                                act.get("rstd"), params.get("gamma"), M, N);
        const std::size_t loss = io.download(act.get("loss"));
        io.wait();
        return io.result(loss)[0];
    }
};

double host_loss(Context& ctx, const StandInStep& s, const std::vector<float>& x) {
    using S = StandInStep;
    const std::vector<float> w = ctx.read<float>(s.params.get("w"));
    const std::vector<float> b = ctx.read<float>(s.params.get("b"));
    const std::vector<float> g = ctx.read<float>(s.params.get("gamma"));
    const std::vector<float> be = ctx.read<float>(s.params.get("beta"));
    double loss = 0;
    for (int m = 0; m < S::M; ++m) {
        std::vector<double> h(S::N);
        for (int n = 0; n < S::N; ++n) {
            double z = b[n];
            for (int k = 0; k < S::K; ++k)
                z += static_cast<double>(x[m * S::K + k]) * w[k * S::N + n];
            h[n] = 0.5 * z * (1 + std::tanh(std::sqrt(2 / M_PI) * (z + 0.044715 * z * z * z)));
        }
        double mean = 0, var = 0;
        for (double v : h)
            mean += v / S::N;
        for (double v : h)
            var += (v - mean) * (v - mean) / S::N;
        for (int n = 0; n < S::N; ++n) {
            const double y = (h[n] - mean) / std::sqrt(var + 1e-5) * g[n] + be[n];
            loss += y * y / (S::M * S::N);
        }
    }
    return loss;
}

} // namespace

TEST(StepIO, AStepAllocatesNothingAndWaitsOnce) {
    Context& ctx = test::context();
    StandInStep step(ctx);
    const std::vector<float> x0 = test::random_floats(StandInStep::M * StandInStep::K, 10);
    step.run(x0); // warm-up: kernels built, GEMM panels sized
    for (int i = 0; i < 3; ++i) {
        const std::vector<float> x = test::random_floats(StandInStep::M * StandInStep::K, 11 + i);
        const RuntimeCounters before = ctx.counters();
        const float loss = step.run(x);
        const RuntimeCounters d = ctx.counters() - before;
        EXPECT_EQ(d.allocations, 0u) << "step " << i;
        EXPECT_EQ(d.blocking_calls, 1u) << "step " << i;
        EXPECT_EQ(d.transfers, 2u) << "step " << i; // the input up, the loss down
        EXPECT_GE(d.launches, 6u) << "step " << i;
        const double ref = host_loss(ctx, step, x);
        EXPECT_NEAR(loss, ref, 1e-4 * std::fabs(ref) + 1e-6) << "step " << i;
    }
}

TEST(StepIO, ResultsNeedTheWaitAndHandlesBelongToTheirStep) {
    Context& ctx = test::context();
    Tensor t = test::upload(ctx, {1.f, 2.f, 3.f});
    StepIO io(ctx);
    const std::size_t h = io.download(t);
    EXPECT_THROW(io.result(h), InvalidArgument);
    io.wait();
    EXPECT_EQ(io.result(h), (std::vector<float>{1.f, 2.f, 3.f}));
    io.reset();
    EXPECT_THROW(io.result(h), InvalidArgument);
    // The caller's buffer may change right after upload(): the object sent its own copy.
    std::vector<float> src{7.f, 8.f, 9.f};
    io.upload(t, src);
    src.assign(3, -1.f);
    const std::size_t h2 = io.download(t);
    io.wait();
    EXPECT_EQ(io.result(h2), (std::vector<float>{7.f, 8.f, 9.f}));
}
