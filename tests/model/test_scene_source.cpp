// SceneSource and the examples drawn from it: determinism (same seed, same scene), crops that
// hold the object with its margin, hit distances on the analytic surface, near-surface samples
// within the band, and examples in the normalised frame of DESIGN.md section 4 (first view at
// R = I, t = (0, 0, 1); GT ray endpoints on the surface; SDF values the analytic ones).
#include "model/data/example.hpp"
#include "model/data/scene_source.hpp"
#include "runtime/error.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace {

using gcray::data::Example;
using gcray::data::ExampleOptions;
using gcray::data::SceneSource;
using gcray::data::SceneSourceOptions;
using gcray::data::TrainingScene;

SceneSourceOptions small_options() {
    SceneSourceOptions o;
    o.near_samples = 200;
    o.render_size = 96;
    return o;
}

TEST(SceneSource, SameSeedSameScene) {
    SceneSource a(gcray::test::context(), small_options());
    SceneSource b(gcray::test::context(), small_options());
    const TrainingScene s1 = a.generate(42);
    b.generate(7); // another scene in between must not change the next one
    const TrainingScene s2 = b.generate(42);
    ASSERT_EQ(s1.views, s2.views);
    EXPECT_EQ(s1.rgb, s2.rgb);
    EXPECT_EQ(s1.mask, s2.mask);
    EXPECT_TRUE(gcray::test::bit_identical(s1.hits, s2.hits));
    EXPECT_TRUE(gcray::test::bit_identical(s1.near_points, s2.near_points));
    EXPECT_TRUE(gcray::test::bit_identical(s1.near_distances, s2.near_distances));
    const TrainingScene other = a.generate(43);
    EXPECT_FALSE(gcray::test::bit_identical(s1.near_distances, other.near_distances));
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

TEST(SceneSource, CropsHoldTheObjectAndHitsLieOnTheSurface) {
    SceneSource source(gcray::test::context(), small_options());
    for (std::uint64_t seed : {3u, 11u}) {
        SCOPED_TRACE("seed " + std::to_string(seed));
        const TrainingScene s = source.generate(seed, 8);
        s.check("test");
        const int I = s.image_size;
        for (int v = 0; v < s.views; ++v) {
            // The crop's border rows and columns are background (margin 15 %), its middle is not.
            const std::uint8_t* m = s.mask.data() + static_cast<std::size_t>(v) * I * I;
            int border = 0, inside = 0;
            for (int y = 0; y < I; ++y)
                for (int x = 0; x < I; ++x) {
                    const bool on_border = x == 0 || y == 0 || x == I - 1 || y == I - 1;
                    if (m[y * I + x] > 127)
                        (on_border ? border : inside)++;
                }
            EXPECT_EQ(border, 0) << "view " << v;
            EXPECT_GT(inside, I * I / 10) << "view " << v;
            // Every hit is on the analytic surface, at the cropped camera's patch-centre ray.
            const gcray::geom::Camera& cam = s.cameras[static_cast<std::size_t>(v)];
            EXPECT_EQ(cam.width, I);
            const int S = I / s.patch;
            int hits = 0;
            for (int k = 0; k < S * S; ++k) {
                const float t = s.hits[static_cast<std::size_t>(v * S * S + k)];
                if (t < 0)
                    continue;
                ++hits;
                const Eigen::Vector2d uv = gcray::geom::patch_centre(k, S, I, I);
                const Eigen::Vector3d x = cam.centre() + t * cam.direction(uv.x(), uv.y());
                EXPECT_NEAR(s.object.evaluate(x), 0.0, 1e-5);
            }
            EXPECT_GT(hits, 4) << "view " << v;
        }
        for (std::size_t j = 0; j < s.near_distances.size(); ++j) {
            const Eigen::Vector3d x(s.near_points[3 * j], s.near_points[3 * j + 1],
                                    s.near_points[3 * j + 2]);
            EXPECT_NEAR(s.near_distances[j], s.object.evaluate(x), 1e-6);
            EXPECT_LT(std::fabs(s.near_distances[j]), source.options().near_band + 1e-6);
        }
    }
}

TEST(Example, NormalisedFrameRaysAndSamples) {
    SceneSource source(gcray::test::context(), small_options());
    const TrainingScene s = source.generate(5, 8);
    ExampleOptions eo;
    eo.sdf_near = 40;
    eo.sdf_uniform = 30;
    eo.eik_near = 10;
    eo.eik_uniform = 12;
    gcray::scenes::SplitMix64 rng(1);
    const std::vector<int> views = {6, 2, 4};
    const Example ex = gcray::data::make_example(s, views, eo, rng);
    ASSERT_EQ(ex.views, 3);
    EXPECT_TRUE(ex.cameras[0].R.isApprox(Eigen::Matrix3d::Identity(), 1e-9));
    EXPECT_NEAR((ex.cameras[0].t - Eigen::Vector3d(0, 0, 1)).norm(), 0.0, 1e-9);
    const int L = (s.image_size / s.patch) * (s.image_size / s.patch);
    ASSERT_EQ(ex.rays.size(), static_cast<std::size_t>(3 * L * 7));
    ASSERT_EQ(ex.images.size(), static_cast<std::size_t>(3 * s.image_size * s.image_size * 3));
    // Images are the subset's views, in order, mapped to [-1, 1].
    const std::size_t px = static_cast<std::size_t>(s.image_size * s.image_size * 3);
    EXPECT_FLOAT_EQ(ex.images[px + 17], s.rgb[2 * px + 17] / 127.5f - 1.0f);
    const gcray::geom::SimilarityTransform to_world = ex.to_normalized.inverse();
    int fg = 0;
    for (int r = 0; r < 3 * L; ++r) {
        const float* ray = ex.rays.data() + 7 * r;
        const Eigen::Vector3d v(ray[0], ray[1], ray[2]), m(ray[3], ray[4], ray[5]);
        EXPECT_NEAR(v.norm(), 1.0, 1e-6);
        EXPECT_NEAR(v.dot(m), 0.0, 1e-6);
        if (ex.fg[static_cast<std::size_t>(r)] > 0.5f) {
            ++fg;
            const Eigen::Vector3d e = gcray::geom::ray_endpoint(v, m, ray[6]);
            EXPECT_NEAR(s.object.evaluate(to_world.apply(e)), 0.0, 1e-5);
        }
    }
    EXPECT_GT(fg, 10);
    ASSERT_EQ(ex.sdf_values.size(), 70u);
    for (std::size_t j = 0; j < ex.sdf_values.size(); ++j) {
        const Eigen::Vector3d x(ex.sdf_points[3 * j], ex.sdf_points[3 * j + 1],
                                ex.sdf_points[3 * j + 2]);
        EXPECT_NEAR(ex.sdf_values[j], ex.to_normalized.scale * s.object.evaluate(to_world.apply(x)),
                    1e-5);
        if (j >= 40) { // uniform ones stay in the cube
            EXPECT_LE(x.cwiseAbs().maxCoeff(), eo.cube_bound);
        }
    }
    EXPECT_EQ(ex.eik_points.size(), 66u);
    // The same rng state gives the same example.
    gcray::scenes::SplitMix64 rng2(1);
    const Example again = gcray::data::make_example(s, views, eo, rng2);
    EXPECT_TRUE(gcray::test::bit_identical(ex.sdf_points, again.sdf_points));
    EXPECT_TRUE(gcray::test::bit_identical(ex.rays, again.rays));
}

TEST(Example, RejectsBadSubsets) {
    SceneSource source(gcray::test::context(), small_options());
    const TrainingScene s = source.generate(5, 3);
    gcray::scenes::SplitMix64 rng(1);
    EXPECT_THROW(gcray::data::make_example(s, {0, 0}, {}, rng), gcray::InvalidArgument);
    EXPECT_THROW(gcray::data::make_example(s, {0, 3}, {}, rng), gcray::InvalidArgument);
    EXPECT_THROW(gcray::data::make_example(s, {}, {}, rng), gcray::InvalidArgument);
    const std::vector<int> v = gcray::data::random_views(8, 5, rng);
    EXPECT_EQ(v.size(), 5u);
    EXPECT_THROW(gcray::data::random_views(3, 4, rng), gcray::InvalidArgument);
}

TEST(SceneSource, RejectsBadOptions) {
    SceneSourceOptions o;
    o.image_size = 60; // not a multiple of the patch
    EXPECT_THROW(SceneSource(gcray::test::context(), o), gcray::InvalidArgument);
    o = SceneSourceOptions();
    o.near_band = 0;
    EXPECT_THROW(SceneSource(gcray::test::context(), o), gcray::InvalidArgument);
    o = SceneSourceOptions();
    o.crop_margin = -1;
    EXPECT_THROW(SceneSource(gcray::test::context(), o), gcray::InvalidArgument);
    EXPECT_THROW(SceneSource(gcray::test::context()).generate(1, 1), gcray::InvalidArgument);
}

} // namespace
