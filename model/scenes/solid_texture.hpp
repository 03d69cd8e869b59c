// Solid (3-D) procedural textures (DESIGN.md section 7, "Textures"): an albedo defined at every
// point of space and evaluated at the world hit point, so every view sees the same surface
// colours and image features correspond across views. Multi-scale by construction: fractal
// gradient noise of several octaves, marble veins, and fine cells, dots or grid lines over a
// fractal background, mapped through a palette of three colours.
//
// The device evaluates the same formulas in float (kernels/render.cl, solid_albedo) for both the
// sphere tracer and the mesh ray caster; the lattice noise hashes integer cells with 32-bit
// unsigned arithmetic, so host and device agree exactly on every cell's random values and differ
// only by float rounding of the coordinates (a pixel on a cell, dot or line edge may flip).
#pragma once

#include "model/scenes/random.hpp"

#include <Eigen/Core>

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace gcray::scenes {

// Numbers are part of the flat layout; do not renumber.
enum class TextureKind : int { Uniform = 0, Noise = 1, Marble = 2, Cells = 3, Dots = 4, Grid = 5 };
constexpr int texture_kind_count = 6;
const char* texture_kind_name(TextureKind kind);

// Definitions, with u = rotation x (texture frame), p = noise_frequency u + offset (noise
// coordinate), q = pattern_frequency u + offset + turbulence fbm(p) (1, 1, 1) (the pattern
// coordinate, warped by the noise):
//   noise(p, s)  improved gradient noise (Perlin 2002: quintic fade, 12 edge gradients picked by
//                the low 4 bits of hash(floor(p), s)), in about [-1, 1]
//   fbm(p)       sum_k gain^k noise(p_k, seed + k) / sum_k gain^k over k < octaves, with
//                p_0 = p, p_{k+1} = 2 p_k + (0.31, 0.53, 0.71) (the shift keeps the lattices of
//                the octaves from coinciding at the integer points, where noise is 0)
//   n = 0.5 + 0.5 contrast fbm(p)
// and the scalar s in [0, 1] that picks the colour, by kind:
//   Uniform  colours[0] everywhere (no s)
//   Noise    s = n
//   Marble   s = (1 - detail) (0.5 + 0.5 sin(pi q.x)) + detail n
//   Cells    s = (1 - detail) cell(floor(q)) + detail n, cell() uniform in [0, 1) per lattice cell
//   Dots     s = (1 - detail) dot(q) + detail n, dot() = a shade in [0.55, 1) of each cell's own
//            inside a sphere of radius feature (0.7 .. 1, random per cell) about a random
//            point of the cell, else 0
//   Grid     s = (1 - detail) line(q) + detail n, line() = 1 within feature of a lattice plane
// clamped to [0, 1]; the albedo blends colours[0] -> colours[1] over s in [0, 0.5] and
// colours[1] -> colours[2] over [0.5, 1].
struct SolidTexture {
    TextureKind kind = TextureKind::Uniform;
    int octaves = 4;                // of the fbm, 1..8
    double noise_frequency = 3.0;   // lattice cells per unit length of the coarsest octave
    double pattern_frequency = 8.0; // cells, dots or grid cells per unit length; marble: veins
    double gain = 0.5;              // amplitude ratio of successive octaves
    double contrast = 4.0;          // spread of the noise about 0.5 (fbm's spread is ~0.1)
    double turbulence = 0.0;        // how far the noise warps the pattern (in pattern cells)
    double detail = 0.3;            // weight of the noise over the pattern
    double feature = 0.25;          // dots: radius; grid: half line width (in pattern cells)
    std::uint32_t seed = 0;         // of the lattice hashes; < 2^24 (exact as a float)
    std::array<Eigen::Vector3d, 3> colours{Eigen::Vector3d(0.8, 0.8, 0.8),
                                           Eigen::Vector3d(0.8, 0.8, 0.8),
                                           Eigen::Vector3d(0.8, 0.8, 0.8)};
    Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity(); // world -> texture frame
    Eigen::Vector3d offset = Eigen::Vector3d::Zero();       // added in noise / pattern units

    static SolidTexture uniform(const Eigen::Vector3d& colour);

    // Albedo in [0, 1]^3 at a point of space (the definitions above).
    Eigen::Vector3d albedo(const Eigen::Vector3d& x) const;

    // Flat layout for the kernels (flat_floats floats, float4-aligned):
    //   [0] kind   [1] octaves   [2] noise frequency   [3] pattern frequency
    //   [4] gain   [5] contrast  [6] turbulence        [7] detail
    //   [8] feature   [9] seed   [10], [11] 0
    //   [12..14], [16..18], [20..22] colours 0, 1, 2;   [15], [19], [23] 0
    //   [24..26], [28..30], [32..34] rows of rotation (u_k = row_k . x);   [27], [31], [35] 0
    //   [36..38] offset   [39] 0
    static constexpr std::size_t flat_floats = 40;
    std::vector<float> to_flat_floats() const;
    // Appends the layout to `out`.
    void append_flat_floats(std::vector<float>& out) const;
    // Reads the layout back; throws InvalidArgument naming the problem.
    static SolidTexture from_flat_floats(const float* data, std::size_t count);

    // Throws InvalidArgument for an unknown kind, octaves outside 1..8, non-positive or
    // non-finite frequencies, gain outside (0, 1], detail outside [0, 1], feature outside
    // (0, 0.5), a seed of 2^24 or more, colours outside [0, 1] or a rotation that is not one.
    void validate() const;
};

// A textured (not Uniform) texture drawn from `rng`: a random kind, frequencies chosen so that
// features from about a third of the object down to a few hundredths of it exist (visible at
// 64-256 px when the unit-sphere object fills most of the image), a dark, a middle and a bright
// colour (every channel of the bright one exceeds the dark one's by at least 0.5), and a random
// orientation and offset.
SolidTexture random_solid_texture(SplitMix64& rng);
// The same from a seed (for meshes and `gcray render --texture`).
SolidTexture sample_solid_texture(std::uint64_t seed);

} // namespace gcray::scenes
