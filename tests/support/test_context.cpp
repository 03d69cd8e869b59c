// Implementation of the shared test fixtures.
#include "tests/support/test_context.hpp"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <random>
#include <sstream>

namespace gcray::test {

static constexpr float kSentinel = -7.25e30f;

namespace {

std::unique_ptr<Context>& shared_context() {
    static std::unique_ptr<Context> ctx;
    return ctx;
}

// Releases the shared context (its kernels, programs, buffers, queue) before main() returns.
// Destroying it as a static object is too late: at exit() the main thread's thread_local objects
// are destroyed before objects with static storage, and an OpenCL implementation may keep
// per-thread state there. oclgrind's runtime does: every API call pushes its name onto a
// thread_local std::stack, so a clRelease* made from a static destructor writes into that stack's
// freed memory and glibc aborts the process after all tests passed ("corrupted double-linked
// list").
class ReleaseSharedContext : public ::testing::Environment {
  public:
    void TearDown() override { shared_context().reset(); }
};

// GoogleTest owns the environment; registering it during static initialisation is supported.
[[maybe_unused]] ::testing::Environment* const release_shared_context =
    ::testing::AddGlobalTestEnvironment(new ReleaseSharedContext);

} // namespace

Context& context() {
    std::unique_ptr<Context>& ctx = shared_context();
    if (!ctx)
        ctx = std::make_unique<Context>();
    return *ctx;
}

std::vector<float> random_floats(std::size_t n, std::uint32_t seed, float lo, float hi) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(lo, hi);
    std::vector<float> v(n);
    for (float& x : v)
        x = u(rng);
    return v;
}

::testing::AssertionResult all_close(const std::vector<float>& got, const std::vector<double>& ref,
                                     double atol, double rtol) {
    if (got.size() != ref.size())
        return ::testing::AssertionFailure()
               << "size mismatch: got " << got.size() << " values, reference has " << ref.size();
    std::size_t bad = 0, first = got.size(), worst = 0;
    double worst_excess = -1, max_abs = 0;
    for (std::size_t i = 0; i < got.size(); ++i) {
        const double err = std::fabs(static_cast<double>(got[i]) - ref[i]);
        const double tol = atol + rtol * std::fabs(ref[i]);
        const bool ok = std::isfinite(got[i]) ? err <= tol : false;
        if (std::isfinite(err))
            max_abs = std::max(max_abs, err);
        if (!ok) {
            if (first == got.size())
                first = i;
            ++bad;
        }
        const double excess = std::isfinite(err) ? err - tol : 1e300;
        if (excess > worst_excess) {
            worst_excess = excess;
            worst = i;
        }
    }
    if (bad == 0)
        return ::testing::AssertionSuccess() << "max abs error " << max_abs;
    std::ostringstream s;
    s.precision(9);
    s << bad << " of " << got.size() << " values out of tolerance (atol " << atol << ", rtol "
      << rtol << "); first at [" << first << "]: got " << got[first] << ", ref " << ref[first]
      << "; worst at [" << worst << "]: got " << got[worst] << ", ref " << ref[worst]
      << "; max abs error " << max_abs;
    return ::testing::AssertionFailure() << s.str();
}

::testing::AssertionResult close_logged(const std::string& what, const std::vector<float>& got,
                                        const std::vector<double>& ref, double atol, double rtol) {
    ::testing::AssertionResult r = all_close(got, ref, atol, rtol);
    std::printf("  %s: %s\n", what.c_str(), r.message());
    return r;
}

Guarded guarded(Context& ctx, std::size_t n, std::size_t guard) {
    Guarded g;
    g.n = n;
    g.guard = guard;
    g.tensor = ctx.tensor({static_cast<std::int64_t>(n + guard)}, DType::f32, "guarded");
    // The view is the same buffer announced as n elements, so ops size-check against n while
    // any write past n lands on the sentinels.
    g.view = g.tensor.prefix({static_cast<std::int64_t>(n)});
    return g;
}

void upload_guarded(Context& ctx, const Guarded& g, const std::vector<float>& data) {
    std::vector<float> all(g.n + g.guard, kSentinel);
    std::memcpy(all.data(), data.data(), std::min(data.size(), g.n) * sizeof(float));
    ctx.write(g.tensor, all);
}

std::vector<float> download_guarded(Context& ctx, const Guarded& g) {
    std::vector<float> all = ctx.read<float>(g.tensor);
    for (std::size_t i = g.n; i < all.size(); ++i) {
        if (std::memcmp(&all[i], &kSentinel, sizeof(float)) != 0) {
            ADD_FAILURE() << "write past the end of the output: guard element " << (i - g.n)
                          << " after " << g.n << " elements was overwritten with " << all[i];
            break;
        }
    }
    all.resize(g.n);
    return all;
}

Tensor upload(Context& ctx, const std::vector<float>& data, Shape shape) {
    if (shape.empty())
        shape = {static_cast<std::int64_t>(data.size())};
    Tensor t = ctx.tensor(shape, DType::f32, "upload");
    ctx.write(t, data);
    return t;
}

std::vector<float> download(Context& ctx, const Tensor& t) {
    return ctx.read<float>(t);
}

bool bit_identical(const std::vector<float>& a, const std::vector<float>& b) {
    return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

} // namespace gcray::test
