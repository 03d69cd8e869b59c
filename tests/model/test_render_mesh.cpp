// BVH ray casting of triangle meshes (kernels/render.cl render_mesh) against the double host
// reference (square images, and odd sizes whose pixel counts are not multiples of the work-group
// with sentinel guards after every output), against the analytic SDF sphere (across the two
// paths), and argument checks.
#include "model/geometry/mesh_primitives.hpp"
#include "model/render/device_mesh.hpp"
#include "model/render/reference.hpp"
#include "model/render/reference_mesh.hpp"
#include "model/render/renderer.hpp"
#include "tests/model/test_render_fixtures.hpp"
#include "tests/support/test_context.hpp"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <string>
#include <vector>

namespace {

using gcray::InvalidArgument;
using gcray::geom::Bvh;
using gcray::geom::TriangleMesh;
using gcray::render::DeviceMesh;
using gcray::render::Renderer;
using gcray::render::RenderSettings;
using gcray::render::Views;
using namespace gcray::render::testing;

// A non-convex test mesh: a sphere with two boxes sticking out of it (overlapping shells, so
// nearest-hit order matters).
TriangleMesh lumpy_mesh() {
    TriangleMesh m = gcray::geom::icosphere(3, 0.5);
    auto add = [&m](const TriangleMesh& part) {
        const int base = static_cast<int>(m.vertices.size());
        m.vertices.insert(m.vertices.end(), part.vertices.begin(), part.vertices.end());
        for (const Eigen::Vector3i& f : part.faces)
            m.faces.push_back(f + Eigen::Vector3i::Constant(base));
    };
    add(gcray::geom::box_mesh({0.2, 0.6, 0.2}, {0.4, 0.0, 0.0}));
    add(gcray::geom::box_mesh({0.1, 0.1, 0.7}, {-0.3, 0.2, 0.1}));
    return m;
}

TEST(RenderMesh, MatchesHostReference) {
    auto& ctx = gcray::test::context();
    Renderer renderer(ctx);
    const TriangleMesh mesh = lumpy_mesh();
    const Bvh bvh(mesh);
    const DeviceMesh dev_mesh(ctx, mesh, bvh);
    const auto cams = random_cameras(4, 48, 11);
    for (bool smooth : {true, false}) {
        RenderSettings s;
        s.smooth_normals = smooth;
        const Views dev = renderer.render(dev_mesh, cams, s);
        const Views ref = gcray::render::render_reference(mesh, bvh, cams, s);
        const Diff d = compare(dev, ref);
        std::printf("smooth %d: hits %d, mask mismatches %d, depth max %.2e, normal max %.4f deg, "
                    "rgb max %.2e\n",
                    smooth ? 1 : 0, d.both_hit, d.mask_mismatches, d.max_depth, d.max_normal_deg,
                    d.max_rgb);
        EXPECT_GT(d.both_hit, 2000);
        // A ray through a shared edge or a silhouette edge may miss in one precision only.
        EXPECT_LE(d.mask_mismatches, 8);
        // Float Moller-Trumbore at t ~ 2.5: |dt| ~ 1e-6 relative to the triangle sizes; a ray
        // near an edge where two overlapping shells cross may pick the other, but then the
        // depths still agree to the crossing's slope, bounded loosely here.
        EXPECT_LE(Diff::quantile(d.depth_errors, 0.99), 1e-5);
        EXPECT_LE(d.max_depth, 1e-3); // a wrongly ordered (not nearest) hit would exceed this
        EXPECT_LE(Diff::quantile(d.normal_errors_deg, 0.99), 0.01);
        EXPECT_LE(Diff::quantile(d.rgb_errors, 0.99), 1e-5);
    }
}

// Cameras looking at the mesh from 2-3 units with a random roll, for W x H images (the
// principal point at the centre, so even a 1 x 1 image sees the object).
std::vector<gcray::geom::Camera> odd_cameras(int count, int width, int height, unsigned seed) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> radius(2.0, 3.0), fov_deg(30.0, 50.0);
    std::vector<gcray::geom::Camera> cams;
    for (int i = 0; i < count; ++i) {
        const Eigen::Vector3d eye = gcray::geom::testing::random_unit(rng) * radius(rng);
        Eigen::Vector3d up;
        do {
            up = gcray::geom::testing::random_unit(rng);
        } while (std::abs(up.dot(eye.normalized())) > 0.95);
        cams.push_back(gcray::geom::Camera::look_at(eye, Eigen::Vector3d::Zero(), up,
                                                    fov_deg(rng) * gcray::geom::testing::kPi / 180,
                                                    width, height));
    }
    return cams;
}

