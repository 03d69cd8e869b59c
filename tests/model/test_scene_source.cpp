// SceneSource: determinism (same seed, same scene), the normalised frame of DESIGN.md section 4,
// GT rays whose foreground endpoints lie on the analytic surface, SDF samples whose distances are
// the analytic ones, and rejection of bad options.
#include "model/data/scene_source.hpp"
#include "runtime/error.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace {

using gcray::data::SceneSource;
using gcray::data::SceneSourceOptions;
using gcray::data::TrainingScene;

SceneSourceOptions small_options() {
    SceneSourceOptions o;
    o.near_samples = 256;
    o.uniform_samples = 256;
    o.host_images = true;
    return o;
}

TEST(SceneSource, SameSeedSameScene) {
    SceneSource a(gcray::test::context(), small_options());
    SceneSource b(gcray::test::context(), small_options());
    const TrainingScene s1 = a.generate(42);
    b.generate(7); // another scene in between must not change the next one
    const TrainingScene s2 = b.generate(42);
    ASSERT_EQ(s1.views, s2.views);
    EXPECT_TRUE(gcray::test::bit_identical(s1.rays_flat, s2.rays_flat));
    EXPECT_TRUE(gcray::test::bit_identical(s1.ray_mask, s2.ray_mask));
    EXPECT_TRUE(gcray::test::bit_identical(s1.sdf_points, s2.sdf_points));
    EXPECT_TRUE(gcray::test::bit_identical(s1.sdf_distances, s2.sdf_distances));
    EXPECT_TRUE(gcray::test::bit_identical(s1.host_views.rgb, s2.host_views.rgb));
    EXPECT_TRUE(gcray::test::bit_identical(s1.host_views.mask, s2.host_views.mask));
    const TrainingScene other = a.generate(43);
    EXPECT_FALSE(gcray::test::bit_identical(s1.sdf_distances, other.sdf_distances));
}

TEST(SceneSource, ViewCountsCoverTheRange) {
    int seen[9] = {};
    for (std::uint64_t seed = 0; seed < 200; ++seed) {
        const int n = gcray::data::view_count(seed, 2, 8);
        ASSERT_GE(n, 2);
        ASSERT_LE(n, 8);
        ++seen[n];
    }
    for (int n = 2; n <= 8; ++n)
        EXPECT_GT(seen[n], 0) << "N = " << n << " never drawn in 200 seeds";
}

