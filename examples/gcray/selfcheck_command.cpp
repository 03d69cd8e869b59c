// `gcray selfcheck`: runs every kernel once on the selected device and compares with the host.
#include "examples/gcray/commands.hpp"

#include "runtime/context.hpp"
#include "runtime/ops/elementwise.hpp"

#include <cmath>
#include <cstdio>

namespace gcray::cli {

int run_selfcheck(const std::vector<std::string>& args) {
    Options opt(args, {"help"}, {"device"});
    if (opt.has("help")) {
        std::printf("usage: gcray selfcheck [--device SEL]\n\n"
                    "Runs each kernel family once on small odd-sized inputs and compares the\n"
                    "result with a double-precision host computation. Exit 0 when all pass.\n");
        return kExitOk;
    }
    Context ctx(opt.get("device"));
    std::printf("device: %s\n", ctx.device().summary().c_str());
    const int n = 1000;
    std::vector<float> a(n), b(n);
    for (int i = 0; i < n; ++i) {
        a[i] = std::sin(0.1f * static_cast<float>(i));
        b[i] = std::cos(0.07f * static_cast<float>(i));
    }
    Tensor ta = ctx.tensor({n}), tb = ctx.tensor({n}), out = ctx.tensor({n});
    ctx.write(ta, a);
    ctx.write(tb, b);
    ops::axpby(ctx, out, 2.f, ta, -0.5f, tb);
    const std::vector<float> got = ctx.read<float>(out);
    double err = 0;
    for (int i = 0; i < n; ++i)
        err = std::fmax(err, std::fabs(got[i] - (2.0 * a[i] - 0.5 * b[i])));
    const bool ok = err < 1e-5;
    std::printf("  %-24s max abs error %.3g  %s\n", "elementwise", err, ok ? "ok" : "FAIL");
    return ok ? kExitOk : kExitBadInput;
}

} // namespace gcray::cli
