// `gcray selfcheck`: runs every registered kernel check once on the selected device.
#include "examples/gcray/commands.hpp"
#include "examples/gcray/selfcheck.hpp"
#include "runtime/json.hpp"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <optional>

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
    Options opt(args, {"help", "json"}, {"device", "only", "profile"});
    if (opt.has("help")) {
        std::printf("usage: gcray selfcheck [--device SEL] [--only NAME] [--profile TRACE.json] "
                    "[--json]\n\n"
                    "Runs each kernel family once on small odd-sized inputs and compares the\n"
                    "result with a double-precision host computation. Exit 0 when all pass,\n"
                    "2 when any fails, 3 when the device cannot be used.\n"
                    "--profile times every launch with OpenCL events, prints a per-kernel\n"
                    "summary and writes a Chrome-trace JSON file (open it in Perfetto).\n"
                    "--json prints the results as one JSON object instead of a table.\n");
        return kExitOk;
    }
    const bool json = opt.has("json");
    Context ctx(opt.get("device"));
    const std::string profile = opt.get("profile");
    ctx.profiler().set_enabled(!profile.empty());
    if (!json)
        std::printf("device: %s\n", ctx.device().summary().c_str());
    std::vector<SelfCheck> checks = selfcheck_registry();
    std::sort(checks.begin(), checks.end(),
              [](const SelfCheck& a, const SelfCheck& b) { return a.name < b.name; });
    const std::string only = opt.get("only");
    int failed = 0, ran = 0;
    std::string rows;
    std::optional<ProfileScope> root;
    if (!profile.empty())
        root.emplace(ctx, "selfcheck");
    for (const SelfCheck& c : checks) {
        if (!only.empty() && c.name.find(only) == std::string::npos)
            continue;
        const auto t0 = std::chrono::steady_clock::now();
        SelfCheckResult r;
        std::string error_text;
        // A family that fails to build or launch on this device is a failed check, not the end
        // of the run: the other families still say whether they work here.
        try {
            ProfileScope scope(ctx, c.name); // launches grouped per family
            r = c.run(ctx);
        } catch (const Error& e) {
            error_text = e.what();
        }
        const double s =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        const bool ok = error_text.empty() && r.error <= r.tolerance;
        failed += ok ? 0 : 1;
        ++ran;
        if (json) {
            char num[160];
            std::snprintf(num, sizeof(num),
                          "\"error\": %.6g, \"tolerance\": %.3g, \"seconds\": %.3f", r.error,
                          r.tolerance, s);
            rows += std::string(rows.empty() ? "" : ",\n") +
                    "    {\"name\": " + json_quote(c.name) +
                    ", \"detail\": " + json_quote(r.detail) + ", " + num +
                    ", \"ok\": " + (ok ? "true" : "false") +
                    (error_text.empty() ? "" : ", \"exception\": " + json_quote(error_text)) + "}";
        } else if (!error_text.empty()) {
            std::printf("  %-22s FAIL: %s\n", c.name.c_str(), error_text.c_str());
        } else {
            std::printf("  %-22s %-44s error %9.3g (tol %7.1g) %6.2fs  %s\n", c.name.c_str(),
                        r.detail.c_str(), r.error, r.tolerance, s, ok ? "ok" : "FAIL");
        }
        std::fflush(stdout);
    }
    if (ran == 0)
        throw UsageError("no self-check matches --only '" + only + "'");
    if (!profile.empty()) {
        root.reset();
        ctx.finish();
        ctx.profiler().collect();
        if (!json)
            std::printf("\n%s\n%s", ctx.profiler().summary_table().c_str(),
                        ctx.profiler().scope_table().c_str());
        ctx.profiler().write_chrome_trace(profile);
        if (!json)
            std::printf("trace written to %s\n", profile.c_str());
    }
    if (json)
        std::printf("{\n  \"device\": %s,\n  \"passed\": %d,\n  \"failed\": %d,\n  \"checks\": "
                    "[\n%s\n  ]\n}\n",
                    json_quote(ctx.device().summary()).c_str(), ran - failed, failed, rows.c_str());
    else
        std::printf("%d passed, %d failed\n", ran - failed, failed);
    return failed == 0 ? kExitOk : kExitBadInput;
}

} // namespace gcray::cli
