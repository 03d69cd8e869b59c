// RunLog: JSON-lines training records, appended and read back (run_log.hpp).
#include "train/run_log.hpp"

#include "io/atomic_file.hpp"
#include "runtime/error.hpp"

#include <nlohmann/json.hpp>

#include <fstream>
#include <sstream>

namespace gcray::train {

namespace {

using json = nlohmann::json;
constexpr const char* kLossNames[5] = {"diff", "sdf", "eik", "surf", "total"};

TrainRecord train_from(const json& j) {
    TrainRecord r;
    r.step = j.at("step").get<std::int64_t>();
    r.time_s = j.at("time_s").get<double>();
    r.lr = j.at("lr").get<double>();
    for (int k = 0; k < 5; ++k)
        r.loss[static_cast<std::size_t>(k)] = j.at("loss").at(kLossNames[k]).get<double>();
    r.grad_norm = j.at("grad_norm").get<double>();
    r.steps_per_s = j.at("steps_per_s").get<double>();
    r.step_ms = j.at("step_ms").get<double>();
    r.data_ms = j.at("data_ms").get<double>();
    r.wait_ms = j.at("wait_ms").get<double>();
    return r;
}

ValRecord val_from(const json& j) {
    ValRecord r;
    r.step = j.at("step").get<std::int64_t>();
    r.time_s = j.at("time_s").get<double>();
    for (const json& e : j.at("views")) {
        ValAtN v;
        v.n = e.at("n").get<int>();
        v.rotation = e.at("rotation_acc_15").get<double>();
        v.translation = e.at("translation_acc_0.1").get<double>();
        v.centre = e.at("centre_acc_0.1").get<double>();
        v.rotation_30 = e.value("rotation_acc_30", -1.0);
        v.rotation_median_deg = e.value("rotation_median_deg", -1.0);
        v.subsets = e.at("subsets").get<int>();
        r.per_n.push_back(v);
    }
    r.loss_diff = j.value("loss_diff", -1.0);
    r.loss_sdf = j.value("loss_sdf", -1.0);
    if (j.contains("loss_diff_t"))
        for (const auto& [t, v] : j.at("loss_diff_t").items())
            r.loss_diff_t.push_back({std::stoi(t), v.get<double>()});
    r.sdf_l1 = j.value("sdf_l1", -1.0);
    r.f_score_05 = j.value("f_score_0.05", -1.0);
    r.f_score_01 = j.value("f_score_0.01", -1.0);
    r.chamfer_l1 = j.value("chamfer_l1", -1.0);
    r.wall_s = j.value("wall_s", 0.0);
    return r;
}

} // namespace

std::string to_json_line(const TrainRecord& r) {
    json loss = json::object();
    for (int k = 0; k < 5; ++k)
        loss[kLossNames[k]] = r.loss[static_cast<std::size_t>(k)];
    return json{{"type", "train"},
                {"step", r.step},
                {"time_s", r.time_s},
                {"lr", r.lr},
                {"loss", loss},
                {"grad_norm", r.grad_norm},
                {"steps_per_s", r.steps_per_s},
                {"step_ms", r.step_ms},
                {"data_ms", r.data_ms},
                {"wait_ms", r.wait_ms}}
        .dump();
}

std::string to_json_line(const ValRecord& r) {
    json views = json::array();
    for (const ValAtN& v : r.per_n) {
        json e = {{"n", v.n},
                  {"rotation_acc_15", v.rotation},
                  {"translation_acc_0.1", v.translation},
                  {"centre_acc_0.1", v.centre},
                  {"subsets", v.subsets}};
        if (v.rotation_30 >= 0) {
            e["rotation_acc_30"] = v.rotation_30;
            e["rotation_median_deg"] = v.rotation_median_deg;
        }
        views.push_back(std::move(e));
    }
    json j = {{"type", "val"},
              {"step", r.step},
              {"time_s", r.time_s},
              {"views", views},
              {"wall_s", r.wall_s}};
    if (r.loss_diff >= 0) {
        j["loss_diff"] = r.loss_diff;
        j["loss_sdf"] = r.loss_sdf;
        if (!r.loss_diff_t.empty()) {
            json per_t = json::object();
            for (const auto& [t, v] : r.loss_diff_t)
                per_t[std::to_string(t)] = v;
            j["loss_diff_t"] = per_t;
        }
    }
    if (r.sdf_l1 >= 0)
        j["sdf_l1"] = r.sdf_l1;
    if (r.f_score_05 >= 0) {
        j["f_score_0.05"] = r.f_score_05;
        j["f_score_0.01"] = r.f_score_01;
        j["chamfer_l1"] = r.chamfer_l1;
    }
    return j.dump();
}

RunLog::RunLog(const std::filesystem::path& run_dir, std::int64_t keep_until)
    : path_(run_dir / "log.jsonl") {
    std::filesystem::create_directories(run_dir);
    if (keep_until < 0 || !std::filesystem::exists(path_)) {
        io::write_file_atomic(path_.string(), "");
        return;
    }
    std::ifstream in(path_);
    std::string line, kept;
    bool dropped = false;
    int line_no = 0;
    while (std::getline(in, line)) {
        ++line_no;
        if (line.empty())
            continue;
        json j;
        try {
            j = json::parse(line);
            const std::int64_t step = j.at("step").get<std::int64_t>();
            if (step > keep_until) {
                dropped = true;
                continue;
            }
            if (j.at("type") == "train")
                train_.push_back(train_from(j));
            else if (j.at("type") == "val")
                val_.push_back(val_from(j));
        } catch (const json::exception& e) {
            // A line cut by a kill -9 is the only damage an append-only log can take.
            dropped = true;
            continue;
        }
        kept += line + "\n";
    }
    if (dropped)
        io::write_file_atomic(path_.string(), kept);
}

void RunLog::append(const std::string& line) {
    std::ofstream out(path_, std::ios::app);
    out << line << '\n';
    out.flush();
    if (!out)
        throw InvalidArgument(path_.string() + ": cannot append to the training log");
}

void RunLog::add(const TrainRecord& r) {
    train_.push_back(r);
    append(to_json_line(r));
}

void RunLog::add(const ValRecord& r) {
    val_.push_back(r);
    append(to_json_line(r));
}

} // namespace gcray::train
