// bench_launch: the host-side cost of one kernel launch and the device-side gap between
// back-to-back small kernels. Batches of small launches (a 4-argument-tensor elementwise kernel
// over 64 floats, as a layer of a tiny model would issue) are enqueued without waiting; the host
// time per launch is timed three ways side by side: Context::launch (argument binding with
// checks + enqueue), the op (ops::axpby: kernel lookup by name, size checks, launch), and the
// bare OpenCL C API (clSetKernelArg x8 + clEnqueueNDRangeKernel on the same kernel), the floor
// any wrapper can reach on this driver. With profiling on, the gap between one kernel's end and
// the next one's start says how small a layer may be before the device idles between kernels.
#include "bench/support/bench_util.hpp"
#include "runtime/ops/elementwise.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <vector>

using namespace gcray;

namespace {

const char* kUsage = "usage: bench_launch [--launches N (default 1500)] [--elements E (default "
                     "64)] [common options]\n";

double now_us() {
    return std::chrono::duration<double, std::micro>(
               std::chrono::steady_clock::now().time_since_epoch())
        .count();
}

} // namespace

int main(int argc, char** argv) {
    bench::BenchOptions opt = bench::parse_options(argc, argv, kUsage);
    int launches = 1500, elements = 64;
    for (std::size_t i = 0; i + 1 < opt.rest.size(); i += 2) {
        if (opt.rest[i] == "--launches")
            launches = std::max(1, std::atoi(opt.rest[i + 1].c_str()));
        else if (opt.rest[i] == "--elements")
            elements = std::max(1, std::atoi(opt.rest[i + 1].c_str()));
    }
    Context ctx(opt.device);
    bench::print_banner(ctx, "launch overhead: host cost per launch, device gap between kernels");
    std::printf("# %d launches per batch of axpby_f32 over %d floats; median of %d batches\n",
                launches, elements, opt.reps);

    Tensor out = ctx.tensor({elements}), a = ctx.tensor({elements}), b = ctx.tensor({elements});
    ctx.write(a, bench::random_floats(elements, 1));
    ctx.write(b, bench::random_floats(elements, 2));
    const Kernel& k = ctx.kernel("elementwise", "axpby_f32");
    // The local size the op itself uses, so the three paths launch the same work.
    const std::size_t local = ops::elementwise_local_size(ctx.device());
    const float alpha = 0.5f, beta = 0.25f;

    // Correctness before timing: one launch of each path must give alpha a + beta b.
    const std::vector<float> ha = ctx.read<float>(a), hb = ctx.read<float>(b);
    auto check = [&](const char* what) {
        const std::vector<float> got = ctx.read<float>(out);
        for (int i = 0; i < elements; ++i)
            if (std::fabs(got[i] - (alpha * ha[i] + beta * hb[i])) > 1e-6f) {
                std::fprintf(stderr, "bench_launch: %s gave a wrong result at %d\n", what, i);
                std::exit(1);
            }
        ctx.write(out, std::vector<float>(elements, 0.f));
    };
    ctx.launch(k, Range(elements), Range(local), out, a, b, alpha, beta, elements);
    check("Context::launch");
    ops::axpby(ctx, out, alpha, a, beta, b);
    check("ops::axpby");
    const cl_kernel raw = k.handle();
    const cl_command_queue queue = ctx.queue()();
    const cl_mem mo = out.mem(), ma = a.mem(), mb = b.mem();
    const cl_uint zero = 0;
    const std::size_t global = (static_cast<std::size_t>(elements) + local - 1) / local * local;
    auto raw_launch = [&] {
        clSetKernelArg(raw, 0, sizeof(cl_mem), &mo);
        clSetKernelArg(raw, 1, sizeof(cl_uint), &zero);
        clSetKernelArg(raw, 2, sizeof(cl_mem), &ma);
        clSetKernelArg(raw, 3, sizeof(cl_uint), &zero);
        clSetKernelArg(raw, 4, sizeof(cl_mem), &mb);
        clSetKernelArg(raw, 5, sizeof(cl_uint), &zero);
        clSetKernelArg(raw, 6, sizeof(float), &alpha);
        clSetKernelArg(raw, 7, sizeof(float), &beta);
        clSetKernelArg(raw, 8, sizeof(int), &elements);
        clEnqueueNDRangeKernel(queue, raw, 1, nullptr, &global, &local, 0, nullptr, nullptr);
    };
    raw_launch();
    check("the raw C API");
    struct Path {
        const char* name;
        std::function<void()> one;
    };
    const std::vector<Path> paths = {
        {"raw OpenCL C API", raw_launch},
        {"Context::launch",
         [&] { ctx.launch(k, Range(elements), Range(local), out, a, b, alpha, beta, elements); }},
        {"ops::axpby", [&] { ops::axpby(ctx, out, alpha, a, beta, b); }},
    };
    bench::Csv csv(opt.csv, "path,launches,host_us_per_launch_median,host_us_min,others_pct");
    std::printf("\n%-20s %14s %10s %10s %8s\n", "path", "host us/launch", "min", "max", "others");
    std::vector<double> medians;
    for (const Path& p : paths) {
        std::vector<double> per;
        const bench::CpuSnapshot s0 = bench::cpu_snapshot();
        for (int r = 0; r < opt.warmup + opt.reps; ++r) {
            ctx.finish();
            const double t0 = now_us();
            for (int i = 0; i < launches; ++i)
                p.one();
            const double t1 = now_us();
            ctx.finish();
            if (r >= opt.warmup)
                per.push_back((t1 - t0) / launches);
        }
        const double others = bench::others_percent(s0, bench::cpu_snapshot());
        std::sort(per.begin(), per.end());
        const double med = bench::median(per);
        medians.push_back(med);
        std::printf("%-20s %14.2f %10.2f %10.2f %7.0f%%\n", p.name, med, per.front(), per.back(),
                    others);
        csv.row({p.name, std::to_string(launches), bench::fmt(med), bench::fmt(per.front()),
                 bench::fmt(others, 1)});
    }
    std::printf("ratios: Context::launch / raw = %.2f, ops::axpby / raw = %.2f\n",
                medians[1] / medians[0], medians[2] / medians[0]);

    // Device side: back-to-back launches with events, gap = next start - previous end.
    ctx.profiler().clear();
    ctx.profiler().set_enabled(true);
    for (int i = 0; i < launches; ++i)
        ctx.launch(k, Range(elements), Range(local), out, a, b, alpha, beta, elements);
    ctx.finish();
    ctx.profiler().collect();
    ctx.profiler().set_enabled(false);
    const std::vector<KernelTiming>& t = ctx.profiler().timings();
    std::vector<double> gaps, durations, queued;
    for (std::size_t i = 0; i < t.size(); ++i) {
        durations.push_back(static_cast<double>(t[i].end_ns - t[i].start_ns) * 1e-3);
        if (i > 0 && t[i].start_ns >= t[i - 1].end_ns)
            gaps.push_back(static_cast<double>(t[i].start_ns - t[i - 1].end_ns) * 1e-3);
    }
    std::sort(gaps.begin(), gaps.end());
    std::printf("\ndevice (profiled, %zu launches): kernel median %.2f us; gap between kernels "
                "median %.2f us, p10 %.2f us, p90 %.2f us\n",
                t.size(), bench::median(durations), bench::median(gaps),
                gaps.empty() ? 0.0 : gaps[gaps.size() / 10],
                gaps.empty() ? 0.0 : gaps[gaps.size() * 9 / 10]);
    return 0;
}
