// bench_model: the whole GCRayDiffusion network on the device (DESIGN.md §10): one training step
// (forward, backward, clipping, AdamW) at batch B for each N, one denoising step and one full
// inference at N views; ms, samples/s, counted GFLOP/s, time per layer scope and per kernel, peak
// memory, and the peer in the same run: the PyTorch reference (tests/reference/bench_torch.py,
// eager f32) on the same CPU with the same thread count.
#include "bench/support/bench_util.hpp"
#include "model/diffusion/sampler.hpp"
#include "model/net/batch.hpp"
#include "runtime/ops/gemm.hpp"
#include "runtime/profiler.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <memory>
#include <sstream>
#include <string>

using namespace gcray;
using namespace gcray::bench;

namespace {

const char* kUsage =
    "bench_model [--config FILE] [--batch B] [--views 2,4,8] [--infer-views N] [--infer-steps T]\n"
    "            [--sdf-points Q] [--eik-points E] [--no-torch] [--python PATH] [--profile]\n"
    "            [--reps R] [--warmup W] [--csv FILE]\n"
    "  One training step of the config at batch B for each N, then one denoising step and one\n"
    "  full DDPM inference of one scene at --infer-views; the PyTorch reference beside it.";

struct Args {
    std::string config = "configs/default.toml";
    int batch = 8, infer_views = 8, infer_steps = 0, sdf_points = 1024, eik_points = 256;
    std::vector<int> views{2, 4, 8};
    bool torch = true, profile = false;
    std::string python = "/usr/bin/python3";
};

std::vector<int> parse_list(const std::string& s) {
    std::vector<int> out;
    std::stringstream in(s);
    std::string item;
    while (std::getline(in, item, ','))
        out.push_back(std::stoi(item));
    return out;
}

// Runs the PyTorch peer; an empty object when it cannot run (the reason is printed).
nlohmann::json run_torch(const Args& a, const std::string& extra, int reps, int warmup) {
    const std::string here = GCRAY_SOURCE_DIR;
    std::string cmd = a.python + " " + here + "/tests/reference/bench_torch.py --config " +
                      a.config + " --threads " + std::to_string(host_threads()) + " --repeats " +
                      std::to_string(reps) + " --warmup " + std::to_string(warmup) +
                      " --sdf-points " + std::to_string(a.sdf_points) + " --eik-points " +
                      std::to_string(a.eik_points) + " " + extra + " 2>&1";
    std::FILE* p = popen(cmd.c_str(), "r");
    if (!p)
        return {};
    std::string text;
    char buf[4096];
    while (std::fgets(buf, sizeof buf, p))
        text += buf;
    const int rc = pclose(p);
    const std::size_t brace = text.rfind("\n{");
    const std::string json =
        text.rfind('{', 0) == 0 ? text : (brace == std::string::npos ? "" : text.substr(brace + 1));
    if (rc != 0 || json.empty()) {
        std::printf("  (PyTorch peer did not run: %s)\n", text.substr(0, 300).c_str());
        return {};
    }
    try {
        return nlohmann::json::parse(json);
    } catch (const std::exception&) {
        std::printf("  (PyTorch peer printed no JSON: %s)\n", text.substr(0, 300).c_str());
        return {};
    }
}

// Our GEMM at 1024^3 in the same run, the yardstick of the 40 % target.
double gemm_gflops(Context& ctx, int reps) {
    const int n = 1024;
    const Tensor A = ctx.tensor({n, n}), B = ctx.tensor({n, n}), C = ctx.tensor({n, n});
    ctx.write(A, random_floats(n * n, 1));
    ctx.write(B, random_floats(n * n, 2));
    ops::GemmDesc d;
    d.M = d.N = d.K = n;
    const Timing t = time_device(
        ctx, [&] { ops::gemm(ctx, d, C, A, B); }, 2, reps);
    return 2.0 * n * n * n / (t.median_ms * 1e-3) / 1e9;
}

void print_profile(Context& ctx) {
    Profiler& p = ctx.profiler();
    p.collect();
    double total = 0;
    for (const ScopeSummary& s : p.scope_summary())
        if (s.depth == 0)
            total += s.total_ms;
    std::printf("  time per scope (share of the profiled step, inclusive):\n");
    for (const ScopeSummary& s : p.scope_summary())
        if (s.depth <= 2 && s.total_ms >= 0.01 * total)
            std::printf("    %-52s %8.2f ms %5.1f %%\n",
                        (std::string(2 * static_cast<std::size_t>(s.depth), ' ') + s.path).c_str(),
                        s.total_ms, 100 * s.total_ms / total);
    std::printf("  time per kernel:\n");
    int shown = 0;
    for (const KernelSummary& k : p.summary()) {
        if (shown++ == 12)
            break;
        std::printf("    %-40s %6zu calls %8.2f ms %5.1f %%\n", k.name.c_str(), k.calls, k.total_ms,
                    100 * k.total_ms / total);
    }
    p.clear();
}

} // namespace

