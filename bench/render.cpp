// bench_render: 64 x 64 views/s of the OpenCL renderer (kernels/render.cl) for procedural scenes
// (sphere tracing, one launch per scene of N views, including the scene and camera uploads) and
// for a ~100k-triangle mesh (BVH ray casting), beside the double-precision host references of the
// same algorithms (one thread) in the same run. Before anything is timed, every view the device
// renders is compared with the host reference's (the bounds of tests/model/test_render*.cpp:
// mask, depth, normal and colour agreement); a configuration that fails is reported as MISMATCH
// and not timed, and the program exits with 2. The host reference is held to the device in the
// same comparison (two independent implementations), and its timed runs must reproduce the
// checked images bit for bit.
#include "bench/support/bench_util.hpp"
#include "model/geometry/bvh.hpp"
#include "model/render/device_mesh.hpp"
#include "model/render/reference.hpp"
#include "model/render/reference_mesh.hpp"
#include "model/render/renderer.hpp"
#include "model/scenes/camera_sampling.hpp"
#include "model/scenes/procedural.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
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

// How far a device render is from the host reference, with the bounds it must meet.
struct RenderCheck {
    int hits = 0, mask_mismatches = 0, non_finite = 0;
    double depth_q = 0, depth_max = 0, normal_q_deg = 0, rgb_q = 0, rgb_q99 = 0;
    bool ok = true;
    std::string text;
};

double quantile(std::vector<double> v, double q) {
    if (v.empty())
        return 0;
    std::sort(v.begin(), v.end());
    return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}

// Bounds on the agreement of a float device render with the double reference.
struct RenderBounds {
    double q;          // quantile of the per-pixel errors held to the bounds below
    double depth_q;    // that quantile of |depth - ref| over pixels hit in both
    double depth_max;  // the largest depth error: a wrong (not nearest) hit exceeds it
    double normal_deg; // that quantile of the normal angle error
    double rgb_q;      // that quantile of the colour error, every agreeing pixel
    double rgb_q99;    // the 99th percentile of the colour error (albedo seams flip a few pixels)
};
// Sphere tracing: both marches stop within hit_epsilon, one step apart at most (test_render.cpp).
constexpr RenderBounds kProceduralBounds{0.95, 1e-5, 1e-3, 0.05, 1e-4, 0.01};
// Ray casting: float Moller-Trumbore agrees to ~1e-6 (test_render_mesh.cpp).
constexpr RenderBounds kMeshBounds{0.99, 1e-5, 1e-3, 0.01, 1e-5, 1e-5};

// Compares views [0, dev.count) of dev with the same views of ref.
RenderCheck check_render(const render::Views& dev, const render::Views& ref,
                         const RenderBounds& b) {
    RenderCheck c;
    std::vector<double> depth, normal, rgb;
    for (std::size_t g = 0; g < dev.pixels(); ++g) {
        bool finite = std::isfinite(dev.mask[g]) && std::isfinite(dev.depth[g]);
        for (std::size_t k = 0; k < 3; ++k)
            finite =
                finite && std::isfinite(dev.rgb[3 * g + k]) && std::isfinite(dev.normal[3 * g + k]);
        if (!finite) {
            ++c.non_finite;
            continue;
        }
        if ((dev.mask[g] > 0.5f) != (ref.mask[g] > 0.5f)) {
            ++c.mask_mismatches;
            continue;
        }
        double e = 0;
        for (std::size_t k = 0; k < 3; ++k)
            e = std::max(e, std::fabs(double(dev.rgb[3 * g + k]) - ref.rgb[3 * g + k]));
        rgb.push_back(e);
        if (dev.mask[g] < 0.5f)
            continue;
        ++c.hits;
        depth.push_back(std::fabs(double(dev.depth[g]) - ref.depth[g]));
        double dot = 0, na = 0, nb = 0;
        for (std::size_t k = 0; k < 3; ++k) {
            dot += double(dev.normal[3 * g + k]) * ref.normal[3 * g + k];
            na += double(dev.normal[3 * g + k]) * dev.normal[3 * g + k];
            nb += double(ref.normal[3 * g + k]) * ref.normal[3 * g + k];
        }
        const double cosine = std::clamp(dot / std::sqrt(std::max(na * nb, 1e-300)), -1.0, 1.0);
        normal.push_back(std::acos(cosine) * 180.0 / M_PI);
    }
    c.depth_q = quantile(depth, b.q);
    c.depth_max = depth.empty() ? 0 : *std::max_element(depth.begin(), depth.end());
    c.normal_q_deg = quantile(normal, b.q);
    c.rgb_q = quantile(rgb, b.q);
    c.rgb_q99 = quantile(rgb, 0.99);
    // Rays that graze a surface within hit_epsilon may hit in one precision only: 0.5% of hits.
    const int allowed_mismatches = c.hits / 200 + 2;
    c.ok = c.non_finite == 0 && c.mask_mismatches <= allowed_mismatches && c.hits > 0 &&
           c.depth_q <= b.depth_q && c.depth_max <= b.depth_max && c.normal_q_deg <= b.normal_deg &&
           c.rgb_q <= b.rgb_q && c.rgb_q99 <= b.rgb_q99;
    char buf[320];
    std::snprintf(buf, sizeof(buf),
                  "hits %d, mask mismatches %d (<= %d), non-finite %d, depth q%.0f %.1e (<= %.0e) "
                  "max %.1e (<= %.0e), normal q%.0f %.3f deg (<= %.2f), rgb q%.0f %.1e (<= %.0e)",
                  c.hits, c.mask_mismatches, allowed_mismatches, c.non_finite, 100 * b.q, c.depth_q,
                  b.depth_q, c.depth_max, b.depth_max, 100 * b.q, c.normal_q_deg, b.normal_deg,
                  100 * b.q, c.rgb_q, b.rgb_q);
    c.text = buf;
    if (b.q < 0.99) {
        std::snprintf(buf, sizeof(buf), " q99 %.1e (<= %.0e)", c.rgb_q99, b.rgb_q99);
        c.text += buf;
    }
    return c;
}

