// Evaluation reports: the Markdown layout (one table per metric, a row per method, a column per
// N, fixed decimals, "–" for an N without subsets or, in the pair-angle tables, for a method
// whose subsets lack their angles), a JSON round trip that keeps every field (the angles to a
// hundredth of a degree), and malformed JSON rejected with an error naming the source.
#include "io/eval_report.hpp"
#include "runtime/error.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <sstream>

namespace e = gcray::eval;

namespace {

e::EvalResult sample_result() {
    e::EvalResult r;
    r.methods = {"gt-noise:0", "colmap"};
    r.ns = {2, 3};
    r.scenes = {"proc_000000"};
    r.subsets_per_n = 1;
    r.seed = 7;
    e::SubsetResult a;
    a.method = "gt-noise:0";
    a.scene = "proc_000000";
    a.n = 2;
    a.views = {0, 1};
    a.registered = 2;
    a.rotation_accuracy = a.translation_accuracy = a.centre_accuracy = 1.0;
    a.rotation_errors_deg = {1.234, 2.0};
    e::SubsetResult b = a;
    b.n = 3;
    b.views = {0, 1, 2};
    b.registered = 3;
    b.rotation_errors_deg = {0.5, 1, 1.5, 2, 2.5, 3};
    e::SubsetResult c = a;
    c.method = "colmap";
    c.status = "no_model";
    c.reason = "mapper wrote no model";
    c.registered = 0;
    c.rotation_accuracy = c.translation_accuracy = c.centre_accuracy = 0.0;
    c.wall_s = 0.25;
    c.rotation_errors_deg = {180, 180};
    e::SubsetResult d = b;
    d.method = "colmap";
    d.registered = 2;
    d.rotation_errors_deg = {3, 14, 40, 100, 180, 180};
    d.rotation_accuracy = 1.0 / 3.0;
    d.translation_accuracy = 0.5;
    d.centre_accuracy = 2.0 / 3.0;
    // The model row has surfaces: one scored mesh and one empty one (infinite distances).
    e::SubsetResult m = a;
    m.method = "model";
    m.rotation_errors_deg.clear(); // as in a report written before the angles were kept
    m.surface = true;
    m.chamfer_l1 = 0.04;
    m.hausdorff = 0.2;
    m.normal_consistency = 0.8;
    m.f_score_05 = 0.75;
    m.f_score_01 = 0.25;
    e::SubsetResult m_empty = m;
    m_empty.n = 3;
    m_empty.views = {0, 1, 2};
    m_empty.surface_empty = true;
    m_empty.chamfer_l1 = m_empty.hausdorff = std::numeric_limits<double>::infinity();
    m_empty.normal_consistency = m_empty.f_score_05 = m_empty.f_score_01 = 0.0;
    r.subsets = {a, b, c, d, m, m_empty};
    r.methods.push_back("model");
    r.aggregates = e::aggregate(r.subsets, r.methods, r.ns);
    r.notes = {"a note"};
    return r;
}

std::vector<std::string> lines(const std::string& text) {
    std::vector<std::string> out;
    std::istringstream in(text);
    for (std::string line; std::getline(in, line);)
        out.push_back(line);
    return out;
}

} // namespace

TEST(EvalReport, MarkdownTables) {
    const std::vector<std::string> md = lines(gcray::io::eval_markdown(sample_result(), 3));
    ASSERT_GE(md.size(), 6u);
    EXPECT_EQ(md[0], "### Rotation accuracy @15° (share of ordered view pairs)");
    EXPECT_EQ(md[1], "");
    EXPECT_EQ(md[2], "| Method | N=2 | N=3 |");
    EXPECT_EQ(md[3], "|---|---:|---:|");
    EXPECT_EQ(md[4], "| gt-noise:0 | 1.000 | 1.000 |");
    EXPECT_EQ(md[5], "| colmap | 0.000 | 0.333 |");
    const std::string text = gcray::io::eval_markdown(sample_result(), 2);
    EXPECT_NE(text.find("| colmap | 0.00 | 0.50 |"), std::string::npos) << text; // translation
    EXPECT_NE(text.find("| colmap | 0.00 | 0.67 |"), std::string::npos) << text; // centre
    EXPECT_NE(text.find("| colmap | 0/2 (1) | 2/3 (0) |"), std::string::npos) << text; // views
    EXPECT_NE(text.find("- a note"), std::string::npos);
    // The pair-angle tables: acc@30 and the upper median over all pairs of an N.
    const std::size_t at30 = text.find("### Rotation accuracy @30°");
    ASSERT_NE(at30, std::string::npos) << text;
    const std::size_t median = text.find("### Median rotation error");
    ASSERT_NE(median, std::string::npos) << text;
    const std::string t30 = text.substr(at30, median - at30);
    EXPECT_NE(t30.find("| gt-noise:0 | 1.00 | 1.00 |"), std::string::npos) << t30;
    EXPECT_NE(t30.find("| colmap | 0.00 | 0.33 |"), std::string::npos) << t30;
    EXPECT_NE(t30.find("| model | – | – |"), std::string::npos) << t30;
    const std::string tm = text.substr(median, text.find("###", median + 3) - median);
    EXPECT_NE(tm.find("| gt-noise:0 | 2.0 | 2.0 |"), std::string::npos) << tm;
    EXPECT_NE(tm.find("| colmap | 180.0 | 100.0 |"), std::string::npos) << tm;
    EXPECT_NE(tm.find("| model | – | – |"), std::string::npos) << tm;
    // Surface tables hold only the methods with surfaces; an N whose only mesh was empty has no
    // distance mean, while its F-score counts the miss as 0.
    EXPECT_NE(text.find("### F-score@0.05"), std::string::npos) << text;
    EXPECT_NE(text.find("| model | 0.75 | 0.00 |"), std::string::npos) << text;
    EXPECT_NE(text.find("| model | 0.04 | – |"), std::string::npos) << text;
    EXPECT_NE(text.find("| model | 1 (0) | 1 (1) |"), std::string::npos) << text;
    const std::size_t f_table = text.find("### F-score@0.05");
    EXPECT_EQ(text.find("| colmap |", f_table), std::string::npos) << text;

    // An N no subset reached shows a dash.
    e::EvalResult r = sample_result();
    r.ns = {2, 3, 4};
    r.aggregates = e::aggregate(r.subsets, r.methods, r.ns);
    EXPECT_EQ(lines(gcray::io::eval_markdown(r))[4], "| gt-noise:0 | 1.000 | 1.000 | – |");
}

