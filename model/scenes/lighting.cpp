// Drawing the per-scene light.
#include "model/scenes/lighting.hpp"

#include "model/scenes/random.hpp"
#include "runtime/error.hpp"

#include <algorithm>
#include <cmath>

namespace gcray::scenes {
namespace {

constexpr double deg = 3.14159265358979323846 / 180.0;
constexpr std::uint64_t kLightingStream = 0x6c69676874ull; // "light"

} // namespace

render::Lighting sample_lighting(std::uint64_t scene_seed, const LightingRanges& r) {
    const bool ok = r.elevation_min_deg >= 0.0 && r.elevation_min_deg <= r.elevation_max_deg &&
                    r.elevation_max_deg <= 90.0 && r.ambient_min >= 0.0 &&
                    r.ambient_min <= r.ambient_max && r.total_min <= r.total_max &&
                    r.ambient_max <= r.total_min && std::isfinite(r.total_max);
    if (!ok)
        throw InvalidArgument("sample_lighting: need 0 <= elevation_min <= elevation_max <= 90 "
                              "degrees and 0 <= ambient_min <= ambient_max <= total_min <= "
                              "total_max (finite)");
    SplitMix64 rng(derive_seed(scene_seed, kLightingStream));
    const double z =
        rng.uniform(std::sin(deg * r.elevation_min_deg), std::sin(deg * r.elevation_max_deg));
    const double azimuth = rng.uniform(0.0, 2.0 * 3.14159265358979323846);
    const double horizontal = std::sqrt(std::max(0.0, 1.0 - z * z));
    render::Lighting lighting;
    lighting.to_light = {horizontal * std::cos(azimuth), horizontal * std::sin(azimuth), z};
    lighting.ambient = rng.uniform(r.ambient_min, r.ambient_max);
    lighting.diffuse = rng.uniform(r.total_min, r.total_max) - lighting.ambient;
    return lighting;
}

render::RenderSettings with_scene_lighting(render::RenderSettings settings,
                                           std::uint64_t scene_seed) {
    const render::Lighting drawn = sample_lighting(scene_seed);
    settings.lighting.to_light = drawn.to_light;
    settings.lighting.ambient = drawn.ambient;
    settings.lighting.diffuse = drawn.diffuse;
    return settings;
}

} // namespace gcray::scenes
