// Markdown tables and JSON for evaluation results (see eval_report.hpp).
#include "io/eval_report.hpp"

#include "io/atomic_file.hpp"
#include "runtime/error.hpp"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <sstream>

namespace gcray::io {

namespace {

using ojson = nlohmann::ordered_json;

const eval::Aggregate* find(const eval::EvalResult& r, const std::string& method, int n) {
    for (const eval::Aggregate& a : r.aggregates)
        if (a.method == method && a.n == n)
            return &a;
    return nullptr;
}

std::string fixed(double v, int decimals) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
    return buf;
}

// One table; methods for which `row` is false (e.g. no surface scores) are left out.
void table(std::ostringstream& out, const eval::EvalResult& r, const std::string& title,
           const std::function<std::string(const eval::Aggregate&)>& cell,
           const std::function<bool(const std::string&)>& row = nullptr) {
    out << "### " << title << "\n\n| Method |";
    for (int n : r.ns)
        out << " N=" << n << " |";
    out << "\n|---|";
    for (size_t i = 0; i < r.ns.size(); ++i)
        out << "---:|";
    out << "\n";
    for (const std::string& m : r.methods) {
        if (row && !row(m))
            continue;
        out << "| " << m << " |";
        for (int n : r.ns) {
            const eval::Aggregate* a = find(r, m, n);
            out << " " << (a && a->subsets > 0 ? cell(*a) : std::string("–")) << " |";
        }
        out << "\n";
    }
    out << "\n";
}

// JSON has no infinity: an empty mesh's distances are written as null.
ojson distance_json(double d) {
    return std::isfinite(d) ? ojson(d) : ojson(nullptr);
}
double distance_from_json(const nlohmann::json& j) {
    return j.is_null() ? std::numeric_limits<double>::infinity() : j.get<double>();
}

} // namespace

std::string eval_markdown(const eval::EvalResult& r, int decimals) {
    std::ostringstream out;
    table(out, r, "Rotation accuracy @15° (share of ordered view pairs)",
          [&](const eval::Aggregate& a) { return fixed(a.rotation_accuracy, decimals); });
    // Coarser views of the same pairs, which still separate methods far from 15 degrees; "–"
    // for a report that predates the pair angles.
    auto pairs_cell = [](const std::function<std::string(const eval::RotationSummary&)>& f) {
        return [f](const eval::Aggregate& a) {
            return a.rotation_pairs.pairs > 0 ? f(a.rotation_pairs) : std::string("–");
        };
    };
    table(out, r, "Rotation accuracy @30°",
          pairs_cell([&](const eval::RotationSummary& s) { return fixed(s.acc_30, decimals); }));
    table(out, r, "Median rotation error, degrees (a pair with a missing camera counts 180°)",
          pairs_cell([](const eval::RotationSummary& s) { return fixed(s.median_deg, 1); }));
    table(out, r, "Translation accuracy @0.1 (normalised frame, cameras i >= 1)",
          [&](const eval::Aggregate& a) { return fixed(a.translation_accuracy, decimals); });
    table(out, r, "Camera-centre accuracy @0.1 (Umeyama-aligned, / scene scale)",
          [&](const eval::Aggregate& a) { return fixed(a.centre_accuracy, decimals); });
    table(out, r, "Views registered / asked for (subsets failed as a whole)",
          [&](const eval::Aggregate& a) {
              return std::to_string(a.registered) + "/" + std::to_string(a.cameras) + " (" +
                     std::to_string(a.failed) + ")";
          });
    // Surface tables for the methods that predicted meshes on scenes with a GT surface.
    auto has_surfaces = [&](const std::string& m) {
        for (const eval::Aggregate& a : r.aggregates)
            if (a.method == m && a.surfaces > 0)
                return true;
        return false;
    };
    bool any_surface = false;
    for (const std::string& m : r.methods)
        any_surface = any_surface || has_surfaces(m);
    if (any_surface) {
        auto surface_cell = [decimals](double eval::Aggregate::*field, bool over_non_empty) {
            return [field, over_non_empty, decimals](const eval::Aggregate& a) {
                if (a.surfaces == 0 || (over_non_empty && a.surfaces == a.empty_surfaces))
                    return std::string("–");
                return fixed(a.*field, decimals);
            };
        };
        table(out, r, "Chamfer-L1 (GT fitted to [-0.5, 0.5]^3; non-empty meshes)",
              surface_cell(&eval::Aggregate::chamfer_l1, true), has_surfaces);
        table(out, r, "Hausdorff distance (non-empty meshes)",
              surface_cell(&eval::Aggregate::hausdorff, true), has_surfaces);
        table(out, r, "Normal consistency (an empty mesh counts 0)",
              surface_cell(&eval::Aggregate::normal_consistency, false), has_surfaces);
        table(out, r, "F-score@0.05 (an empty mesh counts 0)",
              surface_cell(&eval::Aggregate::f_score_05, false), has_surfaces);
        table(out, r, "F-score@0.01 (an empty mesh counts 0)",
              surface_cell(&eval::Aggregate::f_score_01, false), has_surfaces);
        table(
            out, r, "Surfaces scored (empty meshes)",
            [](const eval::Aggregate& a) {
                return std::to_string(a.surfaces) + " (" + std::to_string(a.empty_surfaces) + ")";
            },
            has_surfaces);
    }
    out << r.scenes.size() << " scenes, " << r.subsets_per_n << " subsets per scene and N, seed "
        << r.seed << ". Means over all subsets; unregistered views count as misses.\n";
    for (const std::string& note : r.notes)
        out << "- " << note << "\n";
    return out.str();
}

