// Network checkpoints as safetensors (checkpoint.hpp).
#include "io/checkpoint.hpp"

#include "io/atomic_file.hpp"
#include "io/train_checkpoint.hpp"
#include "model/net/config.hpp"
#include "runtime/error.hpp"

#include <filesystem>

namespace gcray::io {

namespace {

std::size_t entry_base(const nn::Store& store, const nn::CheckpointEntry& e) {
    return store.param(nn::Store::Slot{e.slot}).offset() - store.params_flat().offset() + e.offset;
}

} // namespace

std::vector<HostTensor> checkpoint_tensors(Context& ctx, const nn::Store& store,
                                           const Tensor& arena, const std::string& prefix) {
    const std::vector<float> all = ctx.read<float>(arena);
    std::vector<HostTensor> out;
    for (const nn::CheckpointEntry& e : store.checkpoint_entries()) {
        HostTensor t{prefix + e.name, e.shape, std::vector<float>(shape_numel(e.shape))};
        const float* src = all.data() + entry_base(store, e);
        if (e.transposed) { // stored [in, out] row-major; PyTorch's [out, in]
            const std::int64_t rows = e.shape[0], cols = e.shape[1];
            for (std::int64_t r = 0; r < rows; ++r)
                for (std::int64_t c = 0; c < cols; ++c)
                    t.values[static_cast<std::size_t>(r * cols + c)] =
                        src[static_cast<std::size_t>(c * rows + r)];
        } else {
            std::copy(src, src + t.values.size(), t.values.begin());
        }
        out.push_back(std::move(t));
    }
    return out;
}

void write_checkpoint_tensors(Context& ctx, const nn::Store& store, const Tensor& arena,
                              const std::vector<HostTensor>& tensors) {
    std::vector<float> all = ctx.read<float>(arena);
    const auto& entries = store.checkpoint_entries();
    if (tensors.size() != entries.size())
        throw InvalidArgument("checkpoint: " + std::to_string(tensors.size()) +
                              " tensors for a network of " + std::to_string(entries.size()));
    for (std::size_t i = 0; i < entries.size(); ++i) {
        const nn::CheckpointEntry& e = entries[i];
        const HostTensor& t = tensors[i];
        if (t.name != e.name || t.values.size() != shape_numel(e.shape))
            throw InvalidArgument("checkpoint: tensor '" + t.name + "' does not match '" + e.name +
                                  "' " + shape_string(e.shape));
        float* dst = all.data() + entry_base(store, e);
        if (e.transposed) {
            const std::int64_t rows = e.shape[0], cols = e.shape[1];
            for (std::int64_t r = 0; r < rows; ++r)
                for (std::int64_t c = 0; c < cols; ++c)
                    dst[static_cast<std::size_t>(c * rows + r)] =
                        t.values[static_cast<std::size_t>(r * cols + c)];
        } else {
            std::copy(t.values.begin(), t.values.end(), dst);
        }
    }
    ctx.write(arena, all);
}

std::vector<SafeTensorOut> safetensor_records(const std::vector<HostTensor>& tensors) {
    std::vector<SafeTensorOut> out;
    for (const HostTensor& t : tensors)
        out.push_back({t.name, "F32", t.shape, t.values.data()});
    return out;
}

void save_weights(Context& ctx, const net::GCRayNet& net, const std::string& path, bool f16,
                  std::map<std::string, std::string> metadata) {
    const std::vector<HostTensor> tensors =
        checkpoint_tensors(ctx, net.store(), net.store().params_flat());
    metadata["config"] = net::config_to_json(net.config());
    metadata["format"] = "gcray-weights-1";
    write_safetensors(path, safetensor_records(tensors), metadata, f16);
}

net::ModelConfig checkpoint_config(const std::string& path) {
    const SafeTensorsFile file = read_safetensors(path);
    const auto it = file.metadata().find("config");
    if (it == file.metadata().end())
        throw InvalidArgument(path + ": no model config in the safetensors metadata (\"config\")");
    return net::config_from_json(it->second, path);
}

void load_weights(Context& ctx, net::GCRayNet& net, const std::string& path,
                  const std::string& prefix) {
    const SafeTensorsFile file = read_safetensors(path);
    // A training checkpoint is a weights file too: once its checksum holds, the tensors beside the
    // weights (EMA, moments) are not "extra".
    const auto format = file.metadata().find("format");
    const bool training =
        format != file.metadata().end() && format->second == kTrainCheckpointFormat;
    if (training)
        check_train_checkpoint(file);
    const auto it = file.metadata().find("config");
    if (it == file.metadata().end())
        throw InvalidArgument(path + ": no model config in the safetensors metadata (\"config\")");
    const net::ModelConfig saved = net::config_from_json(it->second, path);
    // Loss weights and the diffusion's sampling do not change the tensors; the architecture must
    // match, which the names and shapes below check tensor by tensor.
    std::vector<ExpectedTensor> expected;
    for (const nn::CheckpointEntry& e : net.store().checkpoint_entries())
        expected.push_back({prefix + e.name, e.shape, {"F32", "F16"}});
    require_tensors(file, expected, /*allow_extra=*/training);
    if (saved.denoiser.prediction != net.config().denoiser.prediction ||
        saved.denoiser.sdf_condition != net.config().denoiser.sdf_condition ||
        saved.sdf.reduce != net.config().sdf.reduce || saved.sdf.beta != net.config().sdf.beta ||
        saved.triplane.bound != net.config().triplane.bound)
        throw InvalidArgument(path +
                              ": the checkpoint's config (prediction, SDF conditioning, "
                              "SDF reduce/beta or triplane bound) differs from the network's");
    std::vector<HostTensor> tensors;
    for (const nn::CheckpointEntry& e : net.store().checkpoint_entries())
        tensors.push_back({e.name, e.shape, file.read_f32(prefix + e.name)});
    write_checkpoint_tensors(ctx, net.store(), net.store().params_flat(), tensors);
}

void load_trained_weights(Context& ctx, net::GCRayNet& net, const std::string& path) {
    const auto meta = read_safetensors(path).metadata();
    const auto format = meta.find("format");
    const bool training = format != meta.end() && format->second == kTrainCheckpointFormat;
    load_weights(ctx, net, path, training ? "ema." : "");
}

std::string trained_weights_file(const std::string& given) {
    namespace fs = std::filesystem;
    std::string path = given;
    fs::path config_json;
    if (fs::is_directory(path)) {
        config_json = fs::path(path) / "config.json";
        path = (fs::path(path) / "weights.safetensors").string();
    }
    if (!fs::exists(path))
        throw InvalidArgument(path + ": no weights (train a model with `gcray train`, or name "
                                     "another weights file)");
    if (!config_json.empty() && fs::exists(config_json)) {
        const net::ModelConfig beside =
            net::config_from_json(read_file_bytes(config_json.string()), config_json.string());
        const net::ModelConfig own = checkpoint_config(path);
        const std::vector<std::string> diff = net::config_differences(own, beside);
        if (!diff.empty())
            throw InvalidArgument(config_json.string() + ": not the config of " + path + " (" +
                                  diff.front() + " is " + net::config_value(beside, diff.front()) +
                                  ", the weights' " + net::config_value(own, diff.front()) + ")");
    }
    return path;
}

} // namespace gcray::io
