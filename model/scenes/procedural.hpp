// Procedural training objects (DESIGN.md section 7): a CSG chain of 2-6 posed primitives with an
// analytic signed distance and colours, drawn from a seed and normalised to the unit sphere, plus
// the flat float layout in which the renderer kernels receive one.
//
// Distance: parts are combined left to right, d = d_0, then d = min(d, d_i) for a union and
// d = max(d, -d_i) for a subtraction. min/max of exact distances is exact outside a union but
// only a lower bound of the distance elsewhere (inside, and near subtracted parts); what sphere
// tracing needs is that |d(x) - d(y)| <= |x - y| (Lipschitz 1), so that a step of d(x) never
// crosses the surface, and min, max and negation all keep that property.
#pragma once

#include "model/scenes/primitives.hpp"
#include "model/scenes/solid_texture.hpp"

#include <Eigen/Core>

#include <cstddef>
#include <cstdint>
#include <vector>

namespace gcray::scenes {

// Numbers are part of the flat layout; do not renumber.
enum class CsgOp : int { Union = 0, Subtract = 1 };
enum class ColourMode : int { Uniform = 0, PerPart = 1, Checker = 2, Stripes = 3, Solid = 4 };
constexpr int colour_mode_count = 5;

// One primitive placed in the world: x_world = rotation * x_primitive + centre.
struct Part {
    Primitive primitive;
    Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    CsgOp op = CsgOp::Union;
    Eigen::Vector3d colour{0.8, 0.8, 0.8}; // albedo of this part's surface in PerPart mode

    double sdf(const Eigen::Vector3d& x) const {
        return primitive.sdf(rotation.transpose() * (x - centre));
    }
};

struct ProceduralObject {
    std::vector<Part> parts; // parts[0] must be a union (it is the starting solid)
    ColourMode colour_mode = ColourMode::Uniform;
    Eigen::Vector3d colour_a{0.8, 0.8, 0.8};         // Uniform albedo; first colour of the textures
    Eigen::Vector3d colour_b{0.2, 0.2, 0.2};         // second colour of the textures
    double texture_frequency = 4.0;                  // texture cells per unit length (world)
    Eigen::Vector3d stripe_direction{0.0, 0.0, 1.0}; // unit normal of the stripes
    SolidTexture texture;                            // the albedo in Solid mode

    // The object of `seed`: the same seed gives the same object on any machine (the drawing uses
    // SplitMix64 and only +, -, *, / and sqrt). Normalised: the centre of the surface's bounding
    // box is the origin and the solid lies inside the unit sphere, touching it within ~2%.
    // Colours: 80% of the seeds get a Solid texture (random_solid_texture), 20% a Uniform albedo;
    // PerPart, Checker and Stripes are never drawn (too little texture to match views by) but
    // stay valid for objects built or read otherwise.
    static ProceduralObject generate(std::uint64_t seed);

    struct Evaluation {
        double distance; // the CSG signed distance (see the top of this file)
        int part;        // the part whose surface is the one nearest in the CSG sense
    };
    Evaluation evaluate_with_part(const Eigen::Vector3d& x) const;
    double evaluate(const Eigen::Vector3d& x) const { return evaluate_with_part(x).distance; }
    // Central differences of evaluate() with step h; |gradient| = 1 away from CSG seams and the
    // primitives' medial axes, below 1 on them.
    Eigen::Vector3d gradient(const Eigen::Vector3d& x, double h = 1e-6) const;
    // Unit outward normal (normalised gradient); zero where the gradient vanishes.
    Eigen::Vector3d normal(const Eigen::Vector3d& x) const;
    // Albedo in [0, 1]^3 at a (surface) point, by colour_mode (the kernels must match):
    //   Uniform  colour_a
    //   PerPart  the colour of evaluate_with_part(x).part (a cut shows the subtracted part's)
    //   Checker  colour_b where floor(f x) + floor(f y) + floor(f z) is odd, else colour_a
    //   Stripes  colour_b where floor(f stripe_direction . x) is odd, else colour_a
    //   Solid    texture.albedo(x) (model/scenes/solid_texture.hpp)
    // with f = texture_frequency.
    Eigen::Vector3d albedo(const Eigen::Vector3d& x) const;

    // Flat layout for the kernels, all float, float4-aligned:
    //   header, 16 floats:
    //     [0] part count P   [1] colour mode   [2] texture frequency   [3] 0
    //     [4..6] colour_a    [7] 0    [8..10] colour_b    [11] 0
    //     [12..14] stripe direction   [15] 0
    //   then part i at 16 + 28 i, 28 floats (7 float4):
    //     [0] primitive type   [1] CSG op   [2] 0   [3] 0
    //     [4..7] primitive params (see primitives.hpp; unused ones 0)
    //     [8..10] centre   [11] 0
    //     [12..14], [16..18], [20..22] rows of the world -> primitive rotation (rotation^T), so
    //         x_primitive = row . (x - centre);   [15], [19], [23] 0
    //     [24..26] part colour   [27] 0
    //   then the texture at 16 + 28 P, SolidTexture::flat_floats (40) floats in its own layout
    //   (solid_texture.hpp), written for every mode and read by the kernels in Solid mode only.
    std::vector<float> to_flat_floats() const;
    // Reads that layout back; throws InvalidArgument naming the problem on a malformed array.
    // The layout without the texture block (16 + 28 P floats, as written before Solid mode
    // existed) is read too, for a mode other than Solid.
    static ProceduralObject from_flat_floats(const float* data, std::size_t count);

    // Throws InvalidArgument for no parts, a first part that is not a union, bad primitive
    // parameters, non-rotations (|R^T R - I| > 1e-5, loose enough for rotations read back from
    // floats), non-finite values or colours outside [0, 1].
    void validate() const;
};

constexpr std::size_t flat_header_floats = 16;
constexpr std::size_t flat_part_floats = 28;
// Floats of the whole flat layout of an object of `parts` parts.
constexpr std::size_t flat_object_floats(std::size_t parts) {
    return flat_header_floats + flat_part_floats * parts + SolidTexture::flat_floats;
}

} // namespace gcray::scenes
