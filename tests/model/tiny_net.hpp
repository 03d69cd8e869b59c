// Moves every parameter of an initialised network by up to +-0.1: the initialisation zeroes the
// denoiser's adaLN and final layer (adaLN-Zero) and every bias, so the sampler's updates would not
// depend on the network; tests of what runs on the network's outputs want outputs that vary.
#pragma once

#include "model/net/gcray_net.hpp"
#include "tests/support/test_context.hpp"

#include <cstdint>
#include <vector>

namespace gcray::test {

inline void perturb_parameters(Context& ctx, net::GCRayNet& net, std::uint32_t seed) {
    std::vector<float> p = ctx.read<float>(net.store().params_flat());
    const std::vector<float> r = random_floats(p.size(), seed, -0.1f, 0.1f);
    for (std::size_t i = 0; i < p.size(); ++i)
        p[i] += r[i];
    ctx.write(net.store().params_flat(), p);
}

} // namespace gcray::test
