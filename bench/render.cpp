// bench_render: 64 x 64 views/s of the OpenCL renderer (kernels/render.cl) for procedural scenes
// (sphere tracing, one launch per scene of N views, including the scene and camera uploads) and
// for a ~100k-triangle mesh (BVH ray casting), beside the double-precision host references of the
// same algorithms (one thread) in the same run.
#include "bench/support/bench_util.hpp"
#include "model/geometry/bvh.hpp"
#include "model/render/device_mesh.hpp"
#include "model/render/reference.hpp"
#include "model/render/reference_mesh.hpp"
#include "model/render/renderer.hpp"
#include "model/scenes/camera_sampling.hpp"
#include "model/scenes/procedural.hpp"

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

using namespace gcray;
using namespace gcray::bench;

namespace {

const char* const kUsage =
    "bench_render: renderer views/s (procedural sphere tracing, 100k-triangle mesh) vs host\n"
    "usage: bench_render [--device SEL] [--quick] [--csv FILE] [--reps N] [--warmup N]\n";

// A sphere with radial bumps, stacks * slices * 2 - 2 * slices triangles (~100k for 224 x 224),
// normalised to radius <= 1: a closed, non-convex-ish stand-in for a scanned mesh.
geom::TriangleMesh bumpy_sphere(int stacks, int slices) {
    geom::TriangleMesh m;
    auto radius = [](double th, double ph) {
        return 0.8 * (1.0 + 0.12 * std::sin(6 * th) * std::cos(5 * ph) +
                      0.05 * std::sin(17 * ph + 3 * th));
    };
    m.vertices.emplace_back(0, 0, radius(0, 0));
    for (int i = 1; i < stacks; ++i)
        for (int j = 0; j < slices; ++j) {
            const double th = M_PI * i / stacks, ph = 2 * M_PI * j / slices, r = radius(th, ph);
            m.vertices.emplace_back(r * std::sin(th) * std::cos(ph),
                                    r * std::sin(th) * std::sin(ph), r * std::cos(th));
        }
    m.vertices.emplace_back(0, 0, -radius(M_PI, 0));
    const int south = static_cast<int>(m.vertices.size()) - 1;
    const auto id = [&](int i, int j) { return 1 + (i - 1) * slices + (j % slices); };
    for (int j = 0; j < slices; ++j) {
        m.faces.push_back({0, id(1, j), id(1, j + 1)});
        m.faces.push_back({south, id(stacks - 1, j + 1), id(stacks - 1, j)});
    }
    for (int i = 1; i < stacks - 1; ++i)
        for (int j = 0; j < slices; ++j) {
            m.faces.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
            m.faces.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
        }
    return m;
}

void report(Csv& csv, const std::string& what, const std::string& impl, int views, double ms,
            double others) {
    const double per_s = views / (ms * 1e-3);
    std::printf("  %-34s %-10s %6d views  %9.3f ms  %9.1f views/s  (others %.0f%% CPU)\n",
                what.c_str(), impl.c_str(), views, ms, per_s, others);
    csv.row({what, impl, std::to_string(views), fmt(ms), fmt(per_s, 1), fmt(others, 0)});
}

} // namespace

int main(int argc, char** argv) {
    const BenchOptions opt = parse_options(argc, argv, kUsage);
    Context ctx(opt.device);
    print_banner(ctx, "bench_render");
    Csv csv(opt.csv, "case,impl,views,ms,views_per_s,others_cpu_percent");
    render::Renderer renderer(ctx);
    const int size = 64;

    // Procedural scenes: one launch per scene of `views` cameras.
    const int scenes = opt.quick ? 4 : 16;
    std::vector<scenes::ProceduralObject> objects;
    std::vector<std::vector<geom::Camera>> rigs;
    for (int s = 0; s < scenes; ++s) {
        objects.push_back(scenes::ProceduralObject::generate(1000 + static_cast<unsigned>(s)));
        rigs.push_back(scenes::sample_cameras(2000 + static_cast<unsigned>(s), 8, size, size));
    }
    std::printf("procedural scenes (%d scenes, 64x64, default settings):\n", scenes);
    for (int views : {2, 8}) {
        std::vector<std::vector<geom::Camera>> cams;
        for (const auto& r : rigs)
            cams.emplace_back(r.begin(), r.begin() + views);
        const CpuSnapshot a = cpu_snapshot();
        const Timing t = time_device(
            ctx,
            [&] {
                for (int s = 0; s < scenes; ++s)
                    renderer.render_device(objects[static_cast<std::size_t>(s)],
                                           cams[static_cast<std::size_t>(s)]);
            },
            opt.warmup, opt.reps);
        report(csv, "procedural " + std::to_string(views) + " views/launch", "opencl",
               scenes * views, t.median_ms, others_percent(a, cpu_snapshot()));
    }
    {
        const int host_scenes = opt.quick ? 1 : 4;
        const CpuSnapshot a = cpu_snapshot();
        const Timing t = time_host(
            [&] {
                for (int s = 0; s < host_scenes; ++s)
                    render::render_reference(objects[static_cast<std::size_t>(s)],
                                             rigs[static_cast<std::size_t>(s)]);
            },
            0, opt.quick ? 1 : 3);
        report(csv, "procedural 8 views", "host-f64", host_scenes * 8, t.median_ms,
               others_percent(a, cpu_snapshot()));
    }

    // A ~100k-triangle mesh.
    const geom::TriangleMesh mesh = bumpy_sphere(224, 224);
    const Timing build = time_host([&] { geom::Bvh b(mesh); }, 0, 1);
    const geom::Bvh bvh(mesh);
    const Timing upload = time_host([&] { render::DeviceMesh d(ctx, mesh, bvh); }, 0, 1);
    const render::DeviceMesh dev_mesh(ctx, mesh, bvh);
    std::printf("mesh: %zu triangles, BVH %zu nodes depth %d (build %.1f ms, flatten+upload %.1f "
                "ms):\n",
                mesh.faces.size(), bvh.nodes().size(), bvh.depth(), build.median_ms,
                upload.median_ms);
    const auto mesh_cams = scenes::sample_cameras(77, 8, size, size);
    const int batches = opt.quick ? 2 : 8;
    {
        const CpuSnapshot a = cpu_snapshot();
        const Timing t = time_device(
            ctx,
            [&] {
                for (int b = 0; b < batches; ++b)
                    renderer.render_device(dev_mesh, mesh_cams);
            },
            opt.warmup, opt.reps);
        report(csv, "mesh 100k 8 views/launch", "opencl", batches * 8, t.median_ms,
               others_percent(a, cpu_snapshot()));
    }
    {
        const CpuSnapshot a = cpu_snapshot();
        const Timing t = time_host([&] { render::render_reference(mesh, bvh, mesh_cams); }, 0,
                                   opt.quick ? 1 : 3);
        report(csv, "mesh 100k 8 views", "host-f64", 8, t.median_ms,
               others_percent(a, cpu_snapshot()));
    }
    return 0;
}
