// BVH ray casting of triangle meshes (kernels/render.cl render_mesh) against the double host
// reference, against the analytic SDF sphere (across the two paths), and argument checks.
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
