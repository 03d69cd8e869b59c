// The training loop (train/trainer.hpp) on a small network: it overfits one scene (L_diff falls
// 100x, L_sdf 50x), the same seed gives bit-identical runs, a run stopped by SIGTERM leaves a
// loadable checkpoint and resumes to exactly the losses of an uninterrupted run, and resuming
// refuses a damaged checkpoint or one whose config is not the run's.
#include "io/atomic_file.hpp"
#include "io/checkpoint.hpp"
#include "io/train_checkpoint.hpp"
#include "runtime/error.hpp"
#include "tests/model/tiny_config.hpp"
#include "tests/support/test_context.hpp"
#include "train/batch_source.hpp"
#include "train/stop_signal.hpp"
#include "train/trainer.hpp"
#include "train/validation.hpp"

#include <gtest/gtest.h>

#include <csignal>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>

namespace {

namespace fs = std::filesystem;
using gcray::train::TrainerSetup;

// tiny's sizes, with an SDF that can hold a small object (the normalised object is 0.15-0.4 wide).
gcray::net::ModelConfig small_config() {
    gcray::net::ModelConfig c = gcray::test::tiny_config();
    c.max_views = 2;
    c.triplane.query_res = 8; // the planes' detail: Rq^2 cells bilinearly upsampled to R
    c.triplane.channels = 8;
    c.triplane.resolution = 16;
    c.triplane.bound = 0.6f;
    c.sdf.hidden = 32;
    c.loss.lambda_eik = 0.0f; // optional (DESIGN.md 6); at 0.1 it holds L_sdf ~4x higher here
    c.sdf.beta = 100.f;       // tiny's 10 smooths over more than the object's size
    return c;
}

class TrainerTest : public ::testing::Test {
  protected:
    void SetUp() override {
        root_ =
            fs::temp_directory_path() / ("gcray-trainer-" + std::to_string(std::random_device{}()));
        fs::create_directories(root_);
    }
    void TearDown() override {
        std::error_code ec;
        fs::remove_all(root_, ec);
        gcray::train::clear_stop_request();
    }

    // One scene of two views, N = 2 (both orders): small data.
    TrainerSetup setup(const std::string& run, int steps) {
        TrainerSetup s;
        s.run_dir = root_ / run;
        s.config = small_config();
        auto& o = s.options;
        o.data_dir = (root_ / "data").string();
        o.train_scenes = 1;
        o.val_scenes = 1;
        o.render_size = 64;
        o.scene_views = 2;
        o.n_min = o.n_max = 2;
        o.batch = 2;
        o.steps = steps;
        o.warmup_steps = 10;
        o.lr = 3e-3f;
        o.ema_decay = 0.9f;
        o.validate_every = 0;
        o.log_every = 10;
        o.examples.sdf_near = 96;
        o.examples.sdf_uniform = 32;
        o.examples.eik_near = 16;
        o.examples.eik_uniform = 16;
        std::ostringstream* sink = new std::ostringstream;
        sinks_.emplace_back(sink);
        s.out = sink;
        return s;
    }

    // Runs and returns the per-step losses.
    std::map<std::int64_t, std::vector<float>> run(TrainerSetup s,
                                                   std::int64_t raise_sigterm_at = -1) {
        std::map<std::int64_t, std::vector<float>> losses;
        s.on_step = [&](std::int64_t step, const std::vector<float>& l) {
            losses[step] = l;
            if (step == raise_sigterm_at)
                std::raise(SIGTERM);
        };
        result_ = gcray::train::run_training(gcray::test::context(), s);
        return losses;
    }

