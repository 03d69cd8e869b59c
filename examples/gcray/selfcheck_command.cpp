// `gcray selfcheck`: runs every registered kernel check once on the selected device.
#include "examples/gcray/commands.hpp"
#include "examples/gcray/selfcheck.hpp"

#include <algorithm>
#include <chrono>
#include <cstdio>

namespace gcray::cli {

std::vector<SelfCheck>& selfcheck_registry() {
    static std::vector<SelfCheck> checks;
    return checks;
}

bool register_selfcheck(SelfCheck check) {
    selfcheck_registry().push_back(std::move(check));
    return true;
}

int run_selfcheck(const std::vector<std::string>& args) {
    Options opt(args, {"help"}, {"device", "only", "profile"});
    if (opt.has("help")) {
        std::printf("usage: gcray selfcheck [--device SEL] [--only NAME] [--profile TRACE.json]\n\n"
                    "Runs each kernel family once on small odd-sized inputs and compares the\n"
                    "result with a double-precision host computation. Exit 0 when all pass,\n"
                    "2 when any fails, 3 when the device cannot be used.\n"
                    "--profile times every launch with OpenCL events, prints a per-kernel\n"
                    "summary and writes a Chrome-trace JSON file (open it in Perfetto).\n");
        return kExitOk;
    }
    Context ctx(opt.get("device"));
    const std::string profile = opt.get("profile");
    ctx.profiler().set_enabled(!profile.empty());
    std::printf("device: %s\n", ctx.device().summary().c_str());
    std::vector<SelfCheck> checks = selfcheck_registry();
    std::sort(checks.begin(), checks.end(),
              [](const SelfCheck& a, const SelfCheck& b) { return a.name < b.name; });
    const std::string only = opt.get("only");
    int failed = 0, ran = 0;
    for (const SelfCheck& c : checks) {
        if (!only.empty() && c.name.find(only) == std::string::npos)
            continue;
        const auto t0 = std::chrono::steady_clock::now();
        const SelfCheckResult r = c.run(ctx);
        const double s =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        const bool ok = r.error <= r.tolerance;
        failed += ok ? 0 : 1;
        ++ran;
        std::printf("  %-22s %-44s error %9.3g (tol %7.1g) %6.2fs  %s\n", c.name.c_str(),
                    r.detail.c_str(), r.error, r.tolerance, s, ok ? "ok" : "FAIL");
        std::fflush(stdout);
    }
    if (ran == 0)
        throw UsageError("no self-check matches --only '" + only + "'");
    if (!profile.empty()) {
        ctx.finish();
        ctx.profiler().collect();
        std::printf("\n%s", ctx.profiler().summary_table().c_str());
        ctx.profiler().write_chrome_trace(profile);
        std::printf("trace written to %s\n", profile.c_str());
    }
    std::printf("%d passed, %d failed\n", ran - failed, failed);
    return failed == 0 ? kExitOk : kExitBadInput;
}

} // namespace gcray::cli
