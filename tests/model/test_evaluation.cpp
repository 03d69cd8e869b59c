// The evaluation protocol on cases with known answers: ground truth without noise scores exactly
// 1 for every metric and N, large noise scores below 1, subsets are deterministic per seed and
// cover each N, and the unregistered-view rule gives exact hit counts for a source that drops a
// camera (and equals metrics::pose_scores when none is dropped), and predicted meshes get the
// surface scores (a perfect mesh F = 1, an empty one a miss).
#include "model/eval/evaluation.hpp"
#include "model/eval/pose_sources.hpp"
#include "model/geometry/mesh_primitives.hpp"
#include "model/geometry/normalize.hpp"
#include "model/geometry/rotation.hpp"
#include "model/metrics/pose_metrics.hpp"
#include "model/scenes/camera_sampling.hpp"
#include "runtime/error.hpp"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <set>

namespace e = gcray::eval;
using gcray::InvalidArgument;
using gcray::geom::Camera;

namespace {

// Cameras looking exactly at the origin, so the GT scene centre (the origin) is also the
// least-squares point nearest the axes and a perfect prediction is perfect in every metric.
e::EvalScene scene(std::uint64_t seed, int views) {
    gcray::scenes::CameraRanges ranges;
    ranges.target_jitter = 0.0;
    e::EvalScene s;
    s.name = "scene_" + std::to_string(seed);
    s.cameras = gcray::scenes::sample_cameras(seed, views, 64, 64, ranges);
    return s;
}

// Ground truth with the cameras at `drop` (subset positions) left out.
class DroppingSource : public e::PoseSource {
  public:
    explicit DroppingSource(std::vector<size_t> drop) : drop_(std::move(drop)) {}
    std::string name() const override { return "drop"; }
    e::Prediction predict(const e::EvalScene& s, const std::vector<int>& views, std::uint64_t,
                          bool) override {
        e::Prediction p;
        for (size_t i = 0; i < views.size(); ++i)
            if (std::find(drop_.begin(), drop_.end(), i) == drop_.end())
                p.cameras.emplace_back(s.cameras[static_cast<size_t>(views[i])]);
            else
                p.cameras.emplace_back(std::nullopt);
        return p;
    }

  private:
    std::vector<size_t> drop_;
};

// Ground truth cameras, and a mesh: the GT surface moved into each subset's normalised frame
// (a perfect surface), except on odd calls, which predict an empty mesh; no mesh when none is
// asked for. It records whether each call asked for one.
class MeshSource : public e::PoseSource {
  public:
    std::string name() const override { return "mesh"; }
    bool predicts_mesh() const override { return true; }
    e::Prediction predict(const e::EvalScene& s, const std::vector<int>& views, std::uint64_t,
                          bool want_mesh) override {
        asked.push_back(want_mesh);
        e::Prediction p;
        std::vector<Camera> gt;
        for (const int v : views) {
            gt.push_back(s.cameras[static_cast<size_t>(v)]);
            p.cameras.emplace_back(gt.back());
        }
        const bool odd = calls_++ % 2 == 1;
        if (!want_mesh) // not scored: none made (a scene without a surface has none to copy)
            return p;
        gcray::geom::NormalizeOptions frame;
        frame.centre = s.centre;
        p.mesh = odd ? gcray::geom::TriangleMesh{}
                     : gcray::geom::transform_mesh(*s.surface,
                                                   gcray::geom::normalizing_transform(gt, frame));
        return p;
    }
    std::vector<bool> asked;

  private:
    int calls_ = 0;
};

class ThrowingSource : public e::PoseSource {
  public:
    std::string name() const override { return "throws"; }
    e::Prediction predict(const e::EvalScene&, const std::vector<int>&, std::uint64_t,
                          bool) override {
        throw std::runtime_error("boom");
    }
};

} // namespace

