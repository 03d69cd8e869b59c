// configs/tiny.toml as code, for the network tests that should not depend on the TOML reader
// (test_config checks that the file and this agree).
#pragma once

#include "model/net/config.hpp"

namespace gcray::test {

inline net::ModelConfig tiny_config() {
    net::ModelConfig c;
    c.name = "tiny";
    c.image_size = 16;
    c.patch = 8;
    c.max_views = 3;
    c.encoder = {32, 1, 2, 0};
    c.triplane.width = 32;
    c.triplane.query_res = 2;
    c.triplane.cross_blocks = 1;
    c.triplane.self_blocks = 1;
    c.triplane.mlp_ratio = 2;
    c.triplane.channels = 4;
    c.triplane.resolution = 5;
    c.triplane.bound = 1.5f;
    c.sdf.hidden = 8;
    c.sdf.layers = 2;
    c.sdf.beta = 10.f;
    c.sdf.reduce = "concat";
    c.denoiser.width = 32;
    c.denoiser.depth = 2;
    c.denoiser.mlp_ratio = 2;
    return c;
}

} // namespace gcray::test
