// Launch checks (argument count, undersized buffers, work-group limits), arenas and tensor views,
// and the profiler's summary and Chrome trace.
#include "runtime/arena.hpp"
#include "runtime/context.hpp"
#include "runtime/ops/elementwise.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

using namespace gcray;

TEST(Launch, UndersizedBufferIsRejectedBeforeTheDriver) {
    Context& ctx = test::context();
    Tensor small = ctx.tensor({10});
    Tensor big = ctx.tensor({20});
    try {
        ops::copy(ctx, big, small); // reads 20 elements from a 10-element tensor
        FAIL() << "expected InvalidArgument";
    } catch (const InvalidArgument& e) {
        const std::string msg = e.what();
        EXPECT_NE(msg.find("copy"), std::string::npos) << msg;
        EXPECT_NE(msg.find("'in'"), std::string::npos) << msg;
        EXPECT_NE(msg.find("20"), std::string::npos) << msg;
    }
    EXPECT_THROW(ops::fill(ctx, small, 1.f, 11), InvalidArgument);
    Tensor ints = ctx.tensor({20}, DType::i32);
    EXPECT_THROW(ops::copy(ctx, big, ints), InvalidArgument);
}

TEST(Launch, WrongArgumentCountAndOversizedGroupAreRejected) {
    Context& ctx = test::context();
    const Kernel& k = ctx.kernel("elementwise", "fill_f32");
    Tensor t = ctx.tensor({4});
    EXPECT_THROW(ctx.launch(k, Range(4), Range(4), t, 1.f), InvalidArgument);
    EXPECT_THROW(ctx.launch(k, Range(4), Range(k.max_work_group_size + 1), t, 1.f, 4),
                 InvalidArgument);
    EXPECT_THROW(ctx.launch(k, Range(4, 1), Range(4), t, 1.f, 4), InvalidArgument);
}

TEST(Launch, GlobalSizeIsRoundedUpAndKernelsBoundCheck) {
    Context& ctx = test::context();
    const std::size_t n = 1001; // not a multiple of the local size
    test::Guarded g = test::guarded(ctx, n);
    test::upload_guarded(ctx, g, std::vector<float>(n, 0.f));
    ops::fill(ctx, g.view, 2.5f);
    const std::vector<float> out = test::download_guarded(ctx, g);
    for (float v : out)
        ASSERT_EQ(v, 2.5f);
}

TEST(Arena, ViewsAreAlignedDisjointAndShareOneLayoutAcrossRoles) {
    Context& ctx = test::context();
    ArenaLayout layout(ctx.device().base_addr_align_bytes);
    const std::size_t a = layout.add("a", {3, 5});
    const std::size_t b = layout.add("b", {7});
    const std::size_t c = layout.add("c", {2, 2, 2});
    EXPECT_THROW(layout.add("a", {1}), InvalidArgument);
    for (const auto& s : layout.slots())
        EXPECT_EQ(s.offset_bytes % ctx.device().base_addr_align_bytes, 0u) << s.name;

    Arena params(ctx, layout, "param");
    Arena grads(ctx, layout, "grad");
    EXPECT_EQ(params[a].numel(), 15u);
    EXPECT_EQ(params.get("b").shape(), (Shape{7}));
    EXPECT_EQ(grads[c].offset_bytes(), params[c].offset_bytes());

    // Writing through views lands at the planned offsets of the flat buffer.
    ops::fill(ctx, params.flat(), 0.f);
    ops::fill(ctx, params[a], 1.f);
    ops::fill(ctx, params[b], 2.f);
    ops::fill(ctx, params[c], 3.f);
    const std::vector<float> flat = test::download(ctx, params.flat());
    auto at = [&](std::size_t slot, std::size_t i) {
        return flat[layout.slots()[slot].offset_bytes / 4 + i];
    };
    EXPECT_EQ(at(a, 14), 1.f);
    EXPECT_EQ(at(b, 0), 2.f);
    EXPECT_EQ(at(b, 6), 2.f);
    EXPECT_EQ(at(c, 7), 3.f);
    std::size_t ones = 0, twos = 0, threes = 0;
    for (float v : flat) {
        ones += v == 1.f;
        twos += v == 2.f;
        threes += v == 3.f;
    }
    EXPECT_EQ(ones, 15u);
    EXPECT_EQ(twos, 7u);
    EXPECT_EQ(threes, 8u);
    // Zeroing every gradient is one fill over the flat view.
    ops::fill(ctx, grads.flat(), 0.f);
    EXPECT_EQ(test::download(ctx, grads[b]), std::vector<float>(7, 0.f));
}