    fs::path root_;
    std::vector<std::unique_ptr<std::ostringstream>> sinks_;
    gcray::train::TrainResult result_;
};

TEST_F(TrainerTest, OverfitsOneScene) {
    TrainerSetup one = setup("overfit", 800);
    one.options.first_views = true; // one example: the same two views in the same order
    const auto losses = run(one);
    auto mean = [&](std::int64_t from, std::int64_t to, int k) {
        double sum = 0;
        for (std::int64_t s = from; s <= to; ++s)
            sum += losses.at(s)[static_cast<std::size_t>(k)];
        return sum / static_cast<double>(to - from + 1);
    };
    const double diff0 = mean(1, 5, gcray::net::kLossDiff),
                 diff1 = mean(791, 800, gcray::net::kLossDiff);
    const double sdf0 = mean(1, 5, gcray::net::kLossSdf),
                 sdf1 = mean(791, 800, gcray::net::kLossSdf);
    for (std::int64_t k = 100; k <= 800; k += 100)
        std::cout << "step " << k << ": L_diff " << mean(k - 9, k, gcray::net::kLossDiff)
                  << " L_sdf " << mean(k - 9, k, gcray::net::kLossSdf) << "\n";
    std::cout << "L_diff " << diff0 << " -> " << diff1 << ", L_sdf " << sdf0 << " -> " << sdf1
              << "\n";
    EXPECT_LT(diff1, diff0 / 100);
    // L_sdf levels off near 0.005 (2 % of the object's radius) at these plane sizes, 50-90x
    // below its start; L_diff falls > 1000x.
    EXPECT_LT(sdf1, sdf0 / 50);
}

TEST_F(TrainerTest, SameSeedSameRunAndSigtermResumesExactly) {
    const auto whole = run(setup("whole", 30));
    ASSERT_EQ(whole.size(), 30u);
    const std::string weights = (root_ / "whole" / "weights.safetensors").string();
    ASSERT_TRUE(fs::exists(weights));

    const auto again = run(setup("again", 30));
    for (const auto& [step, l] : whole)
        EXPECT_TRUE(gcray::test::bit_identical(l, again.at(step))) << "step " << step;

    // SIGTERM at step 12: a checkpoint at 12 that loads as weights, then --resume.
    const auto first = run(setup("split", 30), 12);
    EXPECT_EQ(result_.outcome, gcray::train::TrainOutcome::stopped);
    EXPECT_EQ(result_.step, 12);
    gcray::train::clear_stop_request();
    const fs::path ck = gcray::io::train_checkpoint_path(root_ / "split", 12);
    ASSERT_TRUE(fs::exists(ck));
    {
        gcray::net::GCRayNet probe(gcray::test::context(),
                                   gcray::io::checkpoint_config(ck.string()), {2, 128, 32});
        EXPECT_NO_THROW(gcray::io::load_weights(gcray::test::context(), probe, ck.string()));
    }
    TrainerSetup resume = setup("split", 30);
    resume.resume = true;
    const auto second = run(resume);
    EXPECT_EQ(result_.outcome, gcray::train::TrainOutcome::finished);
    ASSERT_EQ(first.size(), 12u);
    ASSERT_EQ(second.size(), 18u);
    for (const auto& [step, l] : second)
        EXPECT_TRUE(gcray::test::bit_identical(l, whole.at(step))) << "step " << step;
    EXPECT_EQ(gcray::io::read_file_bytes((root_ / "split" / "weights.safetensors").string()),
              gcray::io::read_file_bytes(weights));
}

// A step budget stops the run at its step on the full schedule's learning rates; resuming without
// it goes on to exactly the uninterrupted run. A budget beyond the schedule is refused.
TEST_F(TrainerTest, StepBudgetStopsAndResumeGoesOnExactly) {
    const auto whole = run(setup("whole", 20));
    TrainerSetup part = setup("part", 20);
    part.options.stop_at_step = 8;
    const auto first = run(part);
    EXPECT_EQ(result_.outcome, gcray::train::TrainOutcome::step_budget);
    EXPECT_EQ(result_.step, 8);
    ASSERT_EQ(first.size(), 8u);
    ASSERT_TRUE(fs::exists(gcray::io::train_checkpoint_path(root_ / "part", 8)));
    for (const auto& [step, l] : first)
        EXPECT_TRUE(gcray::test::bit_identical(l, whole.at(step))) << "step " << step;
    TrainerSetup resume = setup("part", 20);
    resume.resume = true;
    resume.resume_stop_at_step = 0; // lifted
    const auto second = run(resume);
    EXPECT_EQ(result_.outcome, gcray::train::TrainOutcome::finished);
    ASSERT_EQ(second.size(), 12u);
    for (const auto& [step, l] : second)
        EXPECT_TRUE(gcray::test::bit_identical(l, whole.at(step))) << "step " << step;
    resume.resume_stop_at_step = 21;
    EXPECT_THROW(run(resume), gcray::InvalidArgument);
}

TEST_F(TrainerTest, ResumeRefusesDamagedAndForeignCheckpoints) {
    run(setup("a", 5));
    // A fresh run into a folder that holds one is refused.
    EXPECT_THROW(run(setup("a", 5)), gcray::InvalidArgument);
    // Truncated: the only checkpoint is unusable, so resuming fails naming it.
    const fs::path ck = gcray::io::train_checkpoint_path(root_ / "a", 5);
    const std::string bytes = gcray::io::read_file_bytes(ck.string());
    {
        std::ofstream out(ck, std::ios::binary | std::ios::trunc);
        out << bytes.substr(0, bytes.size() - 100);
    }
    TrainerSetup resume = setup("a", 10);
    resume.resume = true;
    try {
        run(resume);
        ADD_FAILURE() << "a truncated checkpoint was accepted";
    } catch (const gcray::InvalidArgument& e) {
        EXPECT_NE(std::string(e.what()).find("step_00000005"), std::string::npos) << e.what();
    }
    // Another config's checkpoint copied into the run.
    TrainerSetup other = setup("b", 5);
    other.config.sdf.hidden = 16;
    run(other);
    std::ofstream(ck, std::ios::binary | std::ios::trunc)
        << gcray::io::read_file_bytes(gcray::io::train_checkpoint_path(root_ / "b", 5).string());
    try {
        run(resume);
        ADD_FAILURE() << "a checkpoint of another config was accepted";
    } catch (const gcray::InvalidArgument& e) {
        EXPECT_NE(std::string(e.what()).find("sdf.hidden"), std::string::npos) << e.what();
    }
}

} // namespace