int main(int argc, char** argv) {
    try {
        BenchOptions opt = parse_options(argc, argv, kUsage);
        Args a;
        for (std::size_t i = 0; i < opt.rest.size(); ++i) {
            const std::string& k = opt.rest[i];
            auto next = [&]() -> std::string {
                if (i + 1 >= opt.rest.size())
                    throw InvalidArgument(k + " needs a value");
                return opt.rest[++i];
            };
            if (k == "--config")
                a.config = next();
            else if (k == "--batch")
                a.batch = std::stoi(next());
            else if (k == "--views")
                a.views = parse_list(next());
            else if (k == "--infer-views")
                a.infer_views = std::stoi(next());
            else if (k == "--infer-steps")
                a.infer_steps = std::stoi(next());
            else if (k == "--sdf-points")
                a.sdf_points = std::stoi(next());
            else if (k == "--eik-points")
                a.eik_points = std::stoi(next());
            else if (k == "--no-torch")
                a.torch = false;
            else if (k == "--python")
                a.python = next();
            else if (k == "--profile")
                a.profile = true;
            else
                throw InvalidArgument("unknown option " + k + "\n" + kUsage);
        }
        const net::ModelConfig cfg = net::load_config_toml(a.config);
        Context ctx(opt.device);
        print_banner(ctx, "bench_model: GCRayDiffusion training step and inference");
        Csv csv(opt.csv, "config,what,B,N,ms,samples_per_s,gflops,torch_ms,ratio");
        const double gemm = gemm_gflops(ctx, opt.reps);
        std::printf("config %s (%s); our GEMM 1024^3: %.1f GFLOP/s\n", cfg.name.c_str(),
                    a.config.c_str(), gemm);

        const int max_n = *std::max_element(a.views.begin(), a.views.end());
        for (int N : a.views) {
            net::ModelConfig c = cfg;
            c.max_views = std::max(c.max_views, max_n);
            net::GCRayNet net(ctx, c, net::Limits{a.batch, a.sdf_points, a.eik_points});
            net.initialize(1);
            const net::BatchSize s{a.batch, N, a.sdf_points, a.eik_points};
            net::upload_batch(ctx, net.inputs(s), net::synthetic_batch(c, s, 2));
            int step = 0;
            const nn::AdamWSettings adam{1e-4f};
            const Timing t = time_device(
                ctx, [&] { net.train_step(ctx, s, adam, ++step); }, opt.warmup, opt.reps);
            const double flops = 3 * net.forward_flops(s);
            const double mem =
                static_cast<double>(net.store().parameter_bytes() + net.store().activation_bytes());
            if (N == a.views.front())
                std::printf(
                    "parameters %zu (%.2f MB f32); forward %.2f GFLOP per sample at N = %d\n",
                    net.store().parameter_count(),
                    static_cast<double>(net.store().parameter_count()) * 4e-6,
                    net.forward_flops(s) / a.batch / 1e9, N);
            std::printf("train step B=%d N=%d: %.1f ms (min %.1f), %.2f samples/s, %.1f GFLOP/s "
                        "(%.0f %% of GEMM), device memory %s\n",
                        a.batch, N, t.median_ms, t.min_ms, a.batch / (t.median_ms * 1e-3),
                        flops / (t.median_ms * 1e-3) / 1e9,
                        100 * flops / (t.median_ms * 1e-3) / 1e9 / gemm, bytes_text(mem).c_str());
            double torch_ms = 0;
            if (a.torch) {
                const nlohmann::json j =
                    run_torch(a,
                              "--batch " + std::to_string(a.batch) + " --views " +
                                  std::to_string(N) + " --only train",
                              std::max(3, opt.reps / 2), 1);
                if (j.contains("train_step")) {
                    torch_ms = j["train_step"]["median_ms"].get<double>();
                    std::printf("  PyTorch %s, %d threads: %.1f ms, %.2f samples/s -> ours %.2fx\n",
                                j["torch"].get<std::string>().c_str(), j["threads"].get<int>(),
                                torch_ms, a.batch / (torch_ms * 1e-3), torch_ms / t.median_ms);
                }
            }
            csv.row({c.name, "train_step", std::to_string(a.batch), std::to_string(N),
                     fmt(t.median_ms), fmt(a.batch / (t.median_ms * 1e-3)),
                     fmt(flops / (t.median_ms * 1e-3) / 1e9), fmt(torch_ms),
                     torch_ms > 0 ? fmt(torch_ms / t.median_ms) : ""});
            if (a.profile) {
                ctx.finish();
                ctx.profiler().clear();
                ctx.profiler().set_enabled(true);
                net.train_step(ctx, s, adam, ++step);
                ctx.finish();
                ctx.profiler().set_enabled(false);
                print_profile(ctx);
            }
        }

        // Inference of one scene at infer_views.
        net::ModelConfig c = cfg;
        c.max_views = std::max(c.max_views, a.infer_views);
        net::GCRayNet net(ctx, c, net::Limits{1, 1, 1});
        net.initialize(1);
        const net::BatchSize s{1, a.infer_views, 1, 1};
        net::upload_batch(ctx, net.inputs(s), net::synthetic_batch(c, s, 3));
        net.encode(ctx, s);
        const Timing td = time_device(
            ctx, [&] { net.denoise(ctx, s); }, opt.warmup, opt.reps);
        diffusion::SamplerOptions so;
        if (a.infer_steps > 0) {
            so.kind = diffusion::SamplerKind::ddim;
            so.steps = a.infer_steps;
        }
        const int steps =
            static_cast<int>(diffusion::sampler_timesteps(c.diffusion.steps, so).size());
        const Timing ti = time_host([&] { diffusion::sample_rays(ctx, net, s, so); }, 1,
                                    std::max(3, opt.reps / 3));
        std::printf("denoising step N=%d: %.2f ms; inference (%s, %d steps): %.0f ms\n",
                    a.infer_views, td.median_ms, a.infer_steps > 0 ? "DDIM" : "DDPM", steps,
                    ti.median_ms);
        if (a.torch) {
            const nlohmann::json j = run_torch(
                a, "--batch 1 --views " + std::to_string(a.infer_views) + " --only infer", 3, 1);
            if (j.contains("inference")) {
                const double tdn = j["reverse_step"]["median_ms"].get<double>();
                const double tin = j["inference"]["median_ms"].get<double>();
                std::printf("  PyTorch: reverse step %.2f ms, inference (DDPM, %d steps) %.0f ms "
                            "-> ours %.2fx, %.2fx\n",
                            tdn, j["inference"]["steps"].get<int>(), tin, tdn / td.median_ms,
                            tin / ti.median_ms);
                csv.row({c.name, "denoise_step", "1", std::to_string(a.infer_views),
                         fmt(td.median_ms), "", "", fmt(tdn), fmt(tdn / td.median_ms)});
                csv.row({c.name, "inference", "1", std::to_string(a.infer_views), fmt(ti.median_ms),
                         "", "", fmt(tin), fmt(tin / ti.median_ms)});
            }
        }
        if (a.profile) {
            ctx.profiler().clear();
            ctx.profiler().set_enabled(true);
            net.denoise(ctx, s);
            ctx.finish();
            ctx.profiler().set_enabled(false);
            print_profile(ctx);
        }
        return 0;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "bench_model: %s\n", e.what());
        return 1;
    }
}
