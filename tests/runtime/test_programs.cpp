// Program building and caching: build failures carry the log; keys ignore define order; the
// in-memory and on-disk caches serve repeats; a build in progress elsewhere is waited for, not
// repeated; GCRAY_KERNEL_DIR overrides embedded sources.
#include "runtime/context.hpp"
#include "runtime/kernel_sources.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <thread>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

using namespace gcray;
namespace fs = std::filesystem;

namespace {

// A program-cache mode and a scratch cache folder for one test, both undone when it ends, even
// by a failed ASSERT: the variables go back to what they were (scripts/test.sh sets
// GCRAY_PROGRAM_CACHE for the whole suite) and the folder is removed.
class ScopedProgramCache {
  public:
    ScopedProgramCache(const std::string& mode, const std::string& name)
        : dir_(fs::temp_directory_path() / (name + "-" + std::to_string(getpid()))),
          mode_(saved("GCRAY_PROGRAM_CACHE")), cache_dir_(saved("GCRAY_CACHE_DIR")) {
        fs::remove_all(dir_);
        setenv("GCRAY_PROGRAM_CACHE", mode.c_str(), 1);
        use(dir_);
    }
    ~ScopedProgramCache() {
        restore("GCRAY_PROGRAM_CACHE", mode_);
        restore("GCRAY_CACHE_DIR", cache_dir_);
        std::error_code ec;
        fs::remove_all(dir_, ec);
    }
    ScopedProgramCache(const ScopedProgramCache&) = delete;
    ScopedProgramCache& operator=(const ScopedProgramCache&) = delete;
    const fs::path& dir() const { return dir_; }
    void use(const fs::path& cache_dir) const { setenv("GCRAY_CACHE_DIR", cache_dir.c_str(), 1); }

  private:
    static std::optional<std::string> saved(const char* name) {
        const char* v = std::getenv(name);
        return v ? std::optional<std::string>(v) : std::nullopt;
    }
    static void restore(const char* name, const std::optional<std::string>& value) {
        if (value)
            setenv(name, value->c_str(), 1);
        else
            unsetenv(name);
    }
    fs::path dir_;
    std::optional<std::string> mode_, cache_dir_;
};

} // namespace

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
    const ScopedProgramCache cache("on", "gcray-cache-test");
    const fs::path& dir = cache.dir();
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
}

// A thread with its own context (as another process would be) that gets kernel `name` of `src`
// and runs it on {1, 2}; what its program cache did is read after join().
struct CacheWaiter {
    std::atomic<bool> done{false};
    std::size_t builds = 99, hits = 99;
    std::vector<float> out;
    std::thread thread;
    CacheWaiter(const std::string& label, const std::string& src, const std::string& name) {
        thread = std::thread([this, label, src, name] {
            Context c;
            const Kernel& k = c.kernel_from_source(label, src, name);
            builds = c.programs().builds();
            hits = c.programs().disk_hits();
            Tensor t = test::upload(c, {1.f, 2.f});
            c.launch(k, Range(2), Range(1), t, 2);
            out = test::download(c, t);
            done = true;
        });
    }
    void join() { thread.join(); }
};

// A builder of a program holds its key's lock file; another process (here a thread with its own
// context) that misses the binary waits on the lock and then loads what the builder stored
// instead of compiling the program again.
TEST(Programs, ABuildInProgressIsWaitedForNotRepeated) {
    const ScopedProgramCache cache("on", "gcray-cache-lock-test");
    const fs::path& root = cache.dir();
    const std::string src =
        "__kernel void thrice(__global float* x, const uint x_off, const int n) {"
        " x += x_off; int i = get_global_id(0); if (i < n) x[i] *= 3.0f; }";
    // The binary a builder would store, made in a directory of its own.
    cache.use(root / "made");
    std::string key, made, wanted, lock;
    {
        Context maker;
        maker.kernel_from_source("lock", src, "thrice");
        key = maker.programs().key(src, {});
        made = maker.programs().binary_path(key);
    }
    ASSERT_TRUE(fs::exists(made));
    cache.use(root / "shared");
    Context probe;
    wanted = probe.programs().binary_path(key);
    lock = probe.programs().lock_path(key);
    fs::create_directories(root / "shared");
    // "The builder": holds the lock while the waiter starts.
    const int fd = ::open(lock.c_str(), O_RDWR | O_CREAT, 0644);
    ASSERT_GE(fd, 0);
    ASSERT_EQ(::flock(fd, LOCK_EX), 0);
    CacheWaiter waiter("lock", src, "thrice");
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    EXPECT_FALSE(waiter.done) << "the waiter did not wait for the lock";
    fs::copy_file(made, wanted); // the builder stores its binary, then lets go
    ::flock(fd, LOCK_UN);
    ::close(fd);
    waiter.join();
    EXPECT_EQ(waiter.builds, 0u);
    EXPECT_EQ(waiter.hits, 1u);
    EXPECT_EQ(waiter.out, (std::vector<float>{3.f, 6.f}));
}

// GCRAY_PROGRAM_CACHE=locks (the test suite's mode): no binary is stored or loaded, but a build
// still waits for another process building the same program, then builds it itself (from the
// driver's cache, which that process filled).
TEST(Programs, LocksModeWaitsForABuildAndStoresNoBinary) {
    const ScopedProgramCache cache("locks", "gcray-cache-locks-test");
    const fs::path& dir = cache.dir();
    const std::string src = "__kernel void quad(__global float* x, const uint x_off, const int n) {"
                            " x += x_off; int i = get_global_id(0); if (i < n) x[i] *= 4.0f; }";
    Context probe;
    EXPECT_FALSE(probe.programs().disk_policy().enabled);
    EXPECT_TRUE(probe.programs().disk_policy().lock_builds);
    const std::string key = probe.programs().key(src, {});
    fs::create_directories(dir);
    const int fd = ::open(probe.programs().lock_path(key).c_str(), O_RDWR | O_CREAT, 0644);
    ASSERT_GE(fd, 0);
    ASSERT_EQ(::flock(fd, LOCK_EX), 0);
    CacheWaiter waiter("locks", src, "quad");
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    EXPECT_FALSE(waiter.done) << "the build did not wait for the lock";
    ::flock(fd, LOCK_UN);
    ::close(fd);
    waiter.join();
    EXPECT_EQ(waiter.builds, 1u);
    EXPECT_EQ(waiter.hits, 0u);
    EXPECT_EQ(waiter.out, (std::vector<float>{4.f, 8.f}));
    EXPECT_FALSE(fs::exists(probe.programs().binary_path(key)));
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