TEST(Evaluation, NoiselessGroundTruthScoresExactlyOne) {
    e::GtNoisePoseSource exact(e::parse_gt_noise("0"));
    const e::EvalResult r = e::evaluate({scene(1, 8), scene(2, 8)}, {&exact}, {2, 8, 3, 7, {}});
    ASSERT_EQ(r.aggregates.size(), 7u);
    EXPECT_EQ(r.subsets.size(), 2u * 7u * 3u);
    for (const e::Aggregate& a : r.aggregates) {
        EXPECT_EQ(a.subsets, 6) << "N=" << a.n;
        EXPECT_EQ(a.registered, a.cameras);
        EXPECT_DOUBLE_EQ(a.rotation_accuracy, 1.0) << "N=" << a.n;
        EXPECT_DOUBLE_EQ(a.translation_accuracy, 1.0) << "N=" << a.n;
        EXPECT_DOUBLE_EQ(a.centre_accuracy, 1.0) << "N=" << a.n;
    }
}

TEST(Evaluation, LargeNoiseScoresBelowOne) {
    // 30 degrees per camera: most pairs are off by more than 15 degrees; centres move by ~0.5.
    e::GtNoisePoseSource noisy(e::parse_gt_noise("30"));
    const e::EvalResult r = e::evaluate({scene(3, 8), scene(4, 8)}, {&noisy}, {2, 8, 3, 0, {}});
    for (const e::Aggregate& a : r.aggregates) {
        EXPECT_LT(a.rotation_accuracy, 1.0) << "N=" << a.n;
        EXPECT_LT(a.translation_accuracy, 1.0) << "N=" << a.n;
        EXPECT_GE(a.rotation_accuracy, 0.0);
    }
    // Exactly 30 degrees about a random axis per camera: every camera's rotation error is 30.
    const e::EvalScene s = scene(5, 4);
    const e::Prediction p = noisy.predict(s, {0, 1, 2, 3}, 11, false);
    for (size_t i = 0; i < 4; ++i) {
        const Camera gt = s.cameras[i];
        // Compare the relative rotation to camera 0, which the normalised frame preserves.
        if (i > 0) {
            const double angle = gcray::geom::rotation_angle_deg(p.cameras[i]->R, p.cameras[0]->R);
            const double gt_angle = gcray::geom::rotation_angle_deg(gt.R, s.cameras[0].R);
            EXPECT_LE(std::abs(angle - gt_angle), 60.0 + 1e-9);
        }
    }
}

TEST(Evaluation, GtNoiseSpecParametrisation) {
    const e::GtNoise one = e::parse_gt_noise("5");
    EXPECT_DOUBLE_EQ(one.rotation_deg, 5.0);
    EXPECT_NEAR(one.centre_sigma, 5.0 * 3.14159265358979323846 / 180.0, 1e-15);
    const e::GtNoise two = e::parse_gt_noise("2,0.03");
    EXPECT_DOUBLE_EQ(two.rotation_deg, 2.0);
    EXPECT_DOUBLE_EQ(two.centre_sigma, 0.03);
    EXPECT_DOUBLE_EQ(e::parse_gt_noise("").rotation_deg, 0.0);
    EXPECT_THROW(e::parse_gt_noise("-1"), InvalidArgument);
    EXPECT_THROW(e::parse_gt_noise("abc"), InvalidArgument);
    EXPECT_THROW(e::parse_gt_noise("1,"), InvalidArgument);
    EXPECT_THROW(e::parse_gt_noise("nan"), InvalidArgument);
}

TEST(Evaluation, SubsetsAreDeterministicAndCoverEachN) {
    for (int n = 2; n <= 8; ++n) {
        const auto a = e::view_subsets(8, n, 5, 42, "proc_000001");
        const auto b = e::view_subsets(8, n, 5, 42, "proc_000001");
        EXPECT_EQ(a, b);
        ASSERT_EQ(a.size(), 5u);
        for (int v = 0; v < n; ++v)
            EXPECT_EQ(a[0][static_cast<size_t>(v)], v) << "subset 0 is views 0..N-1";
        for (const auto& subset : a) {
            ASSERT_EQ(subset.size(), static_cast<size_t>(n));
            const std::set<int> unique(subset.begin(), subset.end());
            EXPECT_EQ(unique.size(), subset.size());
            EXPECT_GE(*unique.begin(), 0);
            EXPECT_LT(*unique.rbegin(), 8);
        }
    }
    EXPECT_NE(e::view_subsets(8, 4, 5, 42, "a"), e::view_subsets(8, 4, 5, 43, "a"));
    EXPECT_NE(e::view_subsets(8, 4, 5, 42, "a"), e::view_subsets(8, 4, 5, 42, "b"));
    EXPECT_THROW(e::view_subsets(4, 5, 1, 0, "x"), InvalidArgument);
    EXPECT_THROW(e::view_subsets(8, 1, 1, 0, "x"), InvalidArgument);
    EXPECT_THROW(e::view_subsets(8, 2, 0, 0, "x"), InvalidArgument);
}

