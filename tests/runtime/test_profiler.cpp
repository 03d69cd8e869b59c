// Layer-scoped profiling: nested ProfileScopes name the launches made inside them; per-scope
// totals are inclusive and add up to the whole; the (scope, kernel) table and the Chrome trace
// carry both; scopes cost nothing while profiling is off; the pending-event list stays bounded.
#include "runtime/ops/elementwise.hpp"
#include "runtime/profiler.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

using namespace gcray;

namespace {

// Runs fills and scales in nested scopes: denoiser{block0{attn: 2 fills, mlp: 1 scale}, 1 fill}.
void scoped_work(Context& ctx, const Tensor& t) {
    ProfileScope root(ctx, "denoiser");
    {
        ProfileScope block(ctx, "block0");
        {
            ProfileScope attn(ctx, "attn");
            ops::fill(ctx, t, 1.f);
            ops::fill(ctx, t, 2.f);
        }
        ProfileScope mlp(ctx, "mlp");
        ops::scale(ctx, t, t, 3.f);
    }
    ops::fill(ctx, t, 4.f);
}

} // namespace

TEST(ProfileScopes, NestAndAddUpPerScopeAndPerKernel) {
    Context& ctx = test::context();
    Tensor t = ctx.tensor({2048});
    Profiler& p = ctx.profiler();
    p.clear();
    p.set_enabled(true);
    scoped_work(ctx, t);
    ops::fill(ctx, t, 5.f); // outside any scope
    ctx.finish();
    p.collect();
    p.set_enabled(false);

    ASSERT_EQ(p.timings().size(), 5u);
    EXPECT_EQ(p.scopes()[p.timings()[0].scope].path, "denoiser.block0.attn");
    EXPECT_EQ(p.scopes()[p.timings()[2].scope].path, "denoiser.block0.mlp");
    EXPECT_EQ(p.scopes()[p.timings()[3].scope].path, "denoiser");
    EXPECT_EQ(p.timings()[4].scope, -1);

    const std::vector<ScopeSummary> s = p.scope_summary();
    ASSERT_EQ(s.size(), 4u); // depth first: denoiser, block0, attn, mlp
    EXPECT_EQ(s[0].path, "denoiser");
    EXPECT_EQ(s[1].path, "denoiser.block0");
    EXPECT_EQ(s[2].path, "denoiser.block0.attn");
    EXPECT_EQ(s[3].path, "denoiser.block0.mlp");
    EXPECT_EQ(s[0].calls, 4u);
    EXPECT_EQ(s[1].calls, 3u);
    EXPECT_EQ(s[2].calls, 2u);
    EXPECT_EQ(s[3].calls, 1u);
    EXPECT_EQ(s[2].depth, 2);
    // Inclusive times: a parent is its own launches plus its children's.
    EXPECT_DOUBLE_EQ(s[1].total_ms, s[2].total_ms + s[3].total_ms + s[1].self_ms);
    EXPECT_DOUBLE_EQ(s[0].total_ms, s[1].total_ms + s[0].self_ms);
    EXPECT_DOUBLE_EQ(s[1].self_ms, 0.0);
    double all = 0;
    for (const KernelTiming& k : p.timings())
        all += k.ms();
    EXPECT_NEAR(s[0].total_ms + p.timings()[4].ms(), all, 1e-9);

    const std::string table = p.scope_table();
    EXPECT_NE(table.find("    attn"), std::string::npos) << table; // indented by depth
    EXPECT_NE(table.find("(no scope)"), std::string::npos) << table;
    const std::string pairs = p.scope_kernel_table();
    EXPECT_NE(pairs.find("denoiser.block0.attn"), std::string::npos) << pairs;
    EXPECT_NE(pairs.find("fill_f32"), std::string::npos) << pairs;

    // Reopening a path reuses its record.
    p.set_enabled(true);
    scoped_work(ctx, t);
    ctx.finish();
    p.collect();
    p.set_enabled(false);
    EXPECT_EQ(p.scopes().size(), 4u);
    EXPECT_EQ(p.scope_summary()[2].calls, 4u);

    // The trace has one span per scope run and one event per launch, each naming its scope.
    const std::string path =
        (std::filesystem::temp_directory_path() / "gcray-scope-trace-test.json").string();
    p.write_chrome_trace(path);
    std::ifstream in(path);
    std::stringstream ss;
    ss << in.rdbuf();
    const std::string json = ss.str();
    std::filesystem::remove(path);
    std::size_t spans = 0, kernels = 0;
    for (std::size_t at = 0; (at = json.find("\"cat\": \"scope\"", at)) != std::string::npos; ++at)
        ++spans;
    for (std::size_t at = 0; (at = json.find("\"cat\": \"kernel\"", at)) != std::string::npos; ++at)
        ++kernels;
    EXPECT_EQ(kernels, 9u); // 4 scoped + 1 outside, then 4 scoped
    // Per run of scoped_work: denoiser, block0, attn, mlp = 4 spans; two runs.
    EXPECT_EQ(spans, 8u) << json;
    EXPECT_NE(json.find("\"scope\": \"denoiser.block0.mlp\""), std::string::npos);
    p.clear();
}

TEST(ProfileScopes, FreeWhenOffAndPendingEventsAreBounded) {
    Context& ctx = test::context();
    Tensor t = ctx.tensor({64});
    Profiler& p = ctx.profiler();
    p.clear();
    p.set_enabled(false);
    {
        ProfileScope s(ctx, "off");
        ops::fill(ctx, t, 1.f);
    }
    EXPECT_EQ(p.current_scope(), -1);
    EXPECT_TRUE(p.timings().empty());
    EXPECT_EQ(p.pending(), 0u);

    p.set_enabled(true);
    p.set_max_pending(3);
    for (int i = 0; i < 10; ++i) {
        ops::fill(ctx, t, static_cast<float>(i));
        EXPECT_LE(p.pending(), 3u);
    }
    ctx.finish();
    p.collect();
    p.set_enabled(false);
    p.set_max_pending(4096);
    EXPECT_EQ(p.timings().size(), 10u);
    EXPECT_THROW(p.pop_scope(), Error);
    EXPECT_THROW(p.push_scope(""), InvalidArgument);
    p.clear();
}
