// Where GEMM parameters come from: the tuning databases (runtime/tuning_db.hpp) for the exact
// device, else the built-in vendor -> architecture -> device table, else safe defaults; and the
// names GemmParams fields have in tuning files and on the tuner's command line.
#pragma once

#include "runtime/ops/gemm.hpp"
#include "runtime/tuning_db.hpp"

#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace gcray::ops {

// The built-in table alone (no tuning files): what unknown devices get.
GemmParams gemm_builtin_params(const DeviceInfo& device);

// gemm_builtin_params() overlaid with the fields of the first "gemm" entry for this device in
// `dbs` (most preferred first). Throws InvalidArgument naming the entry's file:line when it has
// an unknown field or its values do not form valid parameters.
GemmParams gemm_params_from(const DeviceInfo& device,
                            const std::vector<std::shared_ptr<const TuningDb>>& dbs);

// Where gemm_default_params() found this device's parameters: the entry's "file:line", or
// "built-in table" (for bench banners, so a number names what produced it).
std::string gemm_params_origin(const DeviceInfo& device);

// The GemmParams member called `name` in tuning files and candidate specs, or nullptr.
int* gemm_param_field(GemmParams& p, const std::string& name);
// The fields that matter for p's compute path (gemm_reg or gemm_tiled), as a tuning entry holds
// them.
std::vector<std::pair<std::string, long>> gemm_param_fields(const GemmParams& p);

} // namespace gcray::ops
