// DDPM and DDIM reverse diffusion of ray bundles (sampler.hpp).
#include "model/diffusion/sampler.hpp"

#include "runtime/error.hpp"
#include "runtime/ops/elementwise.hpp"
#include "runtime/ops/rays.hpp"
#include "runtime/step_io.hpp"

#include <cmath>

namespace gcray::diffusion {

std::vector<int> sampler_timesteps(int T, const SamplerOptions& o) {
    if (o.start_t >= T)
        throw InvalidArgument("sampler: start_t " + std::to_string(o.start_t) +
                              " of T = " + std::to_string(T));
    const int top = o.start_t >= 0 ? o.start_t : T - 1;
    std::vector<int> ts;
    const int n =
        o.kind == SamplerKind::ddpm || o.steps <= 0 ? top + 1 : std::min(o.steps, top + 1);
    // One step is taken at the top (from noise: the network's R̂_0 at T-1, from the images
    // alone; it used to be taken at t = 0, where the network expects nearly clean rays).
    for (int i = 0; i < n; ++i) // evenly spaced from top down to 0, both ends included
        ts.push_back(
            n == 1 ? top
                   : static_cast<int>(std::lround(top * (1.0 - static_cast<double>(i) / (n - 1)))));
    return ts;
}

float NormalRng::next() {
    auto u64 = [this] {
        std::uint64_t z = (state_ += 0x9E3779B97F4A7C15ull);
        z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
        z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
        return z ^ (z >> 31);
    };
    const double u1 = 1.0 - static_cast<double>(u64() >> 11) * 0x1.0p-53;
    const double u2 = static_cast<double>(u64() >> 11) * 0x1.0p-53;
    return static_cast<float>(std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2));
}

void NormalRng::fill(std::vector<float>& out) {
    for (float& x : out)
        x = next();
}

std::vector<float> sample_rays(Context& ctx, net::GCRayNet& net, const net::BatchSize& s,
                               const SamplerOptions& o) {
    const Schedule& sch = net.schedule();
    const int T = sch.steps;
    const std::vector<int> ts = sampler_timesteps(T, o);
    const int rows = s.B * s.N * net.tokens_per_view();
    const long n = static_cast<long>(rows) * 7;
    const net::BatchTensors in = net.inputs(s);
    const Tensor R = net.rays_t(s);

    NormalRng rng(o.seed);
    std::vector<float> noise(static_cast<std::size_t>(n));
    rng.fill(noise); // drawn even with start_rays, so DDPM's later noise is the same stream
    StepIO io(ctx);
    if (o.start_t >= 0) {
        if (!o.start_rays || o.start_rays->size() != noise.size())
            throw InvalidArgument("sample_rays: start_t needs start_rays of " + std::to_string(n) +
                                  " floats");
        io.upload(R, *o.start_rays);
    } else {
        io.upload(R, noise);
    }
    net.encode(ctx, s);
    std::vector<std::int32_t> tv(static_cast<std::size_t>(s.B));
    for (std::size_t i = 0; i < ts.size(); ++i) {
        const int t = ts[i];
        std::fill(tv.begin(), tv.end(), t);
        io.upload(in.t, tv);
        const Tensor x0 = net.denoise(ctx, s);
        ops::ray_fixup(ctx, x0, x0, rows);
        if (i + 1 == ts.size()) {
            const std::size_t h = io.download(x0);
            io.wait();
            return io.result(h);
        }
        if (o.kind == SamplerKind::ddpm) {
            // R_{t-1} = c0 R̂_0 + ct R_t + sqrt(var) z.
            ops::axpby(ctx, R, static_cast<float>(sch.posterior_ct(t)), R,
                       static_cast<float>(sch.posterior_c0(t)), x0, n);
            const double var = sch.posterior_var(t);
            if (var > 0) {
                rng.fill(noise);
                io.upload(in.noise, noise);
                ops::axpby(ctx, R, 1.f, R, static_cast<float>(std::sqrt(var)), in.noise, n);
            }
        } else {
            // DDIM (eta = 0): R_t' = sqrt(abar_t') R̂_0 + sqrt(1 - abar_t') eps-hat with
            // eps-hat = (R_t - sqrt(abar_t) R̂_0) / sqrt(1 - abar_t).
            const int tn = ts[i + 1];
            const double a = sch.abar[static_cast<std::size_t>(t)],
                         an = sch.abar[static_cast<std::size_t>(tn)];
            const double cr = std::sqrt(1 - an) / std::sqrt(1 - a);
            const double cx = std::sqrt(an) - cr * std::sqrt(a);
            ops::axpby(ctx, R, static_cast<float>(cr), R, static_cast<float>(cx), x0, n);
        }
    }
    throw InvalidArgument("sample_rays: no timesteps");
}

} // namespace gcray::diffusion
