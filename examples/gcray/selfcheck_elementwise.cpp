// Self-check of kernels/elementwise.cl: axpby and mul on 1000 elements against the host.
#include "examples/gcray/selfcheck.hpp"
#include "runtime/ops/elementwise.hpp"

#include <cmath>

namespace gcray::cli {
namespace {

SelfCheckResult check_elementwise(Context& ctx) {
    const int n = 1000;
    std::vector<float> a(n), b(n);
    for (int i = 0; i < n; ++i) {
        a[i] = std::sin(0.1f * static_cast<float>(i));
        b[i] = std::cos(0.07f * static_cast<float>(i));
    }
    Tensor ta = ctx.tensor({n}), tb = ctx.tensor({n}), out = ctx.tensor({n});
    ctx.write(ta, a);
    ctx.write(tb, b);
    SelfCheckResult r;
    ops::axpby(ctx, out, 2.f, ta, -0.5f, tb);
    std::vector<float> got = ctx.read<float>(out);
    for (int i = 0; i < n; ++i)
        r.error = std::fmax(r.error, std::fabs(got[i] - (2.0 * a[i] - 0.5 * b[i])));
    ops::mul(ctx, out, ta, tb);
    got = ctx.read<float>(out);
    for (int i = 0; i < n; ++i)
        r.error = std::fmax(r.error, std::fabs(got[i] - static_cast<double>(a[i]) * b[i]));
    r.tolerance = 1e-5;
    r.detail = "axpby, mul; n=1000; max abs error";
    return r;
}

const bool registered = register_selfcheck({"elementwise", check_elementwise});

} // namespace
} // namespace gcray::cli
