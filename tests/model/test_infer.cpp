// The inference pieces (model/infer): cameras from the rays of known cameras, also with crops'
// off-centre principal points and back in source pixels (ModelPoseSource's path); a view with bad
// rays that fails alone; the SDF lattice of one scene of a batch against the point kernel at the
// same coordinates; the analytic GT grid in a frame; surface scores of a mesh against itself and of
// no surface; and the model as a pose source, end to end on a random tiny network.
#include "model/infer/cameras_from_rays.hpp"
#include "model/infer/model_pose_source.hpp"
#include "model/infer/procedural_truth.hpp"
#include "model/infer/sdf_grid_evaluator.hpp"
#include "model/infer/surface_scores.hpp"

#include "geometry_fixtures.hpp"
#include "model/geometry/mesh_primitives.hpp"
#include "model/geometry/rays.hpp"
#include "model/geometry/rotation.hpp"
#include "model/net/batch.hpp"
#include "runtime/error.hpp"
#include "runtime/ops/sdf.hpp"
#include "tests/model/tiny_config.hpp"
#include "tests/model/tiny_net.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <vector>

namespace gcray::test {
namespace {

using geom::Camera;

constexpr int kS = 8, kImage = 64;

// The crop of model/data: K' = diag(s, s, 1) [1 0 -x0; 0 1 -y0; 0 0 1] K at out x out pixels.
Camera crop_of(const Camera& cam, const infer::CropWindow& box, int out) {
    const double s = out / box.side;
    Eigen::Matrix3d A;
    A << s, 0, -s * box.x0, 0, s, -s * box.y0, 0, 0, 1;
    Camera c = cam;
    c.K = A * cam.K;
    c.width = c.height = out;
    return c;
}

std::vector<float> flat_rays(const std::vector<Camera>& cams) {
    std::vector<float> rays;
    for (const Camera& c : cams) {
        const std::vector<float> r = geom::camera_to_rays(c, kS).to_flat();
        rays.insert(rays.end(), r.begin(), r.end());
    }
    return rays;
}

void expect_same_pose(const Camera& truth, const Camera& got) {
    EXPECT_LT(geom::rotation_angle(got.R, truth.R), 1e-6);
    EXPECT_LT((got.centre() - truth.centre()).norm(), 1e-6);
    EXPECT_LT((got.K - truth.K).cwiseAbs().maxCoeff(), 1e-6 * truth.K(0, 0));
}

// Three views, the last two with their principal point off the centre: all recovered exactly
// with the principal points given.
TEST(InferCameras, RecoversKnownCamerasWithOffCentrePrincipalPoints) {
    std::mt19937_64 rng(31);
    std::vector<Camera> cams;
    for (int i = 0; i < 3; ++i)
        cams.push_back(geom::testing::random_camera(rng));
    cams[1].K(0, 2) += 9.5;
    cams[2].K(0, 2) -= 7.0;
    cams[2].K(1, 2) += 12.25;
    infer::CameraFromRaysOptions options;
    for (const Camera& c : cams)
        options.principal_points.emplace_back(c.K(0, 2), c.K(1, 2));
    const infer::CamerasFromRays got =
        infer::cameras_from_rays(flat_rays(cams), 3, kS, kImage, options);
    ASSERT_EQ(got.cameras.size(), 3u);
    EXPECT_EQ(got.recovered(), 3);
    EXPECT_EQ(got.summary(), "");
    for (int i = 0; i < 3; ++i) {
        SCOPED_TRACE(i);
        ASSERT_TRUE(got.cameras[static_cast<std::size_t>(i)]);
        expect_same_pose(cams[static_cast<std::size_t>(i)],
                         *got.cameras[static_cast<std::size_t>(i)]);
        EXPECT_EQ(got.reports[static_cast<std::size_t>(i)].rays, kS * kS);
    }
    // Without them the centred prior tilts the off-centre views.
    const infer::CamerasFromRays centred = infer::cameras_from_rays(flat_rays(cams), 3, kS, kImage);
    EXPECT_LT(geom::rotation_angle(centred.cameras[0]->R, cams[0].R), 1e-6);
    EXPECT_GT(geom::rotation_angle(centred.cameras[2]->R, cams[2].R), 1e-2);
}

// The path ModelPoseSource takes: source cameras, crop boxes, the crops' rays, the principal
// points the boxes imply, then the cameras back in source pixels.
TEST(InferCameras, CropRaysGiveTheSourceCameras) {
    std::mt19937_64 rng(32);
    std::uniform_real_distribution<double> corner(10.0, 60.0), side(90.0, 140.0);
    for (int trial = 0; trial < 5; ++trial) {
        std::vector<Camera> sources, crops;
        std::vector<infer::PreparedView> views(3);
        for (infer::PreparedView& v : views) {
            sources.push_back(geom::testing::random_camera(rng, 200));
            v.box = {corner(rng), corner(rng), side(rng)};
            v.source_width = v.source_height = 200;
            crops.push_back(crop_of(sources.back(), v.box, kImage));
            const Eigen::Vector2d pp = infer::crop_principal_point(v, kImage);
            EXPECT_NEAR(pp.x(), crops.back().K(0, 2), 1e-12);
            EXPECT_NEAR(pp.y(), crops.back().K(1, 2), 1e-12);
        }
        views[2].source_principal_point = Eigen::Vector2d(97.0, 104.5); // not the centre
        sources[2].K(0, 2) = 97.0;
        sources[2].K(1, 2) = 104.5;
        crops[2] = crop_of(sources[2], views[2].box, kImage);

        const infer::CamerasFromRays got =
            infer::cameras_from_crop_rays(flat_rays(crops), views, kS, kImage);
        ASSERT_EQ(got.recovered(), 3);
        for (std::size_t i = 0; i < 3; ++i) {
            SCOPED_TRACE(i);
            expect_same_pose(sources[i], *got.cameras[i]);
            EXPECT_EQ(got.cameras[i]->width, 200);
        }
        // uncrop_camera inverts the crop exactly.
        expect_same_pose(sources[0], infer::uncrop_camera(crops[0], views[0].box, 200, 200));
    }
}

TEST(InferCameras, ABadViewFailsAloneAndSizesAreChecked) {
    std::mt19937_64 rng(33);
    const std::vector<Camera> cams = {geom::testing::random_camera(rng),
                                      geom::testing::random_camera(rng),
                                      geom::testing::random_camera(rng)};
    std::vector<float> rays = flat_rays(cams);
    const std::size_t per_view = static_cast<std::size_t>(kS * kS * 7);
    for (std::size_t k = per_view; k < 2 * per_view; k += 7) // view 1: every ray parallel
        for (int j = 0; j < 3; ++j)
            rays[k + static_cast<std::size_t>(j)] = rays[per_view + static_cast<std::size_t>(j)];
    rays[2 * per_view + 10] = std::numeric_limits<float>::quiet_NaN(); // view 2: a NaN
    const infer::CamerasFromRays got = infer::cameras_from_rays(rays, 3, kS, kImage);
    EXPECT_EQ(got.recovered(), 1);
    ASSERT_TRUE(got.cameras[0]);
    expect_same_pose(cams[0], *got.cameras[0]);
    EXPECT_FALSE(got.cameras[1]);
    EXPECT_FALSE(got.cameras[2]);
    EXPECT_NE(got.reasons[1].find("parallel"), std::string::npos) << got.reasons[1];
    EXPECT_NE(got.reasons[2].find("non-finite"), std::string::npos) << got.reasons[2];
    EXPECT_NE(got.summary().find("view 1: "), std::string::npos) << got.summary();
    std::printf("summary: %s\n", got.summary().c_str());

    EXPECT_THROW(infer::cameras_from_rays(rays, 2, kS, kImage), InvalidArgument);
    EXPECT_THROW(infer::cameras_from_rays(rays, 3, kS, 0), InvalidArgument);
    infer::CameraFromRaysOptions two;
    two.principal_points.resize(2, Eigen::Vector2d(32, 32));
    EXPECT_THROW(infer::cameras_from_rays(rays, 3, kS, kImage, two), InvalidArgument);
    infer::CameraFromRaysOptions full;
    full.rays.intrinsics = geom::IntrinsicsModel::Full;
    full.principal_points.resize(3, Eigen::Vector2d(32, 32));
    EXPECT_THROW(infer::cameras_from_rays(rays, 3, kS, kImage, full), InvalidArgument);
}

// A tiny network with non-zero output layers (so its SDF varies) and the planes of a batch of 2.
struct TinyNet {
    net::ModelConfig c = tiny_config();
    net::GCRayNet net;
    explicit TinyNet(Context& ctx, int batch = 2) : net(ctx, c, net::Limits{batch, 1, 1}) {
        net.initialize(3);
        perturb_parameters(ctx, net, 4);
    }
};

// Scene 1 of a batch of 2 on a 9^3 lattice over a cube tighter than the planes', against the
// point kernel at the lattice's coordinates (rounded as the grid kernel rounds them) and with
// scene 1's planes; the planes' own cube through the one-shot helper against ops::sdf_grid.
TEST(InferSdfGrid, MatchesThePointKernelForOneSceneOfABatch) {
    Context& ctx = context();
    TinyNet t(ctx);
    const net::BatchSize s{2, 2, 1, 1};
    net::upload_batch(ctx, t.net.inputs(s), net::synthetic_batch(t.c, s, 5));
    t.net.encode(ctx, s);

    const int G = 9;
    const float L = 0.8f;
    infer::SdfGridEvaluator grid(ctx, G, L);
    const std::vector<float> got = grid.evaluate(ctx, t.net, s, 1);
    ASSERT_EQ(got.size(), static_cast<std::size_t>(G * G * G));

    const std::size_t n = got.size();
    const float step = 2.f * L / static_cast<float>(G - 1);
    std::vector<float> pts(2 * 3 * n, 0.f); // [B = 2, P = n, 3]; scene 0 unused
    for (std::size_t i = 0; i < n; ++i) {
        float* p = pts.data() + 3 * (n + i);
        p[0] = std::fma(static_cast<float>(i % G), step, -L);
        p[1] = std::fma(static_cast<float>((i / G) % G), step, -L);
        p[2] = std::fma(static_cast<float>(i / (G * G)), step, -L);
    }
    const Tensor points = upload(ctx, pts, {2, static_cast<std::int64_t>(n), 3});
    const Tensor sdf = ctx.tensor({2, static_cast<std::int64_t>(n)});
    ops::sdf_forward(ctx, t.net.sdf().desc(2), sdf, nullptr, points, t.net.planes(s),
                     t.net.sdf().params(), static_cast<int>(n));
    const std::vector<float> all = download(ctx, sdf);
    const std::vector<double> ref(all.begin() + static_cast<std::ptrdiff_t>(n), all.end());
    EXPECT_TRUE(close_logged("grid vs point kernel, scene 1", got, ref, 1e-6, 1e-6));
    double lo = got[0], hi = got[0];
    for (float v : got)
        lo = std::min(lo, static_cast<double>(v)), hi = std::max(hi, static_cast<double>(v));
    EXPECT_GT(hi - lo, 1e-4) << "the SDF should vary over the lattice";
    // Scene 0 differs (its own planes), so the slice is the right one.
    EXPECT_FALSE(bit_identical(grid.evaluate(ctx, t.net, s, 0), got));
    // Reuse: the same values again, no new device buffer.
    const RuntimeCounters before = ctx.counters();
    std::vector<float> again;
    grid.evaluate(ctx, t.net, s, 1, again);
    EXPECT_EQ((ctx.counters() - before).allocations, 0u);
    EXPECT_TRUE(bit_identical(again, got));

    const float B = t.c.triplane.bound;
    const std::vector<float> whole = infer::sdf_grid_values(ctx, t.net, s, 0, 5, B);
    const Tensor g = ctx.tensor({2, 5, 5, 5});
    ops::sdf_grid(ctx, t.net.sdf().desc(2), g, t.net.planes(s), t.net.sdf().params(), 5);
    const std::vector<float> both = download(ctx, g);
    EXPECT_TRUE(bit_identical(whole, std::vector<float>(both.begin(), both.begin() + 125)));

    // Near-surface mode refining every block (no Lipschitz bound holds below 1e30) evaluates
    // every lattice point through the point kernel: the dense values, bit for bit.
    infer::NearSurfaceOptions everywhere;
    everywhere.lipschitz = 1e30;
    everywhere.block_sizes = {4, 2}; // blocks cut at the 9^3 lattice's end
    infer::NearSurfaceStats stats;
    const std::vector<float> near =
        grid.evaluate_near_surface(ctx, t.net, s, 1, everywhere, &stats);
    EXPECT_TRUE(bit_identical(near, got));
    EXPECT_EQ(stats.exact, n);
    EXPECT_EQ(stats.passes, 3);
    // Reused after that larger pass (its buffers now hold more points than the next pass asks
    // for, as in `gcray eval`'s one evaluator over many subsets): a fresh evaluator's values.
    infer::SdfGridEvaluator fresh(ctx, G, L);
    EXPECT_TRUE(bit_identical(grid.evaluate_near_surface(ctx, t.net, s, 0),
                              fresh.evaluate_near_surface(ctx, t.net, s, 0)));
    EXPECT_THROW(grid.evaluate_near_surface(ctx, t.net, s, 2), InvalidArgument);

    EXPECT_THROW(grid.evaluate(ctx, t.net, s, 2), InvalidArgument);
    EXPECT_THROW(infer::SdfGridEvaluator(ctx, 1, 1.0), InvalidArgument);
    EXPECT_THROW(infer::SdfGridEvaluator(ctx, 9, 0.0), InvalidArgument);
}

geom::SimilarityTransform some_frame() {
    geom::SimilarityTransform T;
    T.scale = 0.45;
    T.rotation = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, -1).normalized()).toRotationMatrix();
    T.translation = Eigen::Vector3d(0.05, -0.1, 0.02);
    return T;
}

