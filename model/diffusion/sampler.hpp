// Reverse diffusion of the rays of all N views of B scenes (DESIGN.md §1, §5): the encoder and
// triplane head once, then per step the SDF conditioning at the current rays' endpoints, the
// denoiser's R̂_0 and an update. DDPM ancestral steps (all T) or deterministic DDIM steps
// (eta = 0) over a subsequence of the T steps, for fast inference.
//
// The ray fix-up (unit directions, moments orthogonal to them) is applied to R̂_0 at every step
// before it enters the update, and to the returned rays: the ray manifold's analogue of DDPM's
// clipping of the x0 estimate to the data range. The noisy iterate R_t itself is left as the
// Gaussian process it is.
#pragma once

#include "model/net/gcray_net.hpp"

#include <cstdint>
#include <string>
#include <vector>

namespace gcray::diffusion {

enum class SamplerKind { ddpm, ddim };

struct SamplerOptions {
    SamplerKind kind = SamplerKind::ddpm;
    int steps = 0;          // DDIM: number of steps (0 = all T); DDPM always takes T steps
    std::uint64_t seed = 0; // R_T and the ancestral noise
    // Diagnostics (gcray train --diagnose): start at timestep start_t from the given rays
    // R_{start_t} [B M, 7] instead of at T-1 from the seed's noise, e.g. ground truth noised to
    // start_t, to see how much of the pose the network recovers from there. DDPM then takes
    // start_t + 1 steps; DDIM `steps` from start_t (1: the network's one-step R̂_0). -1: off.
    int start_t = -1;
    const std::vector<float>* start_rays = nullptr;
};

// The timesteps a sampler visits, from T-1 (or start_t) down to 0 (DDIM: `steps` of them,
// evenly spaced; one step is taken at T-1 or start_t). Throws InvalidArgument for start_t >= T.
std::vector<int> sampler_timesteps(int T, const SamplerOptions& o);

// Seeded standard normal numbers, fixed by this file (SplitMix64 + Box-Muller), with a state that
// can be saved and restored.
class NormalRng {
  public:
    explicit NormalRng(std::uint64_t seed) : state_(seed) {}
    float next();
    void fill(std::vector<float>& out);
    std::uint64_t state() const { return state_; }
    void set_state(std::uint64_t s) { state_ = s; }

  private:
    std::uint64_t state_;
};

// Samples rays for the images already in net.inputs(s).images (s.Q, s.E unused). Returns the
// final rays [B M, 7] on the host. Enqueues everything, waits once at the end.
std::vector<float> sample_rays(Context& ctx, net::GCRayNet& net, const net::BatchSize& s,
                               const SamplerOptions& options);

} // namespace gcray::diffusion
