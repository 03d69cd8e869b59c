// Network checkpoints (DESIGN.md §6, docs/model.md "Checkpoint names"): the parameters as
// safetensors under the names and [out, in] layouts a PyTorch module of the same structure has,
// with the model config as JSON in the header's metadata ("config"). Loading checks every name,
// shape and dtype against the network and says which tensor is wrong and how.
#pragma once

#include "io/safetensors.hpp"
#include "model/net/gcray_net.hpp"

#include <map>
#include <string>
#include <vector>

namespace gcray::io {

// One checkpoint tensor on the host, in PyTorch's layout.
struct HostTensor {
    std::string name;
    std::vector<std::int64_t> shape;
    std::vector<float> values;
};

// The store's checkpoint entries read from `arena` (store.params_flat() for the weights,
// store.grads_flat() for their gradients), transposed where the kernels' layout differs.
std::vector<HostTensor> checkpoint_tensors(Context& ctx, const nn::Store& store,
                                           const Tensor& arena, const std::string& prefix = "");
// Writes host tensors back into `arena` (the inverse of checkpoint_tensors).
void write_checkpoint_tensors(Context& ctx, const nn::Store& store, const Tensor& arena,
                              const std::vector<HostTensor>& tensors);

// Safetensors records of host tensors (pointers into `tensors`, which must outlive them).
std::vector<SafeTensorOut> safetensor_records(const std::vector<HostTensor>& tensors);

// Writes the network's weights atomically (f16: stored as half precision, e.g. shipped weights).
void save_weights(Context& ctx, const net::GCRayNet& net, const std::string& path, bool f16 = false,
                  std::map<std::string, std::string> metadata = {});
// The config a checkpoint was written with (to build the network that loads it).
net::ModelConfig checkpoint_config(const std::string& path);
// Loads weights into the network: every tensor must be present with the network's shape (F32 or
// F16), nothing else may be in the file, and its config must describe the same architecture.
// A training checkpoint (io/train_checkpoint.hpp) is accepted too, its other tensors skipped;
// prefix "ema." loads its EMA weights instead. Errors name the file and the tensor.
void load_weights(Context& ctx, net::GCRayNet& net, const std::string& path,
                  const std::string& prefix = "");
// The weights a trained model is used with: a weights file as it is, a training checkpoint by its
// EMA weights (what validation scores and shipping keeps).
void load_trained_weights(Context& ctx, net::GCRayNet& net, const std::string& path);
// The weights file a user's PATH names: a file as it is, or a folder holding weights.safetensors
// (what `weights/` ships) and perhaps the config.json it was trained with, which must then be the
// weights' own. Throws InvalidArgument naming the file when there are no weights or the configs
// differ (naming the first key that does).
std::string trained_weights_file(const std::string& path);

} // namespace gcray::io
