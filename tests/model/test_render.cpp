// Sphere tracing of procedural objects (kernels/render.cl render_sdf) against the analytic
// sphere and the double-precision host reference of the same algorithm; batching, repeatability
// and argument checks.
#include "model/render/reference.hpp"
#include "model/render/renderer.hpp"
#include "runtime/ops/render.hpp"
#include "tests/model/test_render_fixtures.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>

namespace {

using gcray::InvalidArgument;
using gcray::geom::Camera;
using gcray::render::Renderer;
using gcray::render::RenderSettings;
using gcray::render::Views;
using namespace gcray::render::testing;

constexpr double kPi = 3.14159265358979323846;

// 65 x 65 so that pixel (32, 32) has its centre (32.5, 32.5) on the principal point.
Camera front_camera(double distance, int size = 65) {
    return Camera::look_at({0, -distance, 0}, {0, 0, 0}, {0, 0, 1}, 40.0 * kPi / 180.0, size, size);
}

TEST(RenderSdf, AnalyticSphere) {
    const double r = 0.6, dist = 2.5;
    const Camera cam = front_camera(dist);
    Renderer renderer(gcray::test::context());
    const RenderSettings settings;
    const Views v = renderer.render(sphere_object(r), {cam}, settings);

    // Centre pixel: the march converges from outside along the exact distance, so it stops
    // within hit_epsilon in front of the surface; float rounding of t ~ 2.5 adds < 1e-6.
    const std::size_t c = v.index(0, 32, 32);
    ASSERT_EQ(v.mask[c], 1.f);
    EXPECT_LE(v.depth[c], dist - r + 2e-6);
    EXPECT_GE(v.depth[c], dist - r - settings.hit_epsilon - 2e-6);
    // The normal there points back at the camera: (0, -1, 0). Tetrahedral differences of an
    // exact sphere distance with step 1e-3 at radius 0.6 are off by ~1e-6; float evaluation of
    // the differences (~1e-7 / 1e-3) dominates: 1e-3 allowed.
    EXPECT_NEAR(v.normal[3 * c + 0], 0.0, 1e-3);
    EXPECT_NEAR(v.normal[3 * c + 1], -1.0, 1e-3);
    EXPECT_NEAR(v.normal[3 * c + 2], 0.0, 1e-3);

    // Mask against the exact ray-sphere test; normals unit; depth = camera z of the hit point.
    int mismatches = 0;
    for (int j = 0; j < v.height; ++j)
        for (int i = 0; i < v.width; ++i) {
            const std::size_t g = v.index(0, i, j);
            const auto ray = gcray::render::pixel_ray(cam, i + 0.5, j + 0.5);
            const double t = gcray::geom::testing::sphere_hit(ray.origin, ray.direction,
                                                              Eigen::Vector3d::Zero(), r);
            const bool exact = std::isfinite(t);
            if (exact != (v.mask[g] > 0.5f)) {
                ++mismatches;
                continue;
            }
            if (!exact) {
                EXPECT_EQ(v.depth[g], 0.f);
                EXPECT_EQ(v.normal[3 * g], 0.f);
                continue;
            }
            Eigen::Vector3d n(v.normal[3 * g], v.normal[3 * g + 1], v.normal[3 * g + 2]);
            EXPECT_NEAR(n.norm(), 1.0, 1e-5);
            // Away from the rim the surface is steep enough that the hit is close to exact:
            // the stopping point lies within hit_epsilon of the surface, which along a ray at
            // incidence cosine mu is hit_epsilon / mu; mu > 0.3 here.
            const Eigen::Vector3d x = ray.origin + t * ray.direction;
            const double mu = -ray.direction.dot(x.normalized());
            if (mu > 0.3) {
                EXPECT_NEAR(v.depth[g], t * ray.z_per_t, settings.hit_epsilon / mu + 1e-5)
                    << "pixel " << i << "," << j;
            }
        }
    // Rays grazing the rim come within hit_epsilon of the sphere without entering it, so they
    // count as hits; on a 65 x 65 view of a 0.6 sphere at 2.5 that is a handful of rim pixels.
    EXPECT_LE(mismatches, 4);
}

TEST(RenderSdf, MatchesHostReference) {
    Renderer renderer(gcray::test::context());
    const RenderSettings settings;
    int total_mismatch = 0, total_hit = 0;
    for (std::uint64_t seed : {1u, 7u, 42u, 1234u, 2024u, 31337u}) {
        const auto object = gcray::scenes::ProceduralObject::generate(seed);
        const auto cams = random_cameras(3, 32, static_cast<unsigned>(seed));
        const Views dev = renderer.render(object, cams, settings);
        const Views ref = gcray::render::render_reference(object, cams, settings);
        const Diff d = compare(dev, ref);
        std::printf("seed %d: hits %d, mask mismatches %d, depth p95 %.2e max %.2e, normal p95 "
                    "%.3f max %.3f deg, rgb p95 %.2e max %.2e\n",
                    static_cast<int>(seed), d.both_hit, d.mask_mismatches,
                    Diff::quantile(d.depth_errors, 0.95), d.max_depth,
                    Diff::quantile(d.normal_errors_deg, 0.95), d.max_normal_deg,
                    Diff::quantile(d.rgb_errors, 0.95), d.max_rgb);
        total_mismatch += d.mask_mismatches;
        total_hit += d.both_hit;
        // Depth: both marches stop within hit_epsilon of the surface; float rounding of t ~ 2.5
        // is ~2.4e-7, so most hits agree to 1e-5. Where the two stop one step apart the gap is
        // below hit_epsilon / incidence cosine: at most 1e-3 allowed (incidence >= ~0.1).
        EXPECT_LE(Diff::quantile(d.depth_errors, 0.95), 1e-5) << "seed " << seed;
        EXPECT_LE(d.max_depth, 1e-3) << "seed " << seed;
        // Normals: differences of step 1e-3 of a float SDF (error ~1e-7) are off by ~1e-4 rad
        // (0.006 deg); near CSG seams and medial axes the two may pick different sides.
        EXPECT_LE(Diff::quantile(d.normal_errors_deg, 0.95), 0.05) << "seed " << seed;
        // RGB follows the normal (|d rgb| <= diffuse * |d n| ~ 1e-4); a texture boundary or a
        // part seam may flip a pixel's albedo outright, allowed for 1% of the pixels.
        EXPECT_LE(Diff::quantile(d.rgb_errors, 0.95), 1e-4) << "seed " << seed;
        EXPECT_LE(Diff::quantile(d.rgb_errors, 0.99), 0.01) << "seed " << seed;
    }
    EXPECT_GT(total_hit, 1000);
    // Rays that graze the surface within hit_epsilon may count as hits in one precision only:
    // at most 0.5% of the hit pixels (0 were seen on PoCL for these seeds).
    EXPECT_LE(total_mismatch, total_hit / 200 + 2);
}

TEST(RenderSdf, BatchEqualsSingleViewsAndRepeatsBitIdentically) {
    Renderer renderer(gcray::test::context());
    const auto object = gcray::scenes::ProceduralObject::generate(99);
    const auto cams = random_cameras(4, 24, 5);
    const Views all = renderer.render(object, cams);
    const Views again = renderer.render(object, cams);
    EXPECT_TRUE(gcray::test::bit_identical(all.rgb, again.rgb));
    EXPECT_TRUE(gcray::test::bit_identical(all.depth, again.depth));
    EXPECT_TRUE(gcray::test::bit_identical(all.normal, again.normal));
    EXPECT_TRUE(gcray::test::bit_identical(all.mask, again.mask));
    for (int c = 0; c < 4; ++c) {
        const Views one = renderer.render(object, {cams[static_cast<std::size_t>(c)]});
        const std::size_t base = all.index(c, 0, 0), n = one.pixels();
        for (std::size_t g = 0; g < n; ++g) {
            ASSERT_EQ(one.depth[g], all.depth[base + g]) << "view " << c << " pixel " << g;
            ASSERT_EQ(one.rgb[3 * g + 1], all.rgb[3 * (base + g) + 1]);
        }
    }
}

TEST(RenderSdf, ShadingFollowsTheLight) {
    Renderer renderer(gcray::test::context());
    RenderSettings s;
    s.lighting.to_light = Eigen::Vector3d(0, -1, 0); // towards the camera
    s.lighting.background = Eigen::Vector3d(0.1, 0.2, 0.3);
    const Views v = renderer.render(sphere_object(0.6), {front_camera(2.5)}, s);
    const std::size_t c = v.index(0, 32, 32), corner = v.index(0, 0, 0);
    // n . l = 1 at the centre: rgb = albedo * (ambient + diffuse) = albedo.
    EXPECT_NEAR(v.rgb[3 * c + 0], 0.9, 1e-4);
    EXPECT_NEAR(v.rgb[3 * c + 1], 0.5, 1e-4);
    EXPECT_NEAR(v.rgb[3 * c + 2], 0.2, 1e-4);
    EXPECT_FLOAT_EQ(v.rgb[3 * corner + 2], 0.3f);
    EXPECT_EQ(v.mask[corner], 0.f);
}

TEST(RenderSdf, RejectsBadArguments) {
    Renderer renderer(gcray::test::context());
    const auto sphere = sphere_object(0.5);
    EXPECT_THROW(renderer.render(sphere, {}), InvalidArgument);
    Camera a = front_camera(2.5, 32), b = front_camera(2.5, 16);
    EXPECT_THROW(renderer.render(sphere, {a, b}), InvalidArgument);
    Camera nan_cam = a;
    nan_cam.t.x() = std::numeric_limits<double>::quiet_NaN();
    EXPECT_THROW(renderer.render(sphere, {nan_cam}), InvalidArgument);
    Camera singular = a;
    singular.K.setZero();
    EXPECT_THROW(renderer.render(sphere, {singular}), InvalidArgument);
    RenderSettings s;
    s.max_steps = 0;
    EXPECT_THROW(renderer.render(sphere, {a}, s), InvalidArgument);
    s = {};
    s.hit_epsilon = -1;
    EXPECT_THROW(renderer.render(sphere, {a}, s), InvalidArgument);
    EXPECT_THROW(renderer.render(gcray::scenes::ProceduralObject{}, {a}), InvalidArgument);

    // The launcher checks sizes before anything reaches the driver.
    auto& ctx = gcray::test::context();
    gcray::ops::RenderTargets t{ctx.tensor({3 * 16}), ctx.tensor({16}), ctx.tensor({16}),
                                ctx.tensor({3 * 16})};
    const auto cams = ctx.tensor({16});
    const auto scene = ctx.tensor({16 + 28 + gcray::ops::render_texture_floats});
    gcray::ops::RenderSize size{4, 4, 1};
    EXPECT_NO_THROW(gcray::ops::render_sdf(ctx, t, cams, scene, 1, size, {}, {}));
    size.views = 2; // targets and cameras too small
    EXPECT_THROW(gcray::ops::render_sdf(ctx, t, cams, scene, 1, size, {}, {}), InvalidArgument);
    size.views = 1;
    EXPECT_THROW(gcray::ops::render_sdf(ctx, t, cams, scene, 2, size, {}, {}), InvalidArgument);
    gcray::ops::RenderShading bad;
    bad.light[2] = 2.f;
    EXPECT_THROW(gcray::ops::render_sdf(ctx, t, cams, scene, 1, size, {}, bad), InvalidArgument);
    ctx.finish();
}

} // namespace