struct OddSize {
    int width, height, views;
};

// Pixel counts that are not multiples of the 64-wide work-groups of render_mesh
// (runtime/ops/render.cpp), so the last group has idle work-items: every output is followed by
// sentinels those must not touch (at least 3 x 64 floats, a whole group of rgb / normal), and
// starts as NaN so a pixel left unwritten fails the comparison.
TEST(RenderMesh, OddImageSizesMatchHostReferenceWithinBounds) {
    auto& ctx = gcray::test::context();
    const TriangleMesh mesh = lumpy_mesh();
    const Bvh bvh(mesh);
    const DeviceMesh dev_mesh(ctx, mesh, bvh);
    Renderer renderer(ctx);
    const float nan = std::numeric_limits<float>::quiet_NaN();
    for (const OddSize sz : {OddSize{37, 23, 3}, OddSize{1, 1, 5}, OddSize{65, 1, 2},
                             OddSize{1, 63, 1}, OddSize{37, 23, 1}}) {
        SCOPED_TRACE(std::to_string(sz.width) + "x" + std::to_string(sz.height) + " x" +
                     std::to_string(sz.views) + " views");
        const std::size_t px = static_cast<std::size_t>(sz.width) * sz.height * sz.views;
        ASSERT_NE(px % 64, 0u);
        const auto cams = odd_cameras(sz.views, sz.width, sz.height,
                                      static_cast<unsigned>(sz.width * 131 + sz.height));
        const RenderSettings s;
        const std::size_t guard = 3 * 64 + 5;
        gcray::test::Guarded rgb = gcray::test::guarded(ctx, 3 * px, guard),
                             mask = gcray::test::guarded(ctx, px, guard),
                             depth = gcray::test::guarded(ctx, px, guard),
                             normal = gcray::test::guarded(ctx, 3 * px, guard);
        for (const gcray::test::Guarded* g : {&rgb, &mask, &depth, &normal})
            gcray::test::upload_guarded(ctx, *g, std::vector<float>(g->n, nan));
        const gcray::Tensor cam_tensor =
            gcray::test::upload(ctx, gcray::render::pack_cameras(cams));
        const gcray::Tensor texture = gcray::test::upload(ctx, s.mesh_surface().to_flat_floats());
        gcray::ops::render_mesh(ctx, {rgb.view, mask.view, depth.view, normal.view}, cam_tensor,
                                dev_mesh.buffers(), texture, {sz.width, sz.height, sz.views},
                                s.smooth_normals, gcray::render::device_shading(s.lighting));
        Views dev;
        dev.count = sz.views;
        dev.width = sz.width;
        dev.height = sz.height;
        dev.rgb = gcray::test::download_guarded(ctx, rgb); // fails the test on a touched guard
        dev.mask = gcray::test::download_guarded(ctx, mask);
        dev.depth = gcray::test::download_guarded(ctx, depth);
        dev.normal = gcray::test::download_guarded(ctx, normal);
        for (const std::vector<float>* v : {&dev.rgb, &dev.mask, &dev.depth, &dev.normal})
            ASSERT_TRUE(std::all_of(v->begin(), v->end(), [](float x) { return std::isfinite(x); }))
                << "a pixel was left unwritten (NaN) or is not finite";

        const Views ref = gcray::render::render_reference(mesh, bvh, cams, s);
        const Diff d = compare(dev, ref);
        std::printf("%dx%d x%d: hits %d, mask mismatches %d, depth max %.2e, normal max %.4f deg, "
                    "rgb max %.2e\n",
                    sz.width, sz.height, sz.views, d.both_hit, d.mask_mismatches, d.max_depth,
                    d.max_normal_deg, d.max_rgb);
        // The centre pixel of every view looks at the mesh's centre: at least those hit.
        EXPECT_GE(d.both_hit, sz.views);
        EXPECT_LE(d.mask_mismatches, 1 + d.both_hit / 200);
        EXPECT_LE(Diff::quantile(d.depth_errors, 0.99), 1e-5);
        EXPECT_LE(d.max_depth, 1e-3);
        EXPECT_LE(Diff::quantile(d.normal_errors_deg, 0.99), 0.01);
        EXPECT_LE(Diff::quantile(d.rgb_errors, 0.99), 1e-5);
        // Background pixels get exactly the background and zero depth / normal.
        for (std::size_t g = 0; g < px; ++g)
            if (dev.mask[g] == 0.f && ref.mask[g] == 0.f) {
                ASSERT_EQ(dev.depth[g], 0.f) << "pixel " << g;
                ASSERT_EQ(dev.normal[3 * g], 0.f) << "pixel " << g;
                ASSERT_EQ(dev.rgb[3 * g], static_cast<float>(s.lighting.background[0]));
            }

        // The Renderer (its own, larger-than-needed targets) gives the same images bit for bit.
        const Views via_renderer = renderer.render(dev_mesh, cams, s);
        EXPECT_TRUE(gcray::test::bit_identical(via_renderer.rgb, dev.rgb));
        EXPECT_TRUE(gcray::test::bit_identical(via_renderer.depth, dev.depth));
        EXPECT_TRUE(gcray::test::bit_identical(via_renderer.normal, dev.normal));
        EXPECT_TRUE(gcray::test::bit_identical(via_renderer.mask, dev.mask));
    }
}