// d_frame(x) = s d(T^-1 x): a sphere of radius r about c in the world is one of radius s r about
// T c in the frame, and its distances scale by s.
TEST(InferTruth, ProceduralGridInAFrame) {
    scenes::ProceduralObject ball;
    scenes::Part part;
    part.primitive = scenes::Primitive::sphere(0.9);
    part.centre = Eigen::Vector3d(0.05, 0.0, -0.03);
    ball.parts.push_back(part);
    const geom::SimilarityTransform T = some_frame();
    const int G = 11;
    const double L = 0.6;
    const std::vector<double> v = infer::procedural_sdf_grid(ball, T, G, L);
    ASSERT_EQ(v.size(), static_cast<std::size_t>(G * G * G));
    const Eigen::Vector3d c = T.apply(part.centre);
    const double h = 2 * L / (G - 1);
    double worst = 0;
    for (int z = 0; z < G; ++z)
        for (int y = 0; y < G; ++y)
            for (int x = 0; x < G; ++x) {
                const Eigen::Vector3d p(-L + x * h, -L + y * h, -L + z * h);
                const double expected = (p - c).norm() - T.scale * 0.9;
                worst = std::max(
                    worst, std::abs(v[static_cast<std::size_t>((z * G + y) * G + x)] - expected));
            }
    EXPECT_LT(worst, 1e-12);
    EXPECT_THROW(infer::procedural_sdf_grid(ball, T, 1, L), InvalidArgument);

    std::vector<float> pred(v.begin(), v.end());
    EXPECT_LT(infer::sdf_l1(pred, v), 1e-7);
    pred[3] += 1.f;
    EXPECT_NEAR(infer::sdf_l1(pred, v), 1.0 / static_cast<double>(v.size()), 1e-7);
    EXPECT_THROW(infer::sdf_l1({}, {}), InvalidArgument);
    EXPECT_THROW(infer::sdf_l1(pred, std::vector<double>(5)), InvalidArgument);
}

