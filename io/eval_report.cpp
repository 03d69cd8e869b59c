// Markdown tables and JSON for evaluation results (see eval_report.hpp).
#include "io/eval_report.hpp"

#include "io/atomic_file.hpp"
#include "runtime/error.hpp"

#include <nlohmann/json.hpp>

#include <cstdio>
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

void table(std::ostringstream& out, const eval::EvalResult& r, const std::string& title,
           const std::function<std::string(const eval::Aggregate&)>& cell) {
    out << "### " << title << "\n\n| Method |";
    for (int n : r.ns)
        out << " N=" << n << " |";
    out << "\n|---|";
    for (size_t i = 0; i < r.ns.size(); ++i)
        out << "---:|";
    out << "\n";
    for (const std::string& m : r.methods) {
        out << "| " << m << " |";
        for (int n : r.ns) {
            const eval::Aggregate* a = find(r, m, n);
            out << " " << (a && a->subsets > 0 ? cell(*a) : std::string("–")) << " |";
        }
        out << "\n";
    }
    out << "\n";
}

} // namespace

std::string eval_markdown(const eval::EvalResult& r, int decimals) {
    std::ostringstream out;
    table(out, r, "Rotation accuracy @15° (share of ordered view pairs)",
          [&](const eval::Aggregate& a) { return fixed(a.rotation_accuracy, decimals); });
    table(out, r, "Translation accuracy @0.1 (normalised frame, cameras i >= 1)",
          [&](const eval::Aggregate& a) { return fixed(a.translation_accuracy, decimals); });
    table(out, r, "Camera-centre accuracy @0.1 (Umeyama-aligned, / scene scale)",
          [&](const eval::Aggregate& a) { return fixed(a.centre_accuracy, decimals); });
    table(out, r, "Views registered / asked for (subsets failed as a whole)",
          [&](const eval::Aggregate& a) {
              return std::to_string(a.registered) + "/" + std::to_string(a.cameras) + " (" +
                     std::to_string(a.failed) + ")";
          });
    out << r.scenes.size() << " scenes, " << r.subsets_per_n << " subsets per scene and N, seed "
        << r.seed << ". Means over all subsets; unregistered views count as misses.\n";
    for (const std::string& note : r.notes)
        out << "- " << note << "\n";
    return out.str();
}

std::string eval_json(const eval::EvalResult& r) {
    ojson subsets = ojson::array();
    for (const eval::SubsetResult& s : r.subsets)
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
    ojson aggregates = ojson::array();
    for (const eval::Aggregate& a : r.aggregates)
        aggregates.push_back({{"method", a.method},
                              {"n", a.n},
                              {"subsets", a.subsets},
                              {"failed", a.failed},
                              {"cameras", a.cameras},
                              {"registered", a.registered},
                              {"rotation_accuracy", a.rotation_accuracy},
                              {"translation_accuracy", a.translation_accuracy},
                              {"centre_accuracy", a.centre_accuracy}});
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