TEST(EvalReport, JsonRoundTrip) {
    const e::EvalResult r = sample_result();
    const auto dir = std::filesystem::temp_directory_path() / "gcray_test_eval_report";
    std::filesystem::create_directories(dir);
    const std::string path = (dir / "report.json").string();
    gcray::io::write_eval_json(path, r);
    const e::EvalResult back = gcray::io::read_eval_json(path);
    EXPECT_EQ(back.methods, r.methods);
    EXPECT_EQ(back.ns, r.ns);
    EXPECT_EQ(back.scenes, r.scenes);
    EXPECT_EQ(back.subsets_per_n, 1);
    EXPECT_EQ(back.seed, 7u);
    EXPECT_EQ(back.notes, r.notes);
    ASSERT_EQ(back.subsets.size(), r.subsets.size());
    for (size_t i = 0; i < r.subsets.size(); ++i) {
        EXPECT_EQ(back.subsets[i].method, r.subsets[i].method);
        EXPECT_EQ(back.subsets[i].views, r.subsets[i].views);
        EXPECT_EQ(back.subsets[i].status, r.subsets[i].status);
        EXPECT_EQ(back.subsets[i].reason, r.subsets[i].reason);
        EXPECT_EQ(back.subsets[i].registered, r.subsets[i].registered);
        EXPECT_EQ(back.subsets[i].rotation_accuracy, r.subsets[i].rotation_accuracy);
        EXPECT_EQ(back.subsets[i].translation_accuracy, r.subsets[i].translation_accuracy);
        EXPECT_EQ(back.subsets[i].centre_accuracy, r.subsets[i].centre_accuracy);
        EXPECT_EQ(back.subsets[i].wall_s, r.subsets[i].wall_s);
        ASSERT_EQ(back.subsets[i].rotation_errors_deg.size(),
                  r.subsets[i].rotation_errors_deg.size());
        for (size_t k = 0; k < r.subsets[i].rotation_errors_deg.size(); ++k)
            EXPECT_NEAR(back.subsets[i].rotation_errors_deg[k], r.subsets[i].rotation_errors_deg[k],
                        0.005);
    }
    EXPECT_EQ(back.subsets[0].rotation_errors_deg[0], 1.23); // hundredths
    EXPECT_EQ(back.aggregates[3].rotation_pairs.pairs, 6);
    EXPECT_EQ(back.aggregates[3].rotation_pairs.median_deg, 100.0);
    EXPECT_EQ(back.aggregates[3].rotation_pairs.acc_30, 1.0 / 3.0);
    EXPECT_EQ(back.aggregates[5].rotation_pairs.pairs, 0); // the model's subsets lack angles
    ASSERT_EQ(back.aggregates.size(), 6u);
    EXPECT_EQ(back.aggregates[3].method, "colmap");
    EXPECT_EQ(back.aggregates[3].n, 3);
    EXPECT_EQ(back.aggregates[3].rotation_accuracy, 1.0 / 3.0);
    EXPECT_EQ(back.aggregates[2].failed, 1);
    EXPECT_EQ(back.aggregates[2].cameras, 2);
    EXPECT_TRUE(back.subsets[4].surface);
    EXPECT_EQ(back.subsets[4].f_score_05, 0.75);
    EXPECT_EQ(back.subsets[4].hausdorff, 0.2);
    EXPECT_TRUE(back.subsets[5].surface_empty);
    EXPECT_FALSE(std::isfinite(back.subsets[5].chamfer_l1)); // null in the JSON
    EXPECT_FALSE(back.subsets[0].surface);
    EXPECT_EQ(back.aggregates[5].surfaces, 1);
    EXPECT_EQ(back.aggregates[5].empty_surfaces, 1);
    EXPECT_EQ(gcray::io::eval_markdown(back), gcray::io::eval_markdown(r));
    std::filesystem::remove_all(dir);
}

TEST(EvalReport, MalformedJsonNamesTheSource) {
    try {
        gcray::io::parse_eval_json("{\"format\": \"gcray.eval\"", "report.json");
        FAIL() << "no error";
    } catch (const gcray::InvalidArgument& e) {
        EXPECT_NE(std::string(e.what()).find("report.json"), std::string::npos) << e.what();
    }
    EXPECT_THROW(gcray::io::parse_eval_json("{\"format\": \"other\", \"version\": 1}", "x"),
                 gcray::InvalidArgument);
    EXPECT_THROW(gcray::io::parse_eval_json("{\"format\": \"gcray.eval\", \"version\": 1}", "x"),
                 gcray::InvalidArgument);
    EXPECT_THROW(gcray::io::read_eval_json("/nonexistent/report.json"), gcray::InvalidArgument);
}