// The largest gap between a sphere of radius r and the planes of a mesh inscribed in it.
double max_sag(const TriangleMesh& m, double r) {
    double sag = 0;
    for (const Eigen::Vector3i& f : m.faces) {
        const Eigen::Vector3d& a = m.vertices[static_cast<std::size_t>(f[0])];
        const Eigen::Vector3d n = (m.vertices[static_cast<std::size_t>(f[1])] - a)
                                      .cross(m.vertices[static_cast<std::size_t>(f[2])] - a)
                                      .normalized();
        sag = std::max(sag, r - std::fabs(n.dot(a)));
    }
    return sag;
}

// The analytic sphere (sphere tracing) and an icosphere with 20480 faces (ray casting) render the
// same picture: masks differ only at silhouette pixels, and a hit at incidence cosine mu differs
// in depth by at most (sag + hit_epsilon) / mu, where sag is how far the faces' planes dip below
// the sphere (~1.4e-4 here).
TEST(RenderMesh, AgreesWithAnalyticSphere) {
    auto& ctx = gcray::test::context();
    Renderer renderer(ctx);
    const double r = 0.7;
    const TriangleMesh mesh = gcray::geom::icosphere(5, r);
    const double sag = max_sag(mesh, r);
    const DeviceMesh dev_mesh(ctx, mesh);
    const auto cams = random_cameras(3, 64, 3);
    const RenderSettings settings;
    const Views sdf = renderer.render(sphere_object(r), cams, settings);
    const Views tri = renderer.render(dev_mesh, cams, settings);
    int mismatches = 0, off_silhouette = 0, depth_checked = 0;
    for (int c = 0; c < 3; ++c)
        for (int j = 0; j < 64; ++j)
            for (int i = 0; i < 64; ++i) {
                const std::size_t g = sdf.index(c, i, j);
                const bool a = sdf.mask[g] > 0.5f, b = tri.mask[g] > 0.5f;
                if (a != b) {
                    ++mismatches;
                    if (!on_silhouette(sdf, c, i, j) && !on_silhouette(tri, c, i, j))
                        ++off_silhouette;
                    continue;
                }
                if (!a)
                    continue;
                const auto ray =
                    gcray::render::pixel_ray(cams[static_cast<std::size_t>(c)], i + 0.5, j + 0.5);
                const Eigen::Vector3d n(sdf.normal[3 * g], sdf.normal[3 * g + 1],
                                        sdf.normal[3 * g + 2]);
                const double mu = -ray.direction.dot(n);
                if (mu < 0.2)
                    continue; // near the rim the bound below grows without limit
                ++depth_checked;
                // depth = t * z_per_t with z_per_t <= 1.
                EXPECT_NEAR(sdf.depth[g], tri.depth[g], (sag + settings.hit_epsilon) / mu + 1e-5)
                    << "view " << c << " pixel " << i << "," << j;
            }
    EXPECT_EQ(off_silhouette, 0);
    EXPECT_LE(mismatches, 3 * 12); // a few rim pixels per view
    EXPECT_GT(depth_checked, 2500);
    const Diff d = compare(sdf, tri);
    std::printf("sphere vs icosphere: sag %.2e, hits %d, mask mismatches %d, depth p50 %.2e p99 "
                "%.2e, normal p50 %.3f p99 %.3f max %.3f deg\n",
                sag, d.both_hit, d.mask_mismatches, Diff::quantile(d.depth_errors, 0.5),
                Diff::quantile(d.depth_errors, 0.99), Diff::quantile(d.normal_errors_deg, 0.5),
                Diff::quantile(d.normal_errors_deg, 0.99), d.max_normal_deg);
    // Interpolated vertex normals of the icosphere are within a face's angular size (~2 deg) of
    // the sphere's.
    EXPECT_LE(d.max_normal_deg, 2.0);
}

