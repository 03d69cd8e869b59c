// GEMM parameter lookup: tuning database entry for the exact device, else the built-in table.
#include "runtime/ops/gemm_tuning.hpp"

#include "runtime/tunables.hpp"

#include <cstdlib>
#include <map>
#include <mutex>
#include <string>

namespace gcray::ops {

GemmParams gemm_builtin_params(const DeviceInfo& device) {
    if (device.is_cpu()) {
        // CPUs: register tiles along 512-bit (AVX-512) or 256-bit vectors; 32 vector registers
        // hold a 12 x 32 tile of accumulators (24) plus the B row and a broadcast, 16 registers
        // a 6 x 16 tile (12).
        GemmParams avx2;
        avx2.mr = 6;
        avx2.vw = 8;
        avx2.nv = 2;
        GemmParams avx512;
        avx512.mr = 12;
        avx512.vw = 16;
        avx512.nv = 2;
        return lookup_defaults<GemmParams>(
            device, {{"pocl", "avx512", "", avx512}, {"pocl", "", "", avx2}}, avx2);
    }
    // GPUs: 64 x 64 work-group tiles from 16-deep local-memory slices, 16 x 16 work-items with
    // 4 x 4 accumulators each (a common, safe shape; not tuned on these devices yet).
    GemmParams gpu;
    gpu.tiled = 1;
    gpu.pack_t16 = 0; // element copies coalesce on GPUs; 16-wide register rows per item do not
    GemmParams small = gpu;
    small.mwg = small.nwg = 32;
    small.mdimc = small.ndimc = 8;
    return lookup_defaults<GemmParams>(
        device, {{"nvidia", "", "", gpu}, {"amd", "", "", gpu}, {"intel", "", "", gpu}}, small);
}

int* gemm_param_field(GemmParams& p, const std::string& name) {
    return name == "tiled"      ? &p.tiled
           : name == "mr"       ? &p.mr
           : name == "vw"       ? &p.vw
           : name == "nv"       ? &p.nv
           : name == "wg"       ? &p.wg
           : name == "group_m"  ? &p.group_m
           : name == "l2_kib"   ? &p.l2_kib
           : name == "pack_a"   ? &p.pack_a
           : name == "pack_t16" ? &p.pack_t16
           : name == "mwg"      ? &p.mwg
           : name == "nwg"      ? &p.nwg
           : name == "kwg"      ? &p.kwg
           : name == "mdimc"    ? &p.mdimc
           : name == "ndimc"    ? &p.ndimc
                                : nullptr;
}

std::vector<std::pair<std::string, long>> gemm_param_fields(const GemmParams& p) {
    if (p.tiled == 0)
        return {{"tiled", p.tiled},   {"mr", p.mr},         {"vw", p.vw},
                {"nv", p.nv},         {"wg", p.wg},         {"group_m", p.group_m},
                {"l2_kib", p.l2_kib}, {"pack_a", p.pack_a}, {"pack_t16", p.pack_t16}};
    return {{"tiled", p.tiled}, {"pack_t16", p.pack_t16}, {"mwg", p.mwg},    {"nwg", p.nwg},
            {"kwg", p.kwg},     {"mdimc", p.mdimc},       {"ndimc", p.ndimc}};
}

GemmParams gemm_params_from(const DeviceInfo& device,
                            const std::vector<std::shared_ptr<const TuningDb>>& dbs) {
    GemmParams p = gemm_builtin_params(device);
    const TuningEntry* e = find_tuning(dbs, "gemm", device);
    if (e == nullptr)
        return p;
    for (const auto& f : e->fields) {
        int* field = gemm_param_field(p, f.first);
        if (field == nullptr)
            throw InvalidArgument("tuning file " + e->origin + ": unknown gemm field '" + f.first +
                                  "'");
        *field = static_cast<int>(f.second);
    }
    try {
        validate_gemm_params(p);
    } catch (const InvalidArgument& err) {
        throw InvalidArgument("tuning file " + e->origin + ": " + err.what());
    }
    return p;
}

GemmParams gemm_default_params(const DeviceInfo& device) {
    // Every ops::gemm call without explicit params comes here, hundreds of times per training
    // step: resolve once per (device, driver, $GCRAY_TUNING_FILE) instead of re-reading the
    // databases and matching names each call. Errors are not cached, so a bad file keeps failing.
    const char* env = std::getenv("GCRAY_TUNING_FILE");
    const std::string key = device.platform_name + "|" + device.name + "|" + device.driver_version +
                            "|" + (env != nullptr ? env : "");
    static std::mutex mutex;
    static std::map<std::string, GemmParams> resolved;
    {
        std::lock_guard<std::mutex> lock(mutex);
        auto it = resolved.find(key);
        if (it != resolved.end())
            return it->second;
    }
    const GemmParams p = gemm_params_from(device, tuning_databases());
    std::lock_guard<std::mutex> lock(mutex);
    resolved.emplace(key, p);
    return p;
}

std::string gemm_params_origin(const DeviceInfo& device) {
    const std::vector<std::shared_ptr<const TuningDb>> dbs = tuning_databases();
    const TuningEntry* e = find_tuning(dbs, "gemm", device);
    return e == nullptr ? "built-in table" : e->origin;
}

} // namespace gcray::ops