TEST(Evaluation, ScenesWithFewerViewsSkipLargerN) {
    e::GtNoisePoseSource exact(e::GtNoise{});
    const e::EvalResult r = e::evaluate({scene(6, 3)}, {&exact}, {2, 4, 2, 0, {}});
    ASSERT_EQ(r.aggregates.size(), 3u);
    EXPECT_EQ(r.aggregates[0].subsets, 2);
    EXPECT_EQ(r.aggregates[1].subsets, 2);
    EXPECT_EQ(r.aggregates[2].subsets, 0);
}

TEST(Evaluation, UnregisteredViewsAreMisses) {
    const e::EvalScene s = scene(7, 4);
    std::vector<std::optional<Camera>> pred(s.cameras.begin(), s.cameras.end());
    // All registered: the same as the metrics on the full set.
    const e::PartialScores full = e::score_with_failures(pred, s.cameras, Eigen::Vector3d::Zero());
    const gcray::metrics::PoseScores ref =
        gcray::metrics::pose_scores(s.cameras, s.cameras, std::nullopt, Eigen::Vector3d::Zero());
    EXPECT_DOUBLE_EQ(full.rotation_accuracy(), ref.rotation.accuracy);
    EXPECT_DOUBLE_EQ(full.translation_accuracy(), ref.translation.accuracy);
    EXPECT_DOUBLE_EQ(full.centre_accuracy(), ref.centre.accuracy);

    // Camera 2 missing: 3*2 of 12 ordered pairs, cameras 1 and 3 of 3 others, 3 of 4 centres.
    pred[2] = std::nullopt;
    const e::PartialScores one = e::score_with_failures(pred, s.cameras, Eigen::Vector3d::Zero());
    EXPECT_EQ(one.registered, 3);
    EXPECT_EQ(one.rotation_hits, 6);
    EXPECT_EQ(one.rotation_total, 12);
    EXPECT_DOUBLE_EQ(one.rotation_accuracy(), 0.5);
    EXPECT_EQ(one.translation_hits, 2);
    EXPECT_EQ(one.translation_total, 3);
    EXPECT_EQ(one.centre_hits, 3);
    EXPECT_DOUBLE_EQ(one.centre_accuracy(), 0.75);

    // Pair errors sit at fixed positions: with camera 2 missing and camera 1 turned by 40
    // degrees, 180 wherever camera 2 takes part, 40 where camera 1 does, 0 elsewhere.
    std::vector<std::optional<Camera>> turned = pred;
    turned[1]->R =
        Eigen::AngleAxisd(40.0 * M_PI / 180.0, Eigen::Vector3d::UnitZ()).matrix() * turned[1]->R;
    const e::PartialScores pairs =
        e::score_with_failures(turned, s.cameras, Eigen::Vector3d::Zero());
    ASSERT_EQ(pairs.rotation_errors_deg.size(), 12u);
    std::vector<bool> seen(12, false);
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) {
            if (i == j)
                continue;
            const std::size_t k = e::rotation_pair_index(i, j, 4);
            ASSERT_LT(k, 12u);
            EXPECT_FALSE(seen[k]);
            seen[k] = true;
            const double want = (i == 2 || j == 2) ? 180.0 : (i == 1 || j == 1) ? 40.0 : 0.0;
            EXPECT_NEAR(pairs.rotation_errors_deg[k], want, 1e-6) << i << "," << j;
        }

    // Camera 0 missing: camera 1 becomes the frame; the others still score.
    pred[2] = s.cameras[2];
    pred[0] = std::nullopt;
    const e::PartialScores first = e::score_with_failures(pred, s.cameras, Eigen::Vector3d::Zero());
    EXPECT_EQ(first.rotation_hits, 6);
    EXPECT_EQ(first.translation_hits, 2);
    EXPECT_EQ(first.centre_hits, 3);

    // One camera left: nothing to compare, every metric is 0.
    pred = {s.cameras[0], std::nullopt, std::nullopt, std::nullopt};
    const e::PartialScores lone = e::score_with_failures(pred, s.cameras, Eigen::Vector3d::Zero());
    EXPECT_EQ(lone.rotation_accuracy() + lone.translation_accuracy() + lone.centre_accuracy(), 0.0);

    EXPECT_THROW(e::score_with_failures({s.cameras[0]}, {s.cameras[0]}, std::nullopt),
                 InvalidArgument);
    EXPECT_THROW(e::score_with_failures(pred, {s.cameras[0], s.cameras[1]}, std::nullopt),
                 InvalidArgument);
}

