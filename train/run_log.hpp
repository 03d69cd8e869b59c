// The run's record (issue 9): JSON-lines in RUN/log.jsonl, one line per log interval ("train")
// and per validation ("val"), appended as the run goes and read back on resume, so curves span
// the whole run. Records past the checkpoint a run resumes from are dropped (they describe steps
// that will be trained again).
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

namespace gcray::train {

struct TrainRecord {
    std::int64_t step = 0;
    double time_s = 0; // training wall time so far (across resumes)
    double lr = 0;
    std::array<double, 5> loss{}; // diff, sdf, eik, surf, total: means over the interval
    double grad_norm = 0;         // mean pre-clip global norm over the interval
    double steps_per_s = 0;
    double step_ms = 0; // mean wall time per step
    double data_ms = 0; // mean time the loader spent building a batch
    double wait_ms = 0; // mean time the step waited for its batch
};

struct ValAtN {
    int n = 0;
    double rotation = 0, translation = 0, centre = 0; // accuracies @15 deg, @0.1, @0.1 aligned
    double rotation_30 = -1;         // accuracy @30 deg (-1: not measured, older logs)
    double rotation_median_deg = -1; // median relative-rotation error over all pairs
    int subsets = 0;
};

struct ValRecord {
    std::int64_t step = 0;
    double time_s = 0;
    std::vector<ValAtN> per_n;
    double loss_diff = -1; // held-out L_diff at t = 10, 50, 90 (fixed noise), middle N
    std::vector<std::pair<int, double>> loss_diff_t; // the same per timestep (t, L_diff)
    double loss_sdf = -1;                            // held-out L_sdf at the same examples' samples
    double sdf_l1 = -1;     // mean |F - s_gt| over the 64^3 lattice (normalised frame)
    double f_score_05 = -1; // mean F-score@0.05 of the 64^3 meshes (-1: not measured)
    double f_score_01 = -1;
    double chamfer_l1 = -1;
    double wall_s = 0; // the validation's own time
};

class RunLog {
  public:
    // Opens (creating) RUN/log.jsonl; reads its records, keeping those with step <= keep_until
    // (and rewriting the file when it drops any). keep_until < 0 keeps nothing (a fresh run).
    RunLog(const std::filesystem::path& run_dir, std::int64_t keep_until);

    void add(const TrainRecord& r);
    void add(const ValRecord& r);
    const std::vector<TrainRecord>& train() const { return train_; }
    const std::vector<ValRecord>& val() const { return val_; }
    const std::filesystem::path& path() const { return path_; }

  private:
    void append(const std::string& line);
    std::filesystem::path path_;
    std::vector<TrainRecord> train_;
    std::vector<ValRecord> val_;
};

std::string to_json_line(const TrainRecord& r);
std::string to_json_line(const ValRecord& r);

} // namespace gcray::train