namespace {

// A scene of 8 views, rendered small, with a few SDF samples.
gcray::data::TrainingScene eight_view_scene(std::uint64_t seed) {
    gcray::data::SceneSourceOptions so;
    so.render_size = 96;
    so.near_samples = 8;
    return gcray::data::SceneSource(gcray::test::context(), so).generate(seed, 8);
}

// The validation's scoring path on ground-truth rays scores every camera right, and on rays of
// the wrong scene far worse: a check that the metrics can fail.
TEST(Validation, GroundTruthRaysScorePerfectly) {
    const gcray::data::TrainingScene a = eight_view_scene(21), b = eight_view_scene(22);
    gcray::data::ExampleOptions eo;
    eo.sdf_near = eo.eik_near = 4;
    gcray::scenes::SplitMix64 rng(3);
    const std::vector<int> views = gcray::train::validation_views(a, 5);
    const gcray::data::Example ex = gcray::data::make_example(a, views, eo, rng);
    const gcray::data::Example other = gcray::data::make_example(b, views, eo, rng);
    const int S = a.image_size / a.patch;
    const gcray::eval::PartialScores right = gcray::train::score_rays(ex.rays, a, ex, S);
    EXPECT_EQ(right.registered, 5);
    EXPECT_DOUBLE_EQ(right.rotation_accuracy(), 1.0);
    EXPECT_DOUBLE_EQ(right.translation_accuracy(), 1.0);
    const gcray::eval::PartialScores wrong = gcray::train::score_rays(other.rays, a, ex, S);
    EXPECT_LT(wrong.rotation_accuracy(), 0.5);
}

// The image-blind L_diff is each ray position's variance over the scenes: 0 for one scene, and
// for two the mean of ((x_a - x_b) / 2)^2 over the positions (view 0 and the later views apart).
TEST(Validation, BlindLossIsThePositionsVariance) {
    const gcray::data::TrainingScene a = eight_view_scene(21), b = eight_view_scene(22);
    const gcray::train::BlindLoss one = gcray::train::blind_loss_diff({a}, 2);
    EXPECT_NEAR(one.total, 0.0, 1e-12);
    // N = 2: view 0 and one later view, so every position holds one ray of each scene.
    gcray::data::ExampleOptions eo;
    eo.sdf_near = eo.eik_near = 1;
    eo.sdf_uniform = eo.eik_uniform = 0;
    std::vector<float> rays[2];
    int k = 0;
    for (const gcray::data::TrainingScene* s : {&a, &b}) {
        gcray::scenes::SplitMix64 rng(gcray::scenes::derive_seed(s->seed, 7));
        rays[k++] =
            gcray::data::make_example(*s, gcray::train::validation_views(*s, 2), eo, rng).rays;
    }
    ASSERT_EQ(rays[0].size(), rays[1].size());
    double total = 0, direction = 0;
    for (std::size_t i = 0; i < rays[0].size(); ++i) {
        const double half = (static_cast<double>(rays[0][i]) - rays[1][i]) / 2;
        total += half * half;
        direction += i % 7 < 3 ? half * half : 0.0;
    }
    const gcray::train::BlindLoss two = gcray::train::blind_loss_diff({a, b}, 2);
    EXPECT_NEAR(two.total, total / static_cast<double>(rays[0].size()), 1e-6);
    EXPECT_NEAR(two.direction, direction / (static_cast<double>(rays[0].size()) * 3 / 7), 1e-6);
    EXPECT_GT(two.total, 1e-4);
    EXPECT_DOUBLE_EQ(gcray::train::blind_loss_diff({a, b}, 9).total, -1.0);
}

} // namespace