// A GT mesh in the world against itself moved into the frame: F = 1 at 0.05 and nearly at 0.01,
// CD at the sampling floor; no prediction scores as a miss.
TEST(InferSurface, MeshAgainstItselfAndNoSurface) {
    const geom::TriangleMesh gt = geom::icosphere(4, 0.9, Eigen::Vector3d(0.1, 0, 0));
    const geom::SimilarityTransform T = some_frame();
    infer::SurfaceScoreOptions o;
    // Two sample sets of one surface are apart by the sampling floor: at validation's 20k
    // samples F@0.01 cannot reach 1 (~0.96 here), at the protocol's 100k it nearly does.
    for (std::size_t samples : {std::size_t{20000}, std::size_t{100000}}) {
        o.samples = samples;
        const metrics::SurfaceScores s =
            infer::score_surface(geom::transform_mesh(gt, T), gt, T, o);
        std::printf("self, %zu samples: CD %.5f, F@0.05 %.4f, F@0.01 %.4f\n", samples, s.chamfer_l1,
                    s.f_scores[0].f, s.f_scores[1].f);
        ASSERT_EQ(s.f_scores.size(), 2u);
        EXPECT_EQ(s.f_scores[0].threshold, 0.05);
        EXPECT_EQ(s.f_scores[0].f, 1.0);
        EXPECT_GT(s.f_scores[1].f, samples == 20000 ? 0.93 : 0.999);
        EXPECT_LT(s.chamfer_l1, samples == 20000 ? 0.006 : 0.003);
    }

    const metrics::SurfaceScores none = infer::score_surface({}, gt, T, o);
    EXPECT_EQ(none.f_scores[0].f, 0.0);
    EXPECT_EQ(none.f_scores[1].recall, 0.0);
    EXPECT_TRUE(std::isinf(none.chamfer_l1));
    EXPECT_THROW(infer::score_surface(gt, {}, T, o), InvalidArgument);
}