TEST(Scratch, GrowsOnDemandAndIsReusedOtherwise) {
    Context& ctx = test::context();
    Tensor a = ctx.scratch("test.scratch", 100);
    EXPECT_EQ(a.numel(), 100u);
    Tensor b = ctx.scratch("test.scratch", 80); // fits: the same buffer
    EXPECT_EQ(a.mem(), b.mem());
    EXPECT_EQ(b.numel(), 80u);
    Tensor c = ctx.scratch("test.scratch", 1000); // grows: a new buffer
    EXPECT_NE(c.mem(), a.mem());
    EXPECT_EQ(c.numel(), 1000u);
    ops::fill(ctx, c, 3.f); // usable over its whole extent
    EXPECT_EQ(test::download(ctx, c), std::vector<float>(1000, 3.f));
    EXPECT_NE(ctx.scratch("test.other", 10).mem(), ctx.scratch("test.scratch", 10).mem());
    EXPECT_EQ(ctx.scratch("test.ints", 7, DType::i32).dtype(), DType::i32);
}

TEST(Tensor, ReshapeAndPrefixCheckSizes) {
    Context& ctx = test::context();
    Tensor t = ctx.tensor({4, 6});
    EXPECT_EQ(t.reshaped({24}).numel(), 24u);
    EXPECT_THROW(t.reshaped({25}), InvalidArgument);
    EXPECT_EQ(t.prefix({2, 6}).numel(), 12u);
    EXPECT_THROW(t.prefix({5, 6}), InvalidArgument);
    EXPECT_EQ(t.dim(-1), 6);
    EXPECT_THROW(t.dim(2), InvalidArgument);
}

TEST(Profiler, SummarisesLaunchesAndWritesChromeTrace) {
    Context& ctx = test::context();
    Tensor t = ctx.tensor({4096});
    ctx.profiler().clear();
    ctx.profiler().set_enabled(true);
    for (int i = 0; i < 3; ++i)
        ops::fill(ctx, t, 1.f);
    ops::scale(ctx, t, t, 2.f);
    ctx.finish();
    ctx.profiler().collect();
    ctx.profiler().set_enabled(false);

    const auto rows = ctx.profiler().summary();
    ASSERT_EQ(rows.size(), 2u);
    std::size_t fills = 0, scales = 0;
    for (const auto& r : rows) {
        if (r.name == "fill_f32")
            fills = r.calls;
        if (r.name == "scale_f32")
            scales = r.calls;
        EXPECT_GE(r.total_ms, 0.0);
        EXPECT_LE(r.min_ms, r.median_ms);
        EXPECT_LE(r.median_ms, r.max_ms);
    }
    EXPECT_EQ(fills, 3u);
    EXPECT_EQ(scales, 1u);
    EXPECT_NE(ctx.profiler().summary_table().find("fill_f32"), std::string::npos);

    const std::string path =
        (std::filesystem::temp_directory_path() / "gcray-trace-test.json").string();
    ctx.profiler().write_chrome_trace(path);
    std::ifstream in(path);
    std::stringstream s;
    s << in.rdbuf();
    const std::string json = s.str();
    EXPECT_EQ(json.rfind("{\"displayTimeUnit\"", 0), 0u);
    EXPECT_NE(json.find("\"traceEvents\""), std::string::npos);
    EXPECT_NE(json.find("\"name\": \"scale_f32\""), std::string::npos);
    EXPECT_NE(json.find("\"ph\": \"X\""), std::string::npos);
    EXPECT_EQ(json.substr(json.size() - 3), "]}\n");
    std::filesystem::remove(path);
    ctx.profiler().clear();
    EXPECT_THROW(ctx.profiler().write_chrome_trace("/nonexistent-dir/x/trace.json"), Error);
}