namespace {

// The curriculum's subsets stay within the limit of their first view while enough views are
// that close, and the limit grows to 180 degrees at curriculum_steps.
TEST(Curriculum, ViewsStayWithinTheLimit) {
    const gcray::data::TrainingScene s = eight_view_scene(31);
    auto angle = [&](int a, int b) {
        const Eigen::Vector3d ca = s.cameras[static_cast<std::size_t>(a)].centre().normalized();
        const Eigen::Vector3d cb = s.cameras[static_cast<std::size_t>(b)].centre().normalized();
        return std::acos(std::clamp(ca.dot(cb), -1.0, 1.0)) * 180.0 / M_PI;
    };
    gcray::scenes::SplitMix64 rng(5);
    int checked = 0;
    for (int trial = 0; trial < 50; ++trial) {
        const std::vector<int> v = gcray::train::views_within(s, 3, 90.0, rng);
        ASSERT_EQ(v.size(), 3u);
        EXPECT_NE(v[1], v[0]);
        EXPECT_NE(v[2], v[1]);
        int close = 0;
        for (int w = 0; w < 8; ++w)
            close += (w != v[0] && angle(v[0], w) <= 90.0) ? 1 : 0;
        if (close >= 2) {
            EXPECT_LE(angle(v[0], v[1]), 90.0);
            EXPECT_LE(angle(v[0], v[2]), 90.0);
            ++checked;
        }
    }
    EXPECT_GT(checked, 10);
    gcray::train::TrainOptions o;
    o.curriculum_steps = 100;
    o.curriculum_start_deg = 30;
    EXPECT_DOUBLE_EQ(gcray::train::view_spread_limit_deg(o, 0), 30.0);
    EXPECT_DOUBLE_EQ(gcray::train::view_spread_limit_deg(o, 50), 105.0);
    EXPECT_DOUBLE_EQ(gcray::train::view_spread_limit_deg(o, 500), 180.0);
    o.curriculum_steps = 0;
    EXPECT_DOUBLE_EQ(gcray::train::view_spread_limit_deg(o, 0), 180.0);
}

} // namespace
