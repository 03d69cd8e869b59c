// Pieces both host references share: the checks and sizing of the output, and writing one pixel.
#pragma once

#include "model/render/views.hpp"

#include <Eigen/Core>

#include <cstddef>
#include <vector>

namespace gcray::render::detail {

inline void store_pixel(Views& v, std::size_t g, bool hit, double z, const Eigen::Vector3d& n,
                        const Eigen::Vector3d& albedo, const Lighting& lighting) {
    const Eigen::Vector3d colour = hit ? shade(albedo, n, lighting) : lighting.background;
    for (std::size_t k = 0; k < 3; ++k) {
        v.rgb[3 * g + k] = static_cast<float>(colour[static_cast<int>(k)]);
        v.normal[3 * g + k] = hit ? static_cast<float>(n[static_cast<int>(k)]) : 0.f;
    }
    v.mask[g] = hit ? 1.f : 0.f;
    v.depth[g] = hit ? static_cast<float>(z) : 0.f;
}

// Checks what pack_cameras checks and sizes the views.
inline Views start_views(const std::vector<geom::Camera>& cameras, const RenderSettings& settings) {
    settings.validate();
    pack_cameras(cameras);
    Views v;
    v.resize(static_cast<int>(cameras.size()), cameras[0].width, cameras[0].height);
    return v;
}

} // namespace gcray::render::detail
