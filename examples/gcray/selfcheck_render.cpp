// Self-check of kernels/render.cl: a procedural scene (sphere tracing) and a small icosphere (BVH
// ray casting), two 32 x 32 views each, against the double-precision host references.
// Error: the fraction of pixels whose mask differs plus the 95th percentile of |depth error|
// over pixels hit in both renders (the marches may stop a step apart near grazing hits).
#include "examples/gcray/selfcheck.hpp"
#include "model/geometry/bvh.hpp"
#include "model/geometry/mesh_primitives.hpp"
#include "model/render/device_mesh.hpp"
#include "model/render/reference.hpp"
#include "model/render/reference_mesh.hpp"
#include "model/render/renderer.hpp"
#include "model/scenes/camera_sampling.hpp"
#include "model/scenes/procedural.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

namespace gcray::cli {
namespace {

double view_error(const render::Views& got, const render::Views& ref) {
    int mismatches = 0;
    std::vector<double> depth;
    for (std::size_t g = 0; g < got.pixels(); ++g) {
        const bool a = got.mask[g] > 0.5f, b = ref.mask[g] > 0.5f;
        if (a != b)
            ++mismatches;
        else if (a)
            depth.push_back(std::fabs(static_cast<double>(got.depth[g]) - ref.depth[g]));
    }
    std::sort(depth.begin(), depth.end());
    const double p95 =
        depth.empty()
            ? 0.0
            : depth[static_cast<std::size_t>(0.95 * static_cast<double>(depth.size() - 1))];
    return static_cast<double>(mismatches) / static_cast<double>(got.pixels()) + p95;
}

SelfCheckResult check_render(Context& ctx) {
    render::Renderer renderer(ctx);
    const auto cams = scenes::sample_cameras(5, 2, 32, 32);
    const auto object = scenes::ProceduralObject::generate(3);
    SelfCheckResult r;
    r.error = view_error(renderer.render(object, cams), render::render_reference(object, cams));
    const geom::TriangleMesh mesh = geom::icosphere(3, 0.8);
    const geom::Bvh bvh(mesh);
    const render::DeviceMesh dev_mesh(ctx, mesh, bvh);
    r.error = std::max(r.error, view_error(renderer.render(dev_mesh, cams),
                                           render::render_reference(mesh, bvh, cams)));
    r.tolerance = 1e-3;
    r.detail = "sdf seed 3 + icosphere(3); 2 views 32x32; mask mismatch fraction + p95 |depth|";
    return r;
}

const bool registered = register_selfcheck({"render", check_render});

} // namespace
} // namespace gcray::cli