TEST(SceneSource, FrameRaysAndSamplesAreConsistent) {
    SceneSource source(gcray::test::context(), small_options());
    for (std::uint64_t seed : {3u, 11u}) {
        SCOPED_TRACE("seed " + std::to_string(seed));
        const TrainingScene s = source.generate(seed, 8);
        ASSERT_EQ(s.cameras.size(), 8u);
        ASSERT_EQ(s.rays.size(), 8u);
        // Camera 0 is R = I, t = (0, 0, 1): normalize_cameras makes it so up to rounding.
        EXPECT_LE((s.cameras[0].R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-12);
        EXPECT_LE((s.cameras[0].t - Eigen::Vector3d(0, 0, 1)).cwiseAbs().maxCoeff(), 1e-12);
        const int S = 8;
        ASSERT_EQ(s.rays_flat.size(), 8u * S * S * 7);
        ASSERT_EQ(s.ray_mask.size(), 8u * S * S);

        // Foreground endpoints, mapped back to the object's frame, lie on the surface: the host
        // tracer stops at 0 <= sdf < 1e-9 (world), and the frame change and the d bookkeeping
        // add rounding of ~1e-15 relative. 1e-8 in world units leaves room for both.
        const gcray::geom::SimilarityTransform to_world = s.to_normalized.inverse();
        int foreground = 0;
        for (int i = 0; i < s.views; ++i)
            for (int k = 0; k < S * S; ++k) {
                const auto& r = s.rays[static_cast<std::size_t>(i)];
                EXPECT_NEAR(r.v[k].norm(), 1.0, 1e-12);
                if (!r.mask[k]) {
                    EXPECT_EQ(r.d[k], 0.0);
                    continue;
                }
                ++foreground;
                const double sdf = s.object.evaluate(to_world.apply(r.endpoint(k)));
                EXPECT_LE(std::fabs(sdf), 1e-8) << "view " << i << " ray " << k;
                // The ray passes through the camera centre (m = c x v).
                const Eigen::Vector3d c = s.cameras[static_cast<std::size_t>(i)].centre();
                EXPECT_LE((c.cross(r.v[k]) - r.m[k]).norm(), 1e-12);
            }
        // Cameras 2-3 units away with a 30-50 degree FOV see the unit-sphere object fill a good
        // part of the image: some but not all rays hit.
        EXPECT_GT(foreground, 8 * 4);
        EXPECT_LT(foreground, 8 * S * S);

        // The render's mask agrees with the GT mask where all four pixels around a patch centre
        // agree (a patch centre is a pixel corner); disagreement is possible only where the
        // silhouette passes between them, so allow 2%.
        int checked = 0, disagree = 0;
        const auto& v = s.host_views;
        for (int i = 0; i < s.views; ++i)
            for (int k = 0; k < S * S; ++k) {
                const int px = (k % S) * 8 + 4, py = (k / S) * 8 + 4;
                const float m00 = v.mask[v.index(i, px - 1, py - 1)],
                            m01 = v.mask[v.index(i, px, py - 1)],
                            m10 = v.mask[v.index(i, px - 1, py)], m11 = v.mask[v.index(i, px, py)];
                if (m00 != m01 || m00 != m10 || m00 != m11)
                    continue;
                ++checked;
                disagree +=
                    (m00 > 0.5f) != (s.ray_mask[static_cast<std::size_t>(i * S * S + k)] > 0.5f);
            }
        EXPECT_GT(checked, 8 * S * S / 2);
        EXPECT_LE(disagree, checked / 50);

        // SDF samples: the distances are the analytic CSG distance scaled into the frame.
        const std::size_t count = s.sdf_distances.size();
        ASSERT_EQ(count, 512u);
        ASSERT_EQ(s.sdf_points.size(), 3 * count);
        for (std::size_t n = 0; n < count; ++n) {
            const Eigen::Vector3d xn(s.sdf_points[3 * n], s.sdf_points[3 * n + 1],
                                     s.sdf_points[3 * n + 2]);
            // Float points and distances: rounding of a float (~1e-7 relative) of values <= ~2.
            const double expect = s.to_normalized.scale * s.object.evaluate(to_world.apply(xn));
            EXPECT_NEAR(s.sdf_distances[n], expect, 1e-6);
            if (n < 256) // near the surface: within the band, scaled
                EXPECT_LT(std::fabs(s.sdf_distances[n]),
                          small_options().near_band * s.to_normalized.scale + 1e-6);
            else // uniform in the cube
                EXPECT_LE(xn.cwiseAbs().maxCoeff(), 1.0 + 1e-6);
        }
    }
}

TEST(SceneSource, DeviceViewsMatchHostCopies) {
    SceneSource source(gcray::test::context(), small_options());
    EXPECT_THROW(source.device_views(), gcray::InvalidArgument);
    const TrainingScene s = source.generate(5, 3);
    const auto& dv = source.device_views();
    EXPECT_EQ(dv.mask.numel(), 3u * 64 * 64);
    EXPECT_TRUE(gcray::test::bit_identical(gcray::test::download(gcray::test::context(), dv.rgb),
                                           s.host_views.rgb));
}

TEST(SceneSource, RejectsBadOptions) {
    SceneSourceOptions o;
    o.max_views = 9;
    EXPECT_THROW(SceneSource(gcray::test::context(), o), gcray::InvalidArgument);
    o = SceneSourceOptions();
    o.image_size = 60; // not a multiple of the patch
    EXPECT_THROW(SceneSource(gcray::test::context(), o), gcray::InvalidArgument);
    SceneSource source(gcray::test::context(), small_options());
    EXPECT_THROW(source.generate(1, 1), gcray::InvalidArgument);
}

} // namespace