std::string eval_json(const eval::EvalResult& r) {
    ojson subsets = ojson::array();
    for (const eval::SubsetResult& s : r.subsets) {
        subsets.push_back({{"method", s.method},
                           {"scene", s.scene},
                           {"n", s.n},
                           {"subset", s.subset},
                           {"views", s.views},
                           {"status", s.status},
                           {"reason", s.reason},
                           {"registered", s.registered},
                           {"rotation_accuracy", s.rotation_accuracy},
                           {"translation_accuracy", s.translation_accuracy},
                           {"centre_accuracy", s.centre_accuracy},
                           {"wall_s", s.wall_s}});
        if (!s.rotation_errors_deg.empty()) {
            // Hundredths of a degree: the angles are far coarser than that, and the full
            // doubles would triple the report's size. So aggregates recomputed from a read
            // report (--merge) may count a pair within 0.005 degrees of 30 differently in acc@30;
            // acc@15 is kept per subset at full precision.
            std::vector<double> rounded;
            for (const double e : s.rotation_errors_deg)
                rounded.push_back(std::round(e * 100.0) / 100.0);
            subsets.back()["rotation_errors_deg"] = rounded;
        }
        if (s.surface)
            subsets.back()["surface"] = {{"empty", s.surface_empty},
                                         {"chamfer_l1", distance_json(s.chamfer_l1)},
                                         {"hausdorff", distance_json(s.hausdorff)},
                                         {"normal_consistency", s.normal_consistency},
                                         {"f_score_05", s.f_score_05},
                                         {"f_score_01", s.f_score_01}};
    }
    ojson aggregates = ojson::array();
    for (const eval::Aggregate& a : r.aggregates) {
        aggregates.push_back({{"method", a.method},
                              {"n", a.n},
                              {"subsets", a.subsets},
                              {"failed", a.failed},
                              {"cameras", a.cameras},
                              {"registered", a.registered},
                              {"rotation_accuracy", a.rotation_accuracy},
                              {"translation_accuracy", a.translation_accuracy},
                              {"centre_accuracy", a.centre_accuracy}});
        if (a.rotation_pairs.pairs > 0)
            aggregates.back()["rotation_pairs"] = {{"pairs", a.rotation_pairs.pairs},
                                                   {"acc_15", a.rotation_pairs.acc_15},
                                                   {"acc_30", a.rotation_pairs.acc_30},
                                                   {"median_deg", a.rotation_pairs.median_deg}};
        if (a.surfaces > 0)
            aggregates.back()["surface"] = {{"scored", a.surfaces},
                                            {"empty", a.empty_surfaces},
                                            {"chamfer_l1", a.chamfer_l1},
                                            {"hausdorff", a.hausdorff},
                                            {"normal_consistency", a.normal_consistency},
                                            {"f_score_05", a.f_score_05},
                                            {"f_score_01", a.f_score_01}};
    }
    const ojson root = {
        {"format", "gcray.eval"},
        {"version", 1},
        {"thresholds", {{"rotation_deg", 15.0}, {"translation", 0.1}, {"centre", 0.1}}},
        {"methods", r.methods},
        {"ns", r.ns},
        {"scenes", r.scenes},
        {"subsets_per_n", r.subsets_per_n},
        {"seed", r.seed},
        {"aggregates", aggregates},
        {"subsets", subsets},
        {"notes", r.notes}};
    return root.dump(2) + "\n";
}