TEST(Evaluation, DroppingSourceGivesExactAggregates) {
    // Always drop subset position 1: at N, (N-1)(N-2) of N(N-1) pairs, N-2 of N-1, N-1 of N.
    DroppingSource drop({1});
    const e::EvalResult r = e::evaluate({scene(8, 8)}, {&drop}, {2, 8, 2, 3, {}});
    for (const e::Aggregate& a : r.aggregates) {
        const double n = a.n;
        EXPECT_NEAR(a.rotation_accuracy, (n - 2.0) / n, 1e-12) << "N=" << a.n;
        EXPECT_NEAR(a.translation_accuracy, (n - 2.0) / (n - 1.0), 1e-12) << "N=" << a.n;
        EXPECT_NEAR(a.centre_accuracy, n == 2 ? 0.0 : (n - 1.0) / n, 1e-12) << "N=" << a.n;
        EXPECT_EQ(a.registered, a.cameras - a.subsets);
        // Every pair's angle is kept: the pooled acc@15 is the mean of the subsets' (equal pair
        // counts), the 2/N of pairs with the dropped camera count 180, the others 0, so the upper
        // median is 180 up to N = 4 and 0 beyond.
        EXPECT_EQ(a.rotation_pairs.pairs, a.subsets * a.n * (a.n - 1)) << "N=" << a.n;
        EXPECT_NEAR(a.rotation_pairs.acc_15, a.rotation_accuracy, 1e-12) << "N=" << a.n;
        EXPECT_EQ(a.rotation_pairs.median_deg > 90.0, a.n <= 4) << "N=" << a.n;
    }
    for (const e::SubsetResult& s : r.subsets)
        EXPECT_EQ(s.rotation_errors_deg.size(), static_cast<std::size_t>(s.n * (s.n - 1)));
}

// Two methods run apart and merged give the joint run's aggregates; reports of another protocol
// or with a method twice are refused, naming the report.
TEST(Evaluation, MergedReportsEqualTheJointRun) {
    const std::vector<e::EvalScene> scenes{scene(3, 6), scene(4, 6)};
    const e::EvalOptions o{2, 5, 2, 9, {}};
    e::GtNoisePoseSource noisy(e::parse_gt_noise("20"));
    DroppingSource drop({1});
    const e::EvalResult joint = e::evaluate(scenes, {&noisy, &drop}, o);
    const e::EvalResult a = e::evaluate(scenes, {&noisy}, o), b = e::evaluate(scenes, {&drop}, o);
    const e::EvalResult m = e::merge_results({a, b}, {"a.json", "b.json"});
    EXPECT_EQ(m.methods, joint.methods);
    EXPECT_EQ(m.subsets.size(), joint.subsets.size());
    ASSERT_EQ(m.aggregates.size(), joint.aggregates.size());
    for (std::size_t i = 0; i < m.aggregates.size(); ++i) {
        const e::Aggregate &x = m.aggregates[i], &y = joint.aggregates[i];
        EXPECT_EQ(x.method, y.method);
        EXPECT_EQ(x.n, y.n);
        EXPECT_EQ(x.subsets, y.subsets);
        EXPECT_EQ(x.registered, y.registered);
        EXPECT_DOUBLE_EQ(x.rotation_accuracy, y.rotation_accuracy);
        EXPECT_DOUBLE_EQ(x.translation_accuracy, y.translation_accuracy);
        EXPECT_DOUBLE_EQ(x.centre_accuracy, y.centre_accuracy);
        EXPECT_EQ(x.rotation_pairs.pairs, y.rotation_pairs.pairs);
        EXPECT_DOUBLE_EQ(x.rotation_pairs.median_deg, y.rotation_pairs.median_deg);
        EXPECT_DOUBLE_EQ(x.rotation_pairs.acc_30, y.rotation_pairs.acc_30);
    }
    // A part whose subsets lack their angles (an older report) leaves its medians unknown.
    e::EvalResult old = b;
    for (e::SubsetResult& s : old.subsets)
        s.rotation_errors_deg.clear();
    EXPECT_EQ(
        e::merge_results({a, old}, {"a.json", "b.json"}).aggregates.back().rotation_pairs.pairs, 0);
    EXPECT_GT(m.aggregates[0].rotation_pairs.pairs, 0);
    EXPECT_GT(m.aggregates[0].rotation_accuracy, 0.0); // the noisy rows are not all zero
    EXPECT_LT(m.aggregates[0].rotation_accuracy, 1.0);

    const auto refused = [](const std::vector<e::EvalResult>& parts, const std::string& want) {
        try {
            e::merge_results(parts, {"a.json", "b.json"});
        } catch (const gcray::InvalidArgument& err) {
            return std::string(err.what()).find(want) != std::string::npos;
        }
        return false;
    };
    EXPECT_TRUE(refused({a, a}, "b.json: method gt-noise:20"));
    e::EvalOptions other_seed = o;
    other_seed.seed = 10;
    EXPECT_TRUE(refused({a, e::evaluate(scenes, {&drop}, other_seed)}, "b.json: seed 10"));
    EXPECT_TRUE(refused({a, e::evaluate({scenes[0]}, {&drop}, o)}, "b.json: other scenes"));
    e::EvalOptions fewer_n = o;
    fewer_n.n_max = 4;
    EXPECT_TRUE(refused({a, e::evaluate(scenes, {&drop}, fewer_n)}, "b.json: other N"));
}