// The whole pose source on a random tiny network: N entries back, each a camera in source pixels
// or a reason; the same seed gives the same cameras. No accuracy is claimed.
TEST(InferPoseSource, RunsEndToEndOnATinyNetwork) {
    Context& ctx = context();
    TinyNet t(ctx, 1);
    const int I = t.c.image_size;
    int calls = 0;
    const infer::ViewPreparer prepare = [&](const eval::EvalScene&, const std::vector<int>& views) {
        ++calls;
        std::vector<infer::PreparedView> out;
        for (int v : views) {
            infer::PreparedView p;
            p.rgb = random_floats(static_cast<std::size_t>(I * I * 3),
                                  static_cast<std::uint32_t>(40 + v), 0.f, 1.f);
            p.box = {10.0 + v, 20.0, 100.0};
            p.source_width = 200;
            p.source_height = 150;
            out.push_back(p);
        }
        return out;
    };
    infer::ModelPoseSourceOptions options;
    options.sampler = {diffusion::SamplerKind::ddim, 3, 0};
    infer::ModelPoseSource source(ctx, t.net, prepare, options);
    EXPECT_EQ(source.name(), "gcray");
    eval::EvalScene scene;
    scene.name = "random";
    scene.cameras.resize(4);
    const std::vector<int> views = {2, 0, 3};
    const eval::Prediction p = source.predict(scene, views, 7, false);
    EXPECT_EQ(calls, 1);
    ASSERT_EQ(p.cameras.size(), views.size());
    EXPECT_EQ(source.last_rays().size(), views.size() * 4 * 7); // S = 2 in the tiny config
    int recovered = 0;
    for (const std::optional<Camera>& c : p.cameras)
        if (c) {
            ++recovered;
            EXPECT_EQ(c->width, 200);
            EXPECT_EQ(c->height, 150);
            EXPECT_TRUE(c->R.allFinite() && c->t.allFinite() && c->K.allFinite());
        }
    std::printf("status %s, %d of %zu cameras, reason: %s, %.3f s\n", p.status.c_str(), recovered,
                views.size(), p.reason.c_str(), p.wall_s);
    EXPECT_EQ(recovered == 0, p.failed);
    EXPECT_EQ(p.reason.empty(), recovered == static_cast<int>(views.size()));
    EXPECT_GT(p.wall_s, 0.0);
    const eval::Prediction again = source.predict(scene, views, 7, false);
    for (std::size_t i = 0; i < views.size(); ++i) {
        ASSERT_EQ(again.cameras[i].has_value(), p.cameras[i].has_value());
        if (p.cameras[i]) {
            EXPECT_EQ(again.cameras[i]->R, p.cameras[i]->R);
        }
    }

    EXPECT_THROW(source.predict(scene, {0, 1, 2, 3}, 7, false), InvalidArgument); // max_views 3
    infer::ModelPoseSource short_views(ctx, t.net,
                                       [&](const eval::EvalScene& s, const std::vector<int>& v) {
                                           std::vector<infer::PreparedView> out = prepare(s, v);
                                           out.back().rgb.pop_back();
                                           return out;
                                       });
    EXPECT_THROW(short_views.predict(scene, views, 7, false), InvalidArgument);
    EXPECT_THROW(infer::ModelPoseSource(ctx, t.net, nullptr), InvalidArgument);
}

} // namespace
} // namespace gcray::test