TEST(RenderMesh, RepeatsBitIdentically) {
    auto& ctx = gcray::test::context();
    Renderer renderer(ctx);
    const DeviceMesh dev_mesh(ctx, lumpy_mesh());
    const auto cams = random_cameras(2, 32, 8);
    const Views a = renderer.render(dev_mesh, cams), b = renderer.render(dev_mesh, cams);
    EXPECT_TRUE(gcray::test::bit_identical(a.rgb, b.rgb));
    EXPECT_TRUE(gcray::test::bit_identical(a.depth, b.depth));
    EXPECT_TRUE(gcray::test::bit_identical(a.normal, b.normal));
    EXPECT_TRUE(gcray::test::bit_identical(a.mask, b.mask));
}

TEST(RenderMesh, RejectsBadArguments) {
    auto& ctx = gcray::test::context();
    const TriangleMesh sphere = gcray::geom::icosphere(1, 0.5);
    EXPECT_THROW(DeviceMesh(ctx, TriangleMesh{}), InvalidArgument);
    TriangleMesh broken = sphere;
    broken.faces[0][1] = 1000;
    EXPECT_THROW(DeviceMesh(ctx, broken), InvalidArgument);
    const Bvh other(gcray::geom::box_mesh({1, 1, 1}));
    EXPECT_THROW(DeviceMesh(ctx, sphere, other), InvalidArgument);
    EXPECT_THROW(gcray::render::render_reference(sphere, other, random_cameras(1, 8, 1)),
                 InvalidArgument);
    Renderer renderer(ctx);
    const DeviceMesh dev_mesh(ctx, sphere);
    RenderSettings s;
    s.mesh_albedo.x() = std::nan("");
    EXPECT_THROW(renderer.render(dev_mesh, random_cameras(1, 8, 1), s), InvalidArgument);
    EXPECT_THROW(renderer.render(dev_mesh, {}), InvalidArgument);
}

} // namespace
