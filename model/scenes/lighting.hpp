// Seeded per-scene lighting (DESIGN.md section 7, "Light direction varies"): the directional
// light comes from anywhere over the upper hemisphere (+z is up, as for the cameras), and the
// ambient and diffuse terms vary within ranges that keep every view lit (the ambient term alone
// lights the side facing away) and below saturation (ambient + diffuse <= 1).
#pragma once

#include "model/render/views.hpp"

#include <cstdint>

namespace gcray::scenes {

struct LightingRanges {
    // Elevation of the direction towards the light, uniform over the area of that band of the
    // sphere (z = sin(elevation) uniform), and azimuth uniform in [0, 360).
    double elevation_min_deg = 10.0, elevation_max_deg = 80.0;
    // The images are linear (no gamma), so the side away from the light keeps 40-60% of its
    // brightness: darker, its texture's contrast falls below what SIFT detects.
    double ambient_min = 0.4, ambient_max = 0.6;
    double total_min = 0.95, total_max = 1.0; // ambient + diffuse (the lit side's brightness)
};

// The lighting of scene `scene_seed` (background black, as render::Lighting's default); its own
// sub-stream of the seed, so drawing it changes no other part of the scene. Reproducible across
// machines up to the last bits of libm's sin/cos. Throws InvalidArgument for unusable ranges.
render::Lighting sample_lighting(std::uint64_t scene_seed, const LightingRanges& ranges = {});

// `settings` with the direction, ambient and diffuse of sample_lighting(scene_seed) (its
// background kept).
render::RenderSettings with_scene_lighting(render::RenderSettings settings,
                                           std::uint64_t scene_seed);

} // namespace gcray::scenes
