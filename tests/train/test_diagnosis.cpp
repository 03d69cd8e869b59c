// The pose diagnosis (train/diagnosis.hpp): its summaries and groups, and with the shipped
// weights on three scenes: the GT rays score perfectly, its "DDIM K" row reproduces the
// validation's rotation numbers and its floor row the floor's (the same subsets, seeds and
// scoring), one step from nearly clean rays beats the sampler from noise, and every group
// partitions the pairs.
#include "io/checkpoint.hpp"
#include "model/net/gcray_net.hpp"
#include "runtime/error.hpp"
#include "tests/support/test_context.hpp"
#include "train/diagnosis.hpp"
#include "train/trainer.hpp"
#include "train/validation.hpp"

#include <nlohmann/json.hpp>

#include <gtest/gtest.h>

#include <sstream>

namespace {

namespace t = gcray::train;

TEST(Diagnosis, SummariesAndGroups) {
    const t::RotationSummary s = t::summarize_rotation_errors({3, 40, 14.9, 180, 29, 15});
    EXPECT_EQ(s.pairs, 6);
    EXPECT_DOUBLE_EQ(s.acc_15, 2.0 / 6.0); // 3 and 14.9
    EXPECT_DOUBLE_EQ(s.acc_30, 4.0 / 6.0); // and 29, 15
    EXPECT_DOUBLE_EQ(s.median_deg, 29.0);  // the upper median of six
    EXPECT_EQ(t::summarize_rotation_errors({}).pairs, 0);
    EXPECT_EQ(t::pair_angle_group(0), "pair angle 0-45");
    EXPECT_EQ(t::pair_angle_group(44.99), "pair angle 0-45");
    EXPECT_EQ(t::pair_angle_group(45), "pair angle 45-90");
    EXPECT_EQ(t::pair_angle_group(134), "pair angle 90-135");
    EXPECT_EQ(t::pair_angle_group(180), "pair angle 135-180");
}

TEST(Diagnosis, RowsAgreeWithValidationAndGroupsPartitionThePairs) {
    gcray::Context& ctx = gcray::test::context();
    const std::string weights = GCRAY_SOURCE_DIR "/weights/weights.safetensors";
    const gcray::net::ModelConfig c = gcray::io::checkpoint_config(weights);
    gcray::data::SceneSourceOptions so;
    so.image_size = c.image_size;
    so.render_size = 96;
    so.near_samples = 8;
    gcray::data::SceneSource source(ctx, so);
    std::vector<gcray::data::TrainingScene> scenes;
    for (std::uint64_t seed : {31u, 32u, 33u})
        scenes.push_back(source.generate(seed, 4));
    t::TrainOptions o;
    o.batch = 2; // three scenes: a full batch and a partial one
    o.val_views = {2, 3};
    o.val_sampler_steps = 4;
    o.seed = 5;
    gcray::net::GCRayNet net(ctx, c, t::training_limits(o));
    gcray::io::load_trained_weights(ctx, net, weights);
    t::DiagnosisOptions d;
    d.one_step_t = {10, 99};
    d.ddim_from_t = {50};
    d.ddim_steps = {o.val_sampler_steps, 1};
    std::ostringstream progress;
    const t::Diagnosis r = t::diagnose(ctx, net, scenes, o, d, progress);
    EXPECT_EQ(r.ns, (std::vector<int>{2, 3}));
    EXPECT_EQ(r.rows, (std::vector<std::string>{"GT rays", "x0 from GT at t=10",
                                                "x0 from GT at t=99", "DDIM 4 from GT at t=50",
                                                "DDIM 4", "DDIM 1", "DDPM 100", "floor"}));
    ASSERT_FALSE(r.groups.empty());
    EXPECT_EQ(r.groups.front(), "all");

    const t::ValRecord val = t::validate_scenes(ctx, net, scenes, {}, o);
    const t::ValRecord floor = t::floor_scores(scenes, o, c.max_views);
    ASSERT_EQ(val.per_n.size(), 2u);
    for (std::size_t i = 0; i < 2; ++i) {
        const int n = val.per_n[i].n;
        const t::DiagnosisCell* ddim = r.find("DDIM 4", "all", n);
        ASSERT_NE(ddim, nullptr);
        EXPECT_EQ(ddim->rotation.pairs, 3 * n * (n - 1));
        EXPECT_DOUBLE_EQ(ddim->rotation.acc_15, val.per_n[i].rotation);
        EXPECT_DOUBLE_EQ(ddim->rotation.acc_30, val.per_n[i].rotation_30);
        EXPECT_DOUBLE_EQ(ddim->rotation.median_deg, val.per_n[i].rotation_median_deg);
        // Cameras came back (else the agreement above would be 180 = 180), and one step from
        // rays noised to t = 10 is far nearer the truth than the sampler from pure noise.
        EXPECT_LT(ddim->rotation.median_deg, 180.0);
        const t::DiagnosisCell* clean = r.find("x0 from GT at t=10", "all", n);
        ASSERT_NE(clean, nullptr);
        EXPECT_LT(clean->rotation.median_deg, ddim->rotation.median_deg);
        // The true rays give every camera (the ceiling of the rows).
        const t::DiagnosisCell* truth = r.find("GT rays", "all", n);
        ASSERT_NE(truth, nullptr);
        EXPECT_DOUBLE_EQ(truth->rotation.acc_15, 1.0);
        const t::DiagnosisCell* fl = r.find("floor", "all", n);
        ASSERT_NE(fl, nullptr);
        EXPECT_DOUBLE_EQ(fl->rotation.acc_15, floor.per_n[i].rotation);
        EXPECT_DOUBLE_EQ(fl->rotation.median_deg, floor.per_n[i].rotation_median_deg);
        // Each family of groups (angle bins, colour, part count) splits the pairs of every row.
        for (const std::string& row : r.rows) {
            int angles = 0, colours = 0, parts = 0;
            for (const std::string& g : r.groups) {
                const t::DiagnosisCell* cell = r.find(row, g, n);
                if (!cell)
                    continue;
                if (g.rfind("pair angle", 0) == 0)
                    angles += cell->rotation.pairs;
                else if (g == "textured" || g == "uniform")
                    colours += cell->rotation.pairs;
                else if (g.find(" parts") != std::string::npos)
                    parts += cell->rotation.pairs;
            }
            EXPECT_EQ(angles, 3 * n * (n - 1)) << row;
            EXPECT_EQ(colours, 3 * n * (n - 1)) << row;
            EXPECT_EQ(parts, 3 * n * (n - 1)) << row;
        }
    }
    const std::string md = t::diagnosis_markdown(r);
    EXPECT_NE(md.find("| DDIM 4 |"), std::string::npos);
    EXPECT_NE(md.find("floor, by group"), std::string::npos);
    EXPECT_EQ(t::diagnosis_json(r)["cells"].size(), r.cells.size());
    // A timestep outside the schedule is refused.
    d.one_step_t = {100};
    EXPECT_THROW(t::diagnose(ctx, net, scenes, o, d, progress), gcray::InvalidArgument);
}

} // namespace