eval::EvalResult parse_eval_json(const std::string& text, const std::string& where) {
    eval::EvalResult r;
    try {
        const nlohmann::json root = nlohmann::json::parse(text);
        if (root.at("format").get<std::string>() != "gcray.eval" ||
            root.at("version").get<int>() != 1)
            throw InvalidArgument(where + ": not a gcray.eval version 1 report");
        r.methods = root.at("methods").get<std::vector<std::string>>();
        r.ns = root.at("ns").get<std::vector<int>>();
        r.scenes = root.at("scenes").get<std::vector<std::string>>();
        r.subsets_per_n = root.at("subsets_per_n").get<int>();
        r.seed = root.at("seed").get<std::uint64_t>();
        r.notes = root.at("notes").get<std::vector<std::string>>();
        for (const auto& a : root.at("aggregates")) {
            eval::Aggregate g;
            g.method = a.at("method").get<std::string>();
            g.n = a.at("n").get<int>();
            g.subsets = a.at("subsets").get<int>();
            g.failed = a.at("failed").get<int>();
            g.cameras = a.at("cameras").get<int>();
            g.registered = a.at("registered").get<int>();
            g.rotation_accuracy = a.at("rotation_accuracy").get<double>();
            g.translation_accuracy = a.at("translation_accuracy").get<double>();
            g.centre_accuracy = a.at("centre_accuracy").get<double>();
            if (a.contains("rotation_pairs")) {
                const auto& p = a.at("rotation_pairs");
                g.rotation_pairs.pairs = p.at("pairs").get<int>();
                g.rotation_pairs.acc_15 = p.at("acc_15").get<double>();
                g.rotation_pairs.acc_30 = p.at("acc_30").get<double>();
                g.rotation_pairs.median_deg = p.at("median_deg").get<double>();
            }
            if (a.contains("surface")) {
                const auto& f = a.at("surface");
                g.surfaces = f.at("scored").get<int>();
                g.empty_surfaces = f.at("empty").get<int>();
                g.chamfer_l1 = f.at("chamfer_l1").get<double>();
                g.hausdorff = f.at("hausdorff").get<double>();
                g.normal_consistency = f.at("normal_consistency").get<double>();
                g.f_score_05 = f.at("f_score_05").get<double>();
                g.f_score_01 = f.at("f_score_01").get<double>();
            }
            r.aggregates.push_back(g);
        }
        for (const auto& s : root.at("subsets")) {
            eval::SubsetResult x;
            x.method = s.at("method").get<std::string>();
            x.scene = s.at("scene").get<std::string>();
            x.n = s.at("n").get<int>();
            x.subset = s.at("subset").get<int>();
            x.views = s.at("views").get<std::vector<int>>();
            x.status = s.at("status").get<std::string>();
            x.reason = s.at("reason").get<std::string>();
            x.registered = s.at("registered").get<int>();
            x.rotation_accuracy = s.at("rotation_accuracy").get<double>();
            x.translation_accuracy = s.at("translation_accuracy").get<double>();
            x.centre_accuracy = s.at("centre_accuracy").get<double>();
            x.wall_s = s.at("wall_s").get<double>();
            if (s.contains("rotation_errors_deg"))
                x.rotation_errors_deg = s.at("rotation_errors_deg").get<std::vector<double>>();
            if (s.contains("surface")) {
                const auto& f = s.at("surface");
                x.surface = true;
                x.surface_empty = f.at("empty").get<bool>();
                x.chamfer_l1 = distance_from_json(f.at("chamfer_l1"));
                x.hausdorff = distance_from_json(f.at("hausdorff"));
                x.normal_consistency = f.at("normal_consistency").get<double>();
                x.f_score_05 = f.at("f_score_05").get<double>();
                x.f_score_01 = f.at("f_score_01").get<double>();
            }
            r.subsets.push_back(x);
        }
    } catch (const nlohmann::json::exception& e) {
        throw InvalidArgument(where + ": malformed eval report: " + e.what());
    }
    return r;
}

void write_eval_markdown(const std::string& path, const eval::EvalResult& result) {
    write_file_atomic(path, eval_markdown(result));
}

void write_eval_json(const std::string& path, const eval::EvalResult& result) {
    write_file_atomic(path, eval_json(result));
}

eval::EvalResult read_eval_json(const std::string& path) {
    return parse_eval_json(read_file_bytes(path), path);
}

} // namespace gcray::io