// The first `views` views of v.
render::Views first_views(const render::Views& v, int views) {
    render::Views out;
    out.resize(views, v.width, v.height);
    const std::size_t px = out.pixels();
    std::copy_n(v.rgb.begin(), 3 * px, out.rgb.begin());
    std::copy_n(v.normal.begin(), 3 * px, out.normal.begin());
    std::copy_n(v.mask.begin(), px, out.mask.begin());
    std::copy_n(v.depth.begin(), px, out.depth.begin());
    return out;
}

bool bit_identical(const render::Views& a, const render::Views& b) {
    auto same = [](const std::vector<float>& x, const std::vector<float>& y) {
        return x.size() == y.size() &&
               (x.empty() || std::memcmp(x.data(), y.data(), x.size() * sizeof(float)) == 0);
    };
    return same(a.rgb, b.rgb) && same(a.mask, b.mask) && same(a.depth, b.depth) &&
           same(a.normal, b.normal);
}

void report(Csv& csv, const std::string& what, const std::string& impl, int views, double ms,
            double others) {
    const double per_s = views / (ms * 1e-3);
    std::printf("  %-34s %-10s %6d views  %9.3f ms  %9.1f views/s  (others %.0f%% CPU)\n",
                what.c_str(), impl.c_str(), views, ms, per_s, others);
    csv.row({what, impl, std::to_string(views), fmt(ms), fmt(per_s, 1), fmt(others, 0), "1"});
}

void report_mismatch(Csv& csv, const std::string& what, const std::string& impl, int views,
                     const std::string& why) {
    std::printf("  %-34s %-10s %6d views  MISMATCH, not timed: %s\n", what.c_str(), impl.c_str(),
                views, why.c_str());
    csv.row({what, impl, std::to_string(views), "", "", "", "0"});
}

