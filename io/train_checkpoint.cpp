// Training checkpoints as safetensors (train_checkpoint.hpp).
#include "io/train_checkpoint.hpp"

#include "io/atomic_file.hpp"
#include "io/checkpoint.hpp"
#include "runtime/error.hpp"
#include "runtime/hash.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <limits>
#include <map>
#include <system_error>
#include <vector>

#include <unistd.h>

namespace gcray::io {

namespace fs = std::filesystem;

namespace {

// The prefixes of the state beside the weights, in file order.
constexpr const char* kEmaPrefix = "ema.";
constexpr const char* kMomentPrefixes[] = {"optimizer.m.", "optimizer.v."};
constexpr const char* kChecksumKey = "checksum";
constexpr const char* kChecksumScheme = "fnv1a64:";
constexpr const char* kFilePrefix = "step_";
constexpr const char* kFileSuffix = ".safetensors";

std::string in_quotes(const std::string& s) {
    return "\"" + s + "\"";
}

// A non-negative decimal that fits int64, or -1.
std::int64_t parse_step(const std::string& text) {
    if (text.empty() || text.size() > 18 ||
        !std::all_of(text.begin(), text.end(), [](char c) { return c >= '0' && c <= '9'; }))
        return -1;
    return std::stoll(text);
}

// Length-prefixed, so that no two different contents hash the same byte stream.
std::uint64_t hash_field(std::uint64_t h, std::string_view bytes) {
    const std::uint64_t n = bytes.size();
    h = fnv1a64(std::string_view(reinterpret_cast<const char*>(&n), sizeof n), h);
    return fnv1a64(bytes, h);
}

const std::string& metadata_value(const SafeTensorsFile& file, const char* key) {
    const auto it = file.metadata().find(key);
    if (it == file.metadata().end())
        throw InvalidArgument(file.source() + ": no " + in_quotes(key) +
                              " in the metadata of a training checkpoint");
    return it->second;
}

void check_ema_layout(const net::GCRayNet& net, const Tensor& ema_params) {
    const Tensor& params = net.store().params_flat();
    if (ema_params.numel() != params.numel() || ema_params.dtype() != params.dtype())
        throw InvalidArgument("training checkpoint: the EMA parameters have " +
                              std::to_string(ema_params.numel()) +
                              " elements, the network's parameter arena " +
                              std::to_string(params.numel()) + " f32 elements");
}

struct Found {
    std::int64_t step;
    fs::path path;
};

// The files named as checkpoints in `dir`, ascending by step (other files are not ours).
std::vector<Found> list_checkpoints(const fs::path& dir) {
    std::vector<Found> found;
    std::error_code ec;
    for (const fs::directory_entry& e : fs::directory_iterator(dir, ec)) {
        const std::string name = e.path().filename().string();
        const std::size_t pre = std::char_traits<char>::length(kFilePrefix);
        const std::size_t suf = std::char_traits<char>::length(kFileSuffix);
        if (name.size() <= pre + suf || name.compare(0, pre, kFilePrefix) != 0 ||
            name.compare(name.size() - suf, suf, kFileSuffix) != 0)
            continue;
        const std::int64_t step = parse_step(name.substr(pre, name.size() - pre - suf));
        if (step >= 0 && e.is_regular_file(ec))
            found.push_back({step, e.path()});
    }
    std::sort(found.begin(), found.end(), [](const Found& a, const Found& b) {
        return a.step != b.step ? a.step < b.step : a.path < b.path;
    });
    return found;
}

// After `written` is in place: the newest keep_last checkpoints up to its step stay, and
// temporary files of saves that died before their rename (write_file_atomic names them
// ".<name>.tmp-<pid>-<n>") go, except this process's own. A file that cannot be removed is left
// for the next save to retry: failing a training run over disk hygiene would cost more.
void prune(const fs::path& dir, std::int64_t written, int keep_last) {
    std::vector<Found> older;
    for (const Found& f : list_checkpoints(dir))
        if (f.step < written)
            older.push_back(f);
    std::error_code ec;
    const std::size_t keep_older = static_cast<std::size_t>(keep_last - 1);
    for (std::size_t i = 0; i + keep_older < older.size(); ++i)
        fs::remove(older[i].path, ec);
    const std::string own = ".tmp-" + std::to_string(::getpid()) + "-";
    for (const fs::directory_entry& e : fs::directory_iterator(dir, ec)) {
        const std::string name = e.path().filename().string();
        if (name.rfind(std::string(".") + kFilePrefix, 0) == 0 &&
            name.find(std::string(kFileSuffix) + ".tmp-") != std::string::npos &&
            name.find(own) == std::string::npos)
            fs::remove(e.path(), ec);
    }
}

} // namespace

std::string train_checkpoint_checksum(const std::map<std::string, std::string>& metadata,
                                      std::vector<SafeTensorOut> tensors) {
    std::uint64_t h = fnv1a64("");
    for (const auto& [key, value] : metadata)
        if (key != kChecksumKey)
            h = hash_field(hash_field(h, key), value);
    std::sort(tensors.begin(), tensors.end(),
              [](const SafeTensorOut& a, const SafeTensorOut& b) { return a.name < b.name; });
    for (const SafeTensorOut& t : tensors) {
        h = hash_field(hash_field(h, t.name), t.dtype);
        std::string dims;
        for (const std::int64_t d : t.shape)
            dims += std::to_string(d) + ",";
        h = hash_field(h, dims);
        const std::size_t bytes = shape_numel(t.shape) * safetensors_dtype_size(t.dtype);
        h = hash_field(h, std::string_view(static_cast<const char*>(t.data), bytes));
    }
    return kChecksumScheme + hex64(h);
}

fs::path train_checkpoint_dir(const fs::path& run_dir) {
    return run_dir / "checkpoints";
}

fs::path train_checkpoint_path(const fs::path& run_dir, std::int64_t step) {
    if (step < 0)
        throw InvalidArgument("training checkpoint: step " + std::to_string(step) + " is negative");
    char name[64];
    std::snprintf(name, sizeof name, "%s%08lld%s", kFilePrefix, static_cast<long long>(step),
                  kFileSuffix);
    return train_checkpoint_dir(run_dir) / name;
}

namespace {

struct Checked {
    TrainCheckpoint state;
    net::ModelConfig config;
};

Checked check_file(const SafeTensorsFile& file) {
    const std::string& src = file.source();
    const auto format = file.metadata().find("format");
    if (format == file.metadata().end())
        throw InvalidArgument(src +
                              ": not a training checkpoint: no \"format\" in the metadata "
                              "(a training checkpoint says " +
                              in_quotes(kTrainCheckpointFormat) + ")");
    if (format->second != kTrainCheckpointFormat)
        throw InvalidArgument(
            src + ": not a training checkpoint: its format is " + in_quotes(format->second) +
            ", not " + in_quotes(kTrainCheckpointFormat) +
            (format->second.rfind("gcray-weights", 0) == 0
                 ? " (a weights file, as save_weights writes: it has no EMA weights or optimizer "
                   "state to resume a run from)"
                 : ""));
    const std::string& version = metadata_value(file, "version");
    if (version != std::to_string(kTrainCheckpointVersion))
        throw InvalidArgument(src + ": training checkpoint version " + in_quotes(version) +
                              "; this build reads version " +
                              std::to_string(kTrainCheckpointVersion));
    // A missing key is named before the checksum fails over it.
    const std::string& config = metadata_value(file, "config");
    const std::string& train = metadata_value(file, "train");
    const std::string& step = metadata_value(file, "step");
    const std::string& stored = metadata_value(file, kChecksumKey);
    std::vector<SafeTensorOut> records;
    for (const SafeTensorInfo& t : file.tensors())
        records.push_back({t.name, t.dtype, t.shape, file.raw(t)});
    const std::string actual = train_checkpoint_checksum(file.metadata(), records);
    if (stored != actual)
        throw InvalidArgument(src + ": damaged: the checksum in the metadata is " +
                              in_quotes(stored) + ", the contents hash to " + in_quotes(actual));
    Checked c;
    c.state.step = parse_step(step);
    if (c.state.step < 0)
        throw InvalidArgument(src + ": the metadata step " + in_quotes(step) +
                              " is not a step number");
    c.state.train_json = train;
    if (!nlohmann::json::accept(train))
        throw InvalidArgument(src + ": the \"train\" metadata is not JSON");
    c.config = net::config_from_json(config, src);
    return c;
}

} // namespace

TrainCheckpoint check_train_checkpoint(const SafeTensorsFile& file) {
    return check_file(file).state;
}

fs::path save_train_checkpoint(Context& ctx, const net::GCRayNet& net, const Tensor& ema_params,
                               const TrainCheckpoint& state, const fs::path& run_dir,
                               int keep_last) {
    const fs::path path = train_checkpoint_path(run_dir, state.step);
    if (keep_last < 1)
        throw InvalidArgument(path.string() + ": keep_last is " + std::to_string(keep_last) +
                              ", at least 1 (the checkpoint being written)");
    if (!nlohmann::json::accept(state.train_json))
        throw InvalidArgument(path.string() + ": the trainer's state is not JSON");
    check_ema_layout(net, ema_params);

    const nn::Store& store = net.store();
    std::vector<HostTensor> tensors = checkpoint_tensors(ctx, store, store.params_flat());
    const auto append = [&](const Tensor& arena, const char* prefix) {
        for (HostTensor& t : checkpoint_tensors(ctx, store, arena, prefix))
            tensors.push_back(std::move(t));
    };
    append(ema_params, kEmaPrefix);
    append(store.adam_m_flat(), kMomentPrefixes[0]);
    append(store.adam_v_flat(), kMomentPrefixes[1]);
    const std::vector<SafeTensorOut> records = safetensor_records(tensors);

    std::map<std::string, std::string> metadata{
        {"config", net::config_to_json(net.config())},
        {"train", state.train_json},
        {"step", std::to_string(state.step)},
        {"format", kTrainCheckpointFormat},
        {"version", std::to_string(kTrainCheckpointVersion)},
    };
    metadata[kChecksumKey] = train_checkpoint_checksum(metadata, records);

    const fs::path dir = path.parent_path();
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (ec)
        throw InvalidArgument(dir.string() + ": cannot create the folder: " + ec.message());
    write_safetensors(path.string(), records, metadata);
    sync_folder(dir.string());
    prune(dir, state.step, keep_last);
    return path;
}

TrainCheckpoint load_train_checkpoint(Context& ctx, net::GCRayNet& net, const Tensor& ema_params,
                                      const fs::path& path) {
    check_ema_layout(net, ema_params);
    const SafeTensorsFile file = read_safetensors(path.string());
    const auto [state, saved] = check_file(file);
    const std::string& src = file.source();

    // Every key matters to an exact continuation (the loss weights and the schedule too), so
    // any difference refuses the file; all of them are named, so one edit fixes the run.
    std::string mismatch;
    for (const std::string& key : net::config_differences(saved, net.config()))
        mismatch += (mismatch.empty() ? "" : "; ") + key + " is " + net::config_value(saved, key) +
                    " in the checkpoint, " + net::config_value(net.config(), key) + " in this run";
    if (!mismatch.empty())
        throw InvalidArgument(src + ": config mismatch: " + mismatch);

    // F32 only: a half-precision moment could not continue the run exactly.
    const nn::Store& store = net.store();
    const std::string prefixes[] = {"", kEmaPrefix, kMomentPrefixes[0], kMomentPrefixes[1]};
    std::vector<ExpectedTensor> expected;
    for (const std::string& prefix : prefixes)
        for (const nn::CheckpointEntry& e : store.checkpoint_entries())
            expected.push_back({prefix + e.name, e.shape, {"F32"}});
    require_tensors(file, expected);

    const Tensor* arenas[] = {&store.params_flat(), &ema_params, &store.adam_m_flat(),
                              &store.adam_v_flat()};
    for (std::size_t i = 0; i < 4; ++i) {
        std::vector<HostTensor> tensors;
        for (const nn::CheckpointEntry& e : store.checkpoint_entries())
            tensors.push_back({e.name, e.shape, file.read_f32(prefixes[i] + e.name)});
        write_checkpoint_tensors(ctx, store, *arenas[i], tensors);
    }
    return state;
}

std::optional<fs::path> latest_train_checkpoint(const fs::path& run_dir, std::ostream& warnings) {
    const fs::path dir = train_checkpoint_dir(run_dir);
    std::error_code ec;
    if (!fs::is_directory(dir, ec))
        return std::nullopt;
    const std::vector<Found> found = list_checkpoints(dir);
    std::string newest_problem;
    for (auto it = found.rbegin(); it != found.rend(); ++it) {
        try {
            const TrainCheckpoint state =
                check_train_checkpoint(read_safetensors(it->path.string()));
            if (state.step != it->step)
                throw InvalidArgument(it->path.string() + ": named for step " +
                                      std::to_string(it->step) + " but holds step " +
                                      std::to_string(state.step));
            return it->path;
        } catch (const InvalidArgument& e) {
            warnings << "warning: skipping an unusable training checkpoint: " << e.what() << "\n";
            if (newest_problem.empty())
                newest_problem = e.what();
        }
    }
    if (found.empty())
        return std::nullopt;
    const std::string what = found.size() == 1 ? "the only training checkpoint is unusable"
                                               : "none of the " + std::to_string(found.size()) +
                                                     " training checkpoints is usable";
    throw InvalidArgument(dir.string() + ": " + what + "; the newest: " + newest_problem);
}

} // namespace gcray::io
