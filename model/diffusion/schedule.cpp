// The DDPM noise schedule (schedule.hpp).
#include "model/diffusion/schedule.hpp"

#include "runtime/error.hpp"

#include <cmath>

namespace gcray::diffusion {

Schedule linear_schedule(const net::DiffusionConfig& c) {
    if (c.steps < 2)
        throw InvalidArgument("diffusion: steps must be >= 2");
    Schedule s;
    s.steps = c.steps;
    const double b0 = c.beta_start, b1 = c.beta_end;
    double prod = 1;
    for (int t = 0; t < c.steps; ++t) {
        const double beta = b0 + (b1 - b0) * t / (c.steps - 1);
        prod *= 1 - beta;
        s.beta.push_back(beta);
        s.alpha.push_back(1 - beta);
        s.abar.push_back(prod);
    }
    return s;
}

double Schedule::posterior_c0(int t) const {
    const std::size_t i = static_cast<std::size_t>(t);
    return std::sqrt(abar_prev(t)) * beta[i] / (1 - abar[i]);
}

double Schedule::posterior_ct(int t) const {
    const std::size_t i = static_cast<std::size_t>(t);
    return std::sqrt(alpha[i]) * (1 - abar_prev(t)) / (1 - abar[i]);
}

double Schedule::posterior_var(int t) const {
    const std::size_t i = static_cast<std::size_t>(t);
    return (1 - abar_prev(t)) / (1 - abar[i]) * beta[i];
}

namespace {

template <class F>
std::vector<float> table(const Schedule& s, F f) {
    std::vector<float> out;
    for (double a : s.abar)
        out.push_back(static_cast<float>(f(a)));
    return out;
}

} // namespace

std::vector<float> Schedule::sqrt_abar() const {
    return table(*this, [](double a) { return std::sqrt(a); });
}
std::vector<float> Schedule::sqrt_one_minus_abar() const {
    return table(*this, [](double a) { return std::sqrt(1 - a); });
}
std::vector<float> Schedule::inv_sqrt_abar() const {
    return table(*this, [](double a) { return 1 / std::sqrt(a); });
}
std::vector<float> Schedule::eps_to_x0() const {
    return table(*this, [](double a) { return -std::sqrt(1 - a) / std::sqrt(a); });
}

} // namespace gcray::diffusion