TEST(Evaluation, ThrowingSourceIsAFailedSubsetNotACrash) {
    ThrowingSource bad;
    const e::EvalResult r = e::evaluate({scene(9, 3)}, {&bad}, {2, 3, 1, 0, {}});
    ASSERT_EQ(r.subsets.size(), 2u);
    for (const e::SubsetResult& s : r.subsets) {
        EXPECT_EQ(s.status, "error");
        EXPECT_EQ(s.reason, "boom");
        EXPECT_EQ(s.rotation_accuracy, 0.0);
    }
    EXPECT_EQ(r.aggregates[0].failed, 1);
    EXPECT_THROW(e::evaluate({}, {&bad}, {}), InvalidArgument);
    EXPECT_THROW(e::evaluate({scene(9, 3)}, {}, {}), InvalidArgument);
    EXPECT_THROW(e::evaluate({scene(9, 3)}, {&bad}, {1, 3, 1, 0, {}}), InvalidArgument);
}

TEST(Evaluation, FloorPredictsTheMeanPose) {
    e::FloorPoseSource floor(200);
    EXPECT_TRUE(gcray::geom::is_rotation(floor.mean_relative_pose().R, 1e-9));
    const e::EvalScene s = scene(10, 5);
    const e::Prediction p = floor.predict(s, {3, 1, 4}, 0, false);
    ASSERT_EQ(p.cameras.size(), 3u);
    EXPECT_TRUE(p.cameras[0]->R.isIdentity(0.0));
    EXPECT_EQ(p.cameras[0]->t, Eigen::Vector3d(0.0, 0.0, 1.0));
    EXPECT_EQ(p.cameras[1]->R, p.cameras[2]->R);
    EXPECT_EQ(p.cameras[1]->t, p.cameras[2]->t);
    const e::EvalResult r = e::evaluate({s}, {&floor}, {2, 5, 2, 0, {}});
    for (const e::Aggregate& a : r.aggregates) {
        EXPECT_GE(a.rotation_accuracy, 0.0);
        EXPECT_LE(a.rotation_accuracy, 1.0);
    }
}

