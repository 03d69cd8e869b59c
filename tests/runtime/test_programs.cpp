// Program building and caching: build failures carry the log; keys ignore define order; the
// in-memory and on-disk caches serve repeats; GCRAY_KERNEL_DIR overrides embedded sources.
#include "runtime/context.hpp"
#include "runtime/kernel_sources.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

using namespace gcray;
namespace fs = std::filesystem;

TEST(Programs, BuildFailureThrowsWithBuildLog) {
    Context& ctx = test::context();
    const std::string bad = "__kernel void broken(__global float* x) { x[0] = undefined_name; }";
    try {
        ctx.kernel_from_source("broken_test", bad, "broken");
        FAIL() << "expected BuildError";
    } catch (const BuildError& e) {
        const std::string msg = e.what();
        EXPECT_NE(msg.find("broken_test"), std::string::npos) << msg;
        EXPECT_NE(msg.find("undefined_name"), std::string::npos) << "log not in message: " << msg;
        EXPECT_FALSE(e.log().empty());
    }
}

TEST(Programs, KeyIgnoresDefineOrderButNotValues) {
    Context& ctx = test::context();
    ProgramCache& pc = ctx.programs();
    const std::string src = "__kernel void k(__global float* x) { x[0] = A + B; }";
    EXPECT_EQ(pc.key(src, {"-DA=1", "-DB=2"}), pc.key(src, {"-DB=2", "-DA=1"}));
    EXPECT_NE(pc.key(src, {"-DA=1", "-DB=2"}), pc.key(src, {"-DA=1", "-DB=3"}));
    EXPECT_NE(pc.key(src, {}), pc.key(src + " ", {}));
    EXPECT_NE(pc.key(src, {}).find(ctx.device().driver_version), std::string::npos);
}

TEST(Programs, SecondRequestIsServedFromMemory) {
    Context& ctx = test::context();
    const std::string src = "__kernel void k(__global float* x) { x[get_global_id(0)] = V; }";
    // The first request builds, or loads the binary an earlier run left where the on-disk cache
    // is on (every device but NVIDIA), so either count may be the one that grows.
    auto fetches = [&] { return ctx.programs().builds() + ctx.programs().disk_hits(); };
    const std::size_t before = fetches();
    const cl_program a = ctx.programs().get_source("memo", src, {"-DV=3.0f"})();
    const std::size_t hits = ctx.programs().memory_hits();
    const cl_program b = ctx.programs().get_source("memo", src, {"-DV=3.0f"})();
    EXPECT_EQ(a, b);
    EXPECT_EQ(fetches(), before + 1);
    EXPECT_EQ(ctx.programs().memory_hits(), hits + 1);
}

TEST(Programs, DiskCacheRoundTripsABinary) {
    const fs::path dir =
        fs::temp_directory_path() / ("gcray-cache-test-" + std::to_string(getpid()));
    fs::remove_all(dir);
    setenv("GCRAY_PROGRAM_CACHE", "on", 1);
    setenv("GCRAY_CACHE_DIR", dir.c_str(), 1);
    const std::string src =
        "__kernel void twice(__global float* x, const uint x_off, const int n) {"
        " x += x_off; int i = get_global_id(0); if (i < n) x[i] *= 2.0f; }";
    {
        Context first;
        ASSERT_TRUE(first.programs().disk_policy().enabled);
        first.kernel_from_source("disk", src, "twice");
        EXPECT_EQ(first.programs().builds(), 1u);
        EXPECT_EQ(first.programs().disk_hits(), 0u);
    }
    EXPECT_FALSE(fs::is_empty(dir));
    {
        Context second;
        const Kernel& k = second.kernel_from_source("disk", src, "twice");
        EXPECT_EQ(second.programs().builds(), 0u);
        EXPECT_EQ(second.programs().disk_hits(), 1u);
        // The cached binary still computes.
        Tensor t = test::upload(second, {1.f, 2.f, 3.f});
        second.launch(k, Range(3), Range(1), t, 3);
        EXPECT_EQ(test::download(second, t), (std::vector<float>{2.f, 4.f, 6.f}));
    }
    unsetenv("GCRAY_PROGRAM_CACHE");
    unsetenv("GCRAY_CACHE_DIR");
    fs::remove_all(dir);
}

TEST(Programs, KernelDirOverridesEmbeddedSource) {
    const fs::path dir = fs::temp_directory_path() / ("gcray-kdir-" + std::to_string(getpid()));
    fs::create_directories(dir);
    std::ofstream(dir / "elementwise.cl") << "// replaced\n__kernel void marker(void) {}\n";
    setenv("GCRAY_KERNEL_DIR", dir.c_str(), 1);
    EXPECT_NE(kernel_source("elementwise").find("replaced"), std::string::npos);
    EXPECT_THROW(kernel_source("missing_family"), InvalidArgument);
    unsetenv("GCRAY_KERNEL_DIR");
    EXPECT_EQ(kernel_source("elementwise").find("replaced"), std::string::npos);
    EXPECT_THROW(kernel_source("missing_family"), InvalidArgument);
    fs::remove_all(dir);
}

TEST(Programs, EveryEmbeddedFamilyBuildsStandalone) {
    Context& ctx = test::context();
    for (const std::string& family : kernel_families())
        EXPECT_NO_THROW(ctx.programs().get(family, {})) << family;
}
