// Pose metrics on cases with known answers: identical and similarity-transformed rigs score
// perfectly, a camera rotated by a known angle gives exactly that angle for its pairs, a camera
// moved by a known amount flips exactly its translation hit at the threshold, and Umeyama
// recovers a known similarity.
#include "model/metrics/pose_metrics.hpp"
#include "model/scenes/camera_sampling.hpp"
#include "model/scenes/random.hpp"
#include "runtime/error.hpp"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <cmath>

using Eigen::Matrix3d;
using Eigen::Vector3d;
using gcray::InvalidArgument;
using gcray::geom::Camera;
using gcray::scenes::SplitMix64;
namespace m = gcray::metrics;

namespace {

constexpr double deg = 3.14159265358979323846 / 180.0;

std::vector<Camera> rig(std::uint64_t seed, int n) {
    return gcray::scenes::sample_cameras(seed, n, 64, 64);
}

Vector3d random_axis(SplitMix64& rng) {
    for (;;) {
        const Vector3d p(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
        if (p.squaredNorm() <= 1.0 && p.squaredNorm() > 1e-4)
            return p.normalized();
    }
}

Matrix3d random_rotation(SplitMix64& rng) {
    return Eigen::AngleAxisd(rng.uniform(0.1, 3.0), random_axis(rng)).toRotationMatrix();
}

// The same camera with centre c' = centre + shift (rotation kept).
Camera moved(const Camera& c, const Vector3d& shift) {
    Camera out = c;
    out.t = -c.R * (c.centre() + shift);
    return out;
}

// The rig seen in a world mapped by x -> s G x + b (a similarity): R' = R G^T, c' = s G c + b.
std::vector<Camera> similar(const std::vector<Camera>& cameras, double s, const Matrix3d& G,
                            const Vector3d& b) {
    std::vector<Camera> out = cameras;
    for (auto& c : out) {
        const Vector3d centre = s * (G * c.centre()) + b;
        c.R = c.R * G.transpose();
        c.t = -c.R * centre;
    }
    return out;
}

} // namespace

TEST(RotationAccuracy, IdenticalCamerasScorePerfectly) {
    const auto gt = rig(1, 8);
    const auto r = m::rotation_accuracy(gt, gt);
    EXPECT_EQ(r.accuracy, 1.0);
    ASSERT_EQ(r.angle_deg.size(), 64u);
    for (double a : r.angle_deg)
        EXPECT_LT(a, 1e-9);
}

TEST(RotationAccuracy, OneCameraRotatedByAKnownAngle) {
    const int n = 6, k = 3;
    const auto gt = rig(2, n);
    SplitMix64 rng(2);
    for (double angle : {10.0, 20.0, 90.0, 179.0}) {
        for (bool camera_frame : {true, false}) {
            auto pred = gt;
            const Matrix3d Q = Eigen::AngleAxisd(angle * deg, random_axis(rng)).toRotationMatrix();
            pred[k].R = camera_frame ? Matrix3d(Q * gt[k].R) : Matrix3d(gt[k].R * Q);
            const auto r = m::rotation_accuracy(pred, gt);
            for (int i = 0; i < n; ++i) {
                for (int j = 0; j < n; ++j) {
                    const double expected = (i != j && (i == k || j == k)) ? angle : 0.0;
                    EXPECT_NEAR(r.angle_deg[i * n + j], expected, 1e-9) << i << ", " << j;
                }
            }
            // 2 (n - 1) of the n (n - 1) ordered pairs involve camera k.
            const double expected = angle < 15.0 ? 1.0 : 1.0 - 2.0 / n;
            EXPECT_NEAR(r.accuracy, expected, 1e-15) << angle;
        }
    }
}

TEST(RotationAccuracy, InvariantToAGlobalSimilarity) {
    const auto gt = rig(3, 5);
    SplitMix64 rng(3);
    const auto pred = similar(gt, 2.7, random_rotation(rng), {1, -2, 0.5});
    const auto r = m::rotation_accuracy(pred, gt);
    EXPECT_EQ(r.accuracy, 1.0);
    for (double a : r.angle_deg)
        EXPECT_LT(a, 1e-6);
}

TEST(TranslationAccuracy, IdenticalAndSimilarRigsScorePerfectly) {
    const auto gt = rig(4, 8);
    auto r = m::translation_accuracy(gt, gt);
    EXPECT_EQ(r.accuracy, 1.0);
    for (double e : r.centre_error)
        EXPECT_LT(e, 1e-12);
    // The default scene centre (nearest point to the optical axes) moves with the rig, so a
    // similarity-transformed prediction has the same normalised centres.
    SplitMix64 rng(4);
    r = m::translation_accuracy(similar(gt, 0.3, random_rotation(rng), {5, 1, -3}), gt);
    EXPECT_EQ(r.accuracy, 1.0);
    for (double e : r.centre_error)
        EXPECT_LT(e, 1e-9);
}

// With the scene centres given, moving camera k >= 1 by D in the world moves its normalised
// centre by D * scale (the normalising similarity's scale, 1 / depth of the centre before camera
// 0) and nothing else, so the hit flips exactly at the threshold.
TEST(TranslationAccuracy, OneCameraMovedFlipsExactlyItsHit) {
    const int n = 7, k = 4;
    const auto gt = rig(5, n);
    const Vector3d origin = Vector3d::Zero();
    gcray::geom::NormalizeOptions options;
    options.centre = origin;
    const double unit = 1.0 / gcray::geom::normalizing_transform(gt, options).scale;
    SplitMix64 rng(5);
    for (double shift : {0.09, 0.11, 0.5}) {
        auto pred = gt;
        pred[k] = moved(gt[k], shift * unit * random_axis(rng));
        const auto r = m::translation_accuracy(pred, gt, 0.1, origin, origin);
        EXPECT_TRUE(r.predicted_frame_error.empty());
        for (int i = 0; i < n; ++i)
            EXPECT_NEAR(r.centre_error[i], i == k ? shift : 0.0, 1e-12) << i;
        EXPECT_NEAR(r.accuracy, shift < 0.1 ? 1.0 : 1.0 - 1.0 / (n - 1), 1e-15);
    }
}

// The frame is the library's (geom::normalize_cameras): an already normalised ground truth
// compares equal to its world version, and camera 0 has no error in any case.
TEST(TranslationAccuracy, UsesTheNormalisedFrameOfSectionFour) {
    const auto gt = rig(6, 5);
    const auto normalised = gcray::geom::normalize_cameras(gt).cameras;
    EXPECT_LT((normalised[0].t - Vector3d(0, 0, 1)).norm(), 1e-12);
    const auto r = m::translation_accuracy(normalised, gt);
    EXPECT_EQ(r.accuracy, 1.0);
    for (double e : r.centre_error)
        EXPECT_LT(e, 1e-12);
    auto wrong = gt;
    SplitMix64 rng(6);
    for (auto& c : wrong)
        c = moved(c, 0.5 * random_axis(rng));
    EXPECT_LT(m::translation_accuracy(wrong, gt).centre_error[0], 1e-12);
}

// Predicted cameras without a normalised frame are a failed prediction, not an error; ground
// truth without one is an error.
TEST(TranslationAccuracy, PredictionWithoutAFrameScoresZero) {
    std::vector<Camera> parallel;
    for (double x : {0.0, 1.0, 2.0})
        parallel.push_back(Camera::look_at({x, -3, 0}, {x, 0, 0}, Vector3d::UnitZ(), 0.7, 64, 64));
    const auto gt = rig(7, 3);
    const auto r = m::translation_accuracy(parallel, gt);
    EXPECT_EQ(r.accuracy, 0.0);
    EXPECT_FALSE(r.predicted_frame_error.empty());
    ASSERT_EQ(r.centre_error.size(), 3u);
    EXPECT_TRUE(std::isinf(r.centre_error[1]));
    EXPECT_THROW(m::translation_accuracy(gt, parallel), InvalidArgument);
    // A given centre behind camera 0 gives no frame either.
    const auto behind = m::translation_accuracy(gt, gt, 0.1, gt[0].centre() * 2.0, std::nullopt);
    EXPECT_EQ(behind.accuracy, 0.0);
    EXPECT_FALSE(behind.predicted_frame_error.empty());
    // With centres given, parallel axes are fine.
    EXPECT_EQ(m::translation_accuracy(parallel, parallel, 0.1, Vector3d(1, 0, 0), Vector3d(1, 0, 0))
                  .accuracy,
              1.0);
}

TEST(Umeyama, RecoversAKnownSimilarity) {
    SplitMix64 rng(7);
    for (bool planar : {false, true}) {
        const double s = 2.5;
        const Matrix3d G = random_rotation(rng);
        const Vector3d b(0.3, -1.2, 4.0);
        std::vector<Vector3d> from, to;
        for (int i = 0; i < 6; ++i) {
            Vector3d p(rng.uniform(-1, 1), rng.uniform(-1, 1), planar ? 0.0 : rng.uniform(-1, 1));
            from.push_back(p);
            to.push_back(s * (G * p) + b);
        }
        const auto sim = m::umeyama_similarity(from, to);
        EXPECT_NEAR(sim.scale, s, 1e-12);
        EXPECT_LT((sim.rotation - G).norm(), 1e-12);
        EXPECT_LT((sim.translation - b).norm(), 1e-12);
        EXPECT_NEAR(sim.rotation.determinant(), 1.0, 1e-12);
    }
    // No spread in `from`: scale 0, everything goes to the centroid of `to`.
    const auto flat = m::umeyama_similarity({Vector3d(1, 1, 1), Vector3d(1, 1, 1)},
                                            {Vector3d(0, 0, 0), Vector3d(2, 4, 6)});
    EXPECT_EQ(flat.scale, 0.0);
    EXPECT_LT((flat.apply(Vector3d(9, 9, 9)) - Vector3d(1, 2, 3)).norm(), 1e-15);
    EXPECT_THROW(m::umeyama_similarity({Vector3d::Zero()}, {}), InvalidArgument);
}

TEST(AlignedCentreAccuracy, PerfectUnderASimilarityAndTrivialForTwoCameras) {
    const auto gt = rig(8, 8);
    SplitMix64 rng(8);
    auto r = m::aligned_centre_accuracy(similar(gt, 4.0, random_rotation(rng), {1, 2, 3}), gt);
    EXPECT_EQ(r.accuracy, 1.0);
    for (double e : r.relative_error)
        EXPECT_LT(e, 1e-9);
    EXPECT_NEAR(r.alignment.scale, 0.25, 1e-12);
    // Two cameras anywhere (distinct centres): a similarity maps them onto the ground truth.
    const auto two = rig(9, 2);
    auto wild = two;
    wild[0] = moved(two[0], {10, -3, 2});
    wild[1] = moved(two[1], {-7, 0, 1});
    r = m::aligned_centre_accuracy(wild, two);
    EXPECT_EQ(r.accuracy, 1.0);
    for (double e : r.relative_error)
        EXPECT_LT(e, 1e-9);
}

TEST(AlignedCentreAccuracy, ACameraFarOffIsTheMiss) {
    const int n = 8, k = 5;
    const auto gt = rig(10, n);
    auto pred = gt;
    const auto reference = m::aligned_centre_accuracy(gt, gt);
    pred[k] = moved(gt[k], Vector3d(0.6, -0.3, 0.2).normalized() * 0.6 * reference.scene_scale);
    const auto r = m::aligned_centre_accuracy(pred, gt);
    EXPECT_GT(r.relative_error[k], 0.1);
    for (int i = 0; i < n; ++i) {
        if (i != k) {
            EXPECT_LT(r.relative_error[i], r.relative_error[k]);
        }
    }
    EXPECT_LE(r.accuracy, 1.0 - 1.0 / n);
    // The scene scale is the largest distance of a ground-truth centre from their centroid.
    Vector3d centroid = Vector3d::Zero();
    for (const auto& c : gt)
        centroid += c.centre() / n;
    double largest = 0.0;
    for (const auto& c : gt)
        largest = std::max(largest, (c.centre() - centroid).norm());
    EXPECT_NEAR(r.scene_scale, largest, 1e-12);
}

TEST(PoseMetrics, RejectBadInput) {
    const auto gt = rig(11, 4);
    EXPECT_THROW(m::rotation_accuracy(rig(11, 3), gt), InvalidArgument); // sizes differ
    EXPECT_THROW(m::rotation_accuracy(rig(11, 1), rig(11, 1)), InvalidArgument);
    auto bad = gt;
    bad[2].R(0, 0) = NAN;
    EXPECT_THROW(m::rotation_accuracy(bad, gt), InvalidArgument);
    bad = gt;
    bad[1].R *= 1.01; // not a rotation
    EXPECT_THROW(m::translation_accuracy(bad, gt), InvalidArgument);
    bad = gt;
    bad[3].t(1) = INFINITY;
    EXPECT_THROW(m::aligned_centre_accuracy(bad, gt), InvalidArgument);
    // All ground-truth centres in one place: no scene scale.
    std::vector<Camera> same(3, gt[0]);
    EXPECT_THROW(m::aligned_centre_accuracy(gt, rig(11, 3)), InvalidArgument);
    EXPECT_THROW(m::aligned_centre_accuracy(rig(11, 3), same), InvalidArgument);
    try {
        bad = gt;
        bad[1].R *= 1.01;
        m::rotation_accuracy(gt, bad);
        FAIL() << "expected an error";
    } catch (const InvalidArgument& e) {
        EXPECT_NE(std::string(e.what()).find("ground-truth camera 1"), std::string::npos)
            << e.what();
    }
}

TEST(PoseMetrics, AllThreeTogether) {
    const auto gt = rig(12, 5);
    const auto s = m::pose_scores(gt, gt, Vector3d::Zero(), Vector3d::Zero());
    EXPECT_EQ(s.rotation.accuracy, 1.0);
    EXPECT_EQ(s.translation.accuracy, 1.0);
    EXPECT_EQ(s.centre.accuracy, 1.0);
    EXPECT_EQ(s.rotation.threshold_deg, 15.0);
    EXPECT_EQ(s.translation.threshold, 0.1);
    EXPECT_EQ(s.centre.threshold, 0.1);
}