// Surfaces: the perfect mesh scores F = 1 and a CD near 0, an empty one is a miss counted apart
// from the distance means; a source without meshes and a scene without a GT surface get none.
TEST(Evaluation, SurfaceScoresOfPredictedMeshes) {
    e::EvalScene s = scene(12, 4);
    s.surface = std::make_shared<const gcray::geom::TriangleMesh>(
        gcray::geom::box_mesh(Eigen::Vector3d(0.3, 0.2, 0.25), Eigen::Vector3d(0.05, 0, -0.02)));
    MeshSource mesh;
    DroppingSource plain({});
    e::EvalOptions o;
    o.n_min = 2;
    o.n_max = 3;
    o.subsets = 2;
    o.surface_samples = 20000;
    const e::EvalResult r = e::evaluate({s}, {&mesh, &plain}, o);
    int perfect = 0, empty = 0;
    for (const e::SubsetResult& x : r.subsets) {
        if (x.method == "drop") {
            EXPECT_FALSE(x.surface);
            continue;
        }
        ASSERT_TRUE(x.surface);
        if (x.surface_empty) {
            ++empty;
            EXPECT_EQ(x.f_score_05, 0.0);
            EXPECT_FALSE(std::isfinite(x.chamfer_l1));
        } else {
            ++perfect;
            EXPECT_DOUBLE_EQ(x.f_score_05, 1.0);
            EXPECT_LT(x.chamfer_l1, 0.01);
            EXPECT_GT(x.normal_consistency, 0.95); // sample normals disagree at the edges
        }
    }
    EXPECT_EQ(perfect, 2);
    EXPECT_EQ(empty, 2);
    for (const e::Aggregate& a : r.aggregates) {
        if (a.method == "drop") {
            EXPECT_EQ(a.surfaces, 0);
            continue;
        }
        EXPECT_EQ(a.surfaces, 2);
        EXPECT_EQ(a.empty_surfaces, 1);
        EXPECT_DOUBLE_EQ(a.f_score_05, 0.5); // one perfect, one empty
        EXPECT_LT(a.chamfer_l1, 0.01);       // over the non-empty one only
    }
    // A source with meshes that throws: its subsets are surface misses, not dropped.
    struct ThrowingMeshSource : ThrowingSource {
        bool predicts_mesh() const override { return true; }
    } throws;
    const e::EvalResult failed = e::evaluate({s}, {&throws}, o);
    for (const e::SubsetResult& x : failed.subsets) {
        EXPECT_TRUE(x.surface);
        EXPECT_TRUE(x.surface_empty);
        EXPECT_EQ(x.f_score_05, 0.0);
    }
    EXPECT_EQ(failed.aggregates[0].surfaces, 2);
    EXPECT_EQ(failed.aggregates[0].empty_surfaces, 2);
    // --surface-subsets 1: subset 0 of each N is scored (the perfect mesh: calls alternate), the
    // other is not; poses still cover both; a note says so.
    e::EvalOptions first = o;
    first.surface_subsets = 1;
    MeshSource fresh;
    const e::EvalResult limited = e::evaluate({s}, {&fresh}, first);
    ASSERT_EQ(limited.subsets.size(), 4u);
    // Only the scored subsets ask for a mesh (two N, subsets 0 and 1 each).
    EXPECT_EQ(fresh.asked, (std::vector<bool>{true, false, true, false}));
    for (const e::SubsetResult& x : limited.subsets) {
        EXPECT_EQ(x.surface, x.subset == 0);
        EXPECT_FALSE(x.surface_empty);
    }
    for (const e::Aggregate& a : limited.aggregates) {
        EXPECT_EQ(a.subsets, 2);
        EXPECT_EQ(a.surfaces, 1);
        EXPECT_DOUBLE_EQ(a.f_score_05, 1.0);
    }
    bool noted = false;
    for (const std::string& note : limited.notes)
        noted = noted || note.find("first 1 subset") != std::string::npos;
    EXPECT_TRUE(noted);
    first.surface_subsets = -1;
    EXPECT_THROW(e::evaluate({s}, {&fresh}, first), gcray::InvalidArgument);
    // A scene without a GT surface: no surface scores even for a source with meshes, and no
    // mesh is asked for.
    e::EvalScene bare = scene(12, 4);
    MeshSource unscored;
    const e::EvalResult none = e::evaluate({bare}, {&unscored}, o);
    ASSERT_EQ(none.subsets.size(), 4u);
    for (const e::SubsetResult& x : none.subsets)
        EXPECT_FALSE(x.surface);
    EXPECT_EQ(unscored.asked, std::vector<bool>(4, false));
}