int run(const BenchOptions& opt) {
    Context ctx(opt.device);
    print_banner(ctx, "bench_render");
    Csv csv(opt.csv, "case,impl,views,ms,views_per_s,others_cpu_percent,verified");
    render::Renderer renderer(ctx);
    const int size = 64;
    int mismatches = 0;

    // Procedural scenes: one launch per scene of `views` cameras.
    const int scenes = opt.quick ? 4 : 16;
    std::vector<scenes::ProceduralObject> objects;
    std::vector<std::vector<geom::Camera>> rigs;
    for (int s = 0; s < scenes; ++s) {
        objects.push_back(scenes::ProceduralObject::generate(1000 + static_cast<unsigned>(s)));
        rigs.push_back(scenes::sample_cameras(2000 + static_cast<unsigned>(s), 8, size, size));
    }
    std::printf("procedural scenes (%d scenes, 64x64, default settings):\n", scenes);
    // The reference of every scene the device renders, before anything is timed.
    std::vector<render::Views> refs;
    for (int s = 0; s < scenes; ++s)
        refs.push_back(render::render_reference(objects[static_cast<std::size_t>(s)],
                                                rigs[static_cast<std::size_t>(s)]));
    bool host_ok = true; // the host reference agrees with the device on every scene
    for (int views : {2, 8}) {
        std::vector<std::vector<geom::Camera>> cams;
        for (const auto& r : rigs)
            cams.emplace_back(r.begin(), r.begin() + views);
        const std::string what = "procedural " + std::to_string(views) + " views/launch";
        RenderCheck worst;
        bool ok = true;
        int hits = 0;
        for (int s = 0; s < scenes && ok; ++s) {
            const auto i = static_cast<std::size_t>(s);
            const RenderCheck c = check_render(renderer.render(objects[i], cams[i]),
                                               first_views(refs[i], views), kProceduralBounds);
            hits += c.hits;
            if (!c.ok) {
                ok = false;
                worst = c;
                worst.text = "scene " + std::to_string(s) + ": " + c.text;
            } else if (s == 0 || c.depth_q > worst.depth_q) {
                worst = c;
            }
        }
        if (!ok) {
            ++mismatches;
            host_ok = false;
            report_mismatch(csv, what, "opencl", scenes * views, worst.text);
            continue;
        }
        std::printf("  check vs host f64, %d scenes: ok, %d hits; worst scene %s\n", scenes, hits,
                    worst.text.c_str());
        const CpuSnapshot a = cpu_snapshot();
        const Timing t = time_device(
            ctx,
            [&] {
                for (int s = 0; s < scenes; ++s)
                    renderer.render_device(objects[static_cast<std::size_t>(s)],
                                           cams[static_cast<std::size_t>(s)]);
            },
            opt.warmup, opt.reps);
        report(csv, what, "opencl", scenes * views, t.median_ms, others_percent(a, cpu_snapshot()));
    }
    if (!host_ok) {
        ++mismatches;
        report_mismatch(csv, "procedural 8 views", "host-f64", (opt.quick ? 1 : 4) * 8,
                        "disagrees with the device (see above)");
    } else {
        const int host_scenes = opt.quick ? 1 : 4;
        bool same = true; // each timed run reproduces the checked images
        const CpuSnapshot a = cpu_snapshot();
        const Timing t = time_host(
            [&] {
                for (int s = 0; s < host_scenes; ++s) {
                    const auto i = static_cast<std::size_t>(s);
                    same = bit_identical(render::render_reference(objects[i], rigs[i]), refs[i]) &&
                           same;
                }
            },
            0, opt.quick ? 1 : 3);
        const double others = others_percent(a, cpu_snapshot());
        if (!same) {
            ++mismatches;
            report_mismatch(csv, "procedural 8 views", "host-f64", host_scenes * 8,
                            "timed runs differ from the checked images");
        } else {
            report(csv, "procedural 8 views", "host-f64", host_scenes * 8, t.median_ms, others);
        }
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
    const render::Views mesh_ref = render::render_reference(mesh, bvh, mesh_cams);
    const RenderCheck mesh_check =
        check_render(renderer.render(dev_mesh, mesh_cams), mesh_ref, kMeshBounds);
    if (!mesh_check.ok) {
        ++mismatches;
        report_mismatch(csv, "mesh 100k 8 views/launch", "opencl", batches * 8, mesh_check.text);
        report_mismatch(csv, "mesh 100k 8 views", "host-f64", 8,
                        "disagrees with the device (see above)");
        return mismatches;
    }
    std::printf("  check vs host f64: ok, %s\n", mesh_check.text.c_str());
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
        bool same = true;
        const CpuSnapshot a = cpu_snapshot();
        const Timing t = time_host(
            [&] {
                same =
                    bit_identical(render::render_reference(mesh, bvh, mesh_cams), mesh_ref) && same;
            },
            0, opt.quick ? 1 : 3);
        const double others = others_percent(a, cpu_snapshot());
        if (!same) {
            ++mismatches;
            report_mismatch(csv, "mesh 100k 8 views", "host-f64", 8,
                            "timed runs differ from the checked images");
        } else {
            report(csv, "mesh 100k 8 views", "host-f64", 8, t.median_ms, others);
        }
    }
    return mismatches;
}

} // namespace

int main(int argc, char** argv) {
    const BenchOptions opt = parse_options(argc, argv, kUsage);
    try {
        const int mismatches = run(opt);
        if (mismatches > 0) {
            std::fprintf(stderr,
                         "bench_render: %d configuration(s) failed the check and were not "
                         "timed\n",
                         mismatches);
            return 2;
        }
    } catch (const Error& e) {
        std::fprintf(stderr, "bench_render: %s\n", e.what());
        return 3;
    }
    return 0;
}
