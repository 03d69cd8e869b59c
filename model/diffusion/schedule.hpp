// The DDPM noise schedule (DESIGN.md §1, docs/model.md "Diffusion"): T linear betas, alpha = 1 -
// beta, abar the cumulative product, all in double; the per-step coefficients the kernels read are
// rounded to f32 once, from the double values.
#pragma once

#include "model/net/config.hpp"

#include <vector>

namespace gcray::diffusion {

struct Schedule {
    int steps = 0;
    std::vector<double> beta, alpha, abar;

    // abar_{t-1}, with abar_{-1} = 1.
    double abar_prev(int t) const { return t > 0 ? abar[static_cast<std::size_t>(t) - 1] : 1.0; }
    // q(R_{t-1} | R_t, R_0) = N(c0 R_0 + ct R_t, var): the DDPM posterior.
    double posterior_c0(int t) const;
    double posterior_ct(int t) const;
    double posterior_var(int t) const;

    // [T] f32 tables for the device, from the double values.
    std::vector<float> sqrt_abar() const;           // sqrt(abar_t)
    std::vector<float> sqrt_one_minus_abar() const; // sqrt(1 - abar_t)
    std::vector<float> inv_sqrt_abar() const;       // 1 / sqrt(abar_t)
    std::vector<float> eps_to_x0() const;           // -sqrt(1 - abar_t) / sqrt(abar_t)
};

// beta_t = beta_start + (beta_end - beta_start) t / (T - 1), t = 0..T-1 (the config's f32 values
// widened to double first, as the PyTorch reference does).
Schedule linear_schedule(const net::DiffusionConfig& c);

} // namespace gcray::diffusion
