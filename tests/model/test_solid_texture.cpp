// Solid textures and per-scene lighting on the host: the flat layout, determinism, the 80/20
// split of the procedural generator, colour contrast, variation at coarse and fine scales, the
// integer lattice hashing, and the ranges of the seeded light.
#include "model/scenes/lighting.hpp"
#include "model/scenes/procedural.hpp"
#include "model/scenes/random.hpp"
#include "model/scenes/solid_texture.hpp"
#include "runtime/error.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <set>

using Eigen::Vector3d;
using gcray::InvalidArgument;
using gcray::scenes::ColourMode;
using gcray::scenes::ProceduralObject;
using gcray::scenes::SolidTexture;
using gcray::scenes::SplitMix64;
using gcray::scenes::TextureKind;

namespace {

constexpr double kPi = 3.14159265358979323846;

double luminance(const Vector3d& c) {
    return 0.299 * c.x() + 0.587 * c.y() + 0.114 * c.z();
}

// The first drawn texture of `kind` from seeds `seed`, `seed` + 1, ...
SolidTexture texture_of_kind(TextureKind kind, std::uint64_t seed) {
    for (;; ++seed) {
        const SolidTexture t = gcray::scenes::sample_solid_texture(seed);
        if (t.kind == kind)
            return t;
    }
}

const TextureKind kTextured[] = {TextureKind::Noise, TextureKind::Marble, TextureKind::Cells,
                                 TextureKind::Dots, TextureKind::Grid};

} // namespace

TEST(ProceduralTexture, FlatLayoutRoundTrips) {
    SplitMix64 rng(4);
    for (std::uint64_t seed = 0; seed < 40; ++seed) {
        const SolidTexture t = gcray::scenes::sample_solid_texture(seed);
        const std::vector<float> flat = t.to_flat_floats();
        ASSERT_EQ(flat.size(), SolidTexture::flat_floats);
        EXPECT_EQ(flat[0], static_cast<float>(static_cast<int>(t.kind)));
        EXPECT_EQ(flat[9], static_cast<float>(t.seed)); // < 2^24: exact
        const SolidTexture back = SolidTexture::from_flat_floats(flat.data(), flat.size());
        EXPECT_EQ(back.to_flat_floats(), flat); // floats read back to the same floats
        EXPECT_EQ(back.seed, t.seed);
        // Parameters rounded to float move the albedo by float rounding, except where a point
        // sits on a cell, dot or line edge (none of 200 random points does, in practice).
        int far = 0;
        for (int k = 0; k < 200; ++k) {
            const Vector3d x = rng.uniform(0.0, 1.0) * gcray::scenes::uniform_direction(rng);
            far += (back.albedo(x) - t.albedo(x)).cwiseAbs().maxCoeff() > 1e-4;
        }
        EXPECT_LE(far, 2) << "seed " << seed;
    }
}

TEST(ProceduralTexture, RejectsMalformedLayouts) {
    const std::vector<float> good = gcray::scenes::sample_solid_texture(3).to_flat_floats();
    auto read = [](std::vector<float> v) {
        return SolidTexture::from_flat_floats(v.data(), v.size());
    };
    EXPECT_NO_THROW(read(good));
    EXPECT_THROW(read(std::vector<float>(good.begin(), good.end() - 1)), InvalidArgument);
    auto broken = good;
    broken[0] = 6.0f; // no kind 6
    EXPECT_THROW(read(broken), InvalidArgument);
    broken = good;
    broken[1] = 9.0f; // too many octaves
    EXPECT_THROW(read(broken), InvalidArgument);
    broken = good;
    broken[9] = 16777216.0f; // seed 2^24 would not survive the float
    EXPECT_THROW(read(broken), InvalidArgument);
    broken = good;
    broken[20] = 1.5f; // a colour above 1
    EXPECT_THROW(read(broken), InvalidArgument);
    broken = good;
    broken[24] *= 2.0f; // not a rotation
    EXPECT_THROW(read(broken), InvalidArgument);
    broken = good;
    broken[2] = NAN;
    EXPECT_THROW(read(broken), InvalidArgument);

    // A procedural object in Solid mode carries the block; the old layout without it is read
    // for the other modes only.
    ProceduralObject o = ProceduralObject::generate(1);
    o.colour_mode = ColourMode::Checker;
    std::vector<float> flat = o.to_flat_floats();
    ASSERT_EQ(flat.size(), gcray::scenes::flat_object_floats(o.parts.size()));
    flat.resize(flat.size() - SolidTexture::flat_floats);
    EXPECT_EQ(ProceduralObject::from_flat_floats(flat.data(), flat.size()).colour_mode,
              ColourMode::Checker);
    flat[1] = static_cast<float>(static_cast<int>(ColourMode::Solid));
    EXPECT_THROW(ProceduralObject::from_flat_floats(flat.data(), flat.size()), InvalidArgument);
}

TEST(ProceduralTexture, SameSeedSameTextureAndObject) {
    for (std::uint64_t seed : {0ull, 5ull, 99ull, 123456789ull}) {
        EXPECT_EQ(gcray::scenes::sample_solid_texture(seed).to_flat_floats(),
                  gcray::scenes::sample_solid_texture(seed).to_flat_floats());
        const ProceduralObject a = ProceduralObject::generate(seed);
        const ProceduralObject b = ProceduralObject::generate(seed);
        EXPECT_EQ(a.to_flat_floats(), b.to_flat_floats()); // bit for bit, texture included
        SplitMix64 rng(seed);
        for (int k = 0; k < 20; ++k) {
            const Vector3d x = gcray::scenes::uniform_in_ball(rng);
            EXPECT_EQ(a.albedo(x), b.albedo(x));
        }
    }
    EXPECT_NE(gcray::scenes::sample_solid_texture(1).to_flat_floats(),
              gcray::scenes::sample_solid_texture(2).to_flat_floats());
}

// 80% Solid, 20% Uniform; no other mode; every kind drawn; the drawn parameters in their ranges.
TEST(ProceduralTexture, GeneratorGivesEightyPercentSolidTextures) {
    const int seeds = 200; // generate() costs ~40 ms (the octree bounds)
    int solid = 0;
    std::set<int> modes, kinds;
    for (std::uint64_t seed = 0; seed < static_cast<std::uint64_t>(seeds); ++seed) {
        const ProceduralObject o = ProceduralObject::generate(seed);
        modes.insert(static_cast<int>(o.colour_mode));
        if (o.colour_mode != ColourMode::Solid)
            continue;
        ++solid;
        const SolidTexture& t = o.texture;
        kinds.insert(static_cast<int>(t.kind));
        EXPECT_NE(t.kind, TextureKind::Uniform);
        // Coarse: the first octave's cells are an eighth of the object's radius or larger;
        // fine: several octaves, the finest between 1/16 and 1/32 of a unit (3 px at 256 px).
        EXPECT_LE(t.noise_frequency, 8.0);
        EXPECT_GE(t.octaves, 3);
        const double finest = t.noise_frequency * std::ldexp(1.0, t.octaves - 1);
        EXPECT_GE(finest, 16.0) << "seed " << seed;
        EXPECT_LE(finest, 32.0) << "seed " << seed;
        for (int c = 0; c < 3; ++c)
            EXPECT_GE(t.colours[2][c] - t.colours[0][c], 0.5) << "seed " << seed;
    }
    std::printf("%d of %d objects textured\n", solid, seeds);
    // Binomial(200, 0.8): sd 5.7, so +-23 is 4 sd.
    EXPECT_NEAR(solid, 160, 23);
    EXPECT_EQ(modes, (std::set<int>{static_cast<int>(ColourMode::Uniform),
                                    static_cast<int>(ColourMode::Solid)}));
    EXPECT_EQ(kinds, (std::set<int>{1, 2, 3, 4, 5}));
}

// Every kind varies at the coarse scale (points 0.3 apart) and at the fine one (0.02 apart, a
// pixel or two at 256 px), and stays in [0, 1].
TEST(ProceduralTexture, EveryKindVariesAtCoarseAndFineScales) {
    for (TextureKind kind : kTextured) {
        for (std::uint64_t seed : {10ull, 200ull, 3000ull}) {
            const SolidTexture t = texture_of_kind(kind, seed);
            SplitMix64 rng(seed);
            double fine = 0.0, coarse = 0.0, lo = 1.0, hi = 0.0;
            const int samples = 2000;
            for (int k = 0; k < samples; ++k) {
                const Vector3d x = gcray::scenes::uniform_in_ball(rng);
                const Vector3d dir = gcray::scenes::uniform_direction(rng);
                const Vector3d a = t.albedo(x);
                ASSERT_GE(a.minCoeff(), 0.0);
                ASSERT_LE(a.maxCoeff(), 1.0);
                const double l = luminance(a);
                lo = std::min(lo, l);
                hi = std::max(hi, l);
                fine += std::fabs(luminance(t.albedo(x + 0.02 * dir)) - l);
                coarse += std::fabs(luminance(t.albedo(x + 0.3 * dir)) - l);
            }
            fine /= samples;
            coarse /= samples;
            std::printf(
                "%-6s seed %4d: luminance %.2f..%.2f, mean |dL| at 0.02 %.3f, at 0.3 %.3f\n",
                gcray::scenes::texture_kind_name(kind), static_cast<int>(seed), lo, hi, fine,
                coarse);
            EXPECT_GT(hi - lo, 0.3) << gcray::scenes::texture_kind_name(kind);
            EXPECT_GT(fine, 0.01) << gcray::scenes::texture_kind_name(kind);
            EXPECT_GT(coarse, 0.05) << gcray::scenes::texture_kind_name(kind);
        }
    }
}

// Cells with no noise (neither its weight nor its warp) are constant on each lattice cell of the
// pattern (the hash sees only floor()), and differ between cells.
TEST(ProceduralTexture, CellsAreConstantPerLatticeCell) {
    SolidTexture t = texture_of_kind(TextureKind::Cells, 1);
    t.detail = 0.0;
    t.turbulence = 0.0;
    t.rotation.setIdentity();
    t.offset.setZero();
    t.pattern_frequency = 4.0; // cells of 0.25
    const Vector3d a = t.albedo({0.01, 0.01, 0.01}), b = t.albedo({0.24, 0.2, 0.13});
    EXPECT_EQ(a, b);
    EXPECT_NE(a, t.albedo({0.26, 0.01, 0.01}));
    EXPECT_NE(a, t.albedo({-0.01, 0.01, 0.01})); // negative cells hash too
    EXPECT_EQ(t.albedo({-0.01, 0.01, 0.01}), t.albedo({-0.24, 0.2, 0.2}));
    // Uniform is the first colour.
    EXPECT_EQ(SolidTexture::uniform({0.1, 0.2, 0.3}).albedo({0.5, 0.1, 0.0}),
              Vector3d(0.1, 0.2, 0.3));
}

TEST(ProceduralLighting, RangesSpreadAndDeterminism) {
    double el_min = 90, el_max = 0;
    int quadrant[4] = {};
    for (std::uint64_t seed = 0; seed < 2000; ++seed) {
        const gcray::render::Lighting l = gcray::scenes::sample_lighting(seed);
        ASSERT_NEAR(l.to_light.norm(), 1.0, 1e-12);
        const double elevation = std::asin(l.to_light.z()) * 180.0 / kPi;
        EXPECT_GE(elevation, 10.0 - 1e-9);
        EXPECT_LE(elevation, 80.0 + 1e-9);
        el_min = std::min(el_min, elevation);
        el_max = std::max(el_max, elevation);
        ++quadrant[(l.to_light.x() >= 0 ? 0 : 1) + (l.to_light.y() >= 0 ? 0 : 2)];
        // Every view is lit: a surface facing away still gets the ambient term; the lit side
        // does not saturate.
        EXPECT_GE(l.ambient, 0.4);
        EXPECT_LE(l.ambient, 0.6);
        EXPECT_GE(l.ambient + l.diffuse, 0.95 - 1e-12);
        EXPECT_GE(l.diffuse, 0.35); // the light still shades
        EXPECT_LE(l.ambient + l.diffuse, 1.0 + 1e-12);
        EXPECT_EQ(l.background, Vector3d::Zero());
    }
    EXPECT_LT(el_min, 12.0);
    EXPECT_GT(el_max, 78.0);
    for (int q : quadrant)
        EXPECT_GT(q, 400); // 500 expected in each
    EXPECT_EQ(gcray::scenes::sample_lighting(7).to_light,
              gcray::scenes::sample_lighting(7).to_light);
    EXPECT_NE(gcray::scenes::sample_lighting(7).to_light,
              gcray::scenes::sample_lighting(8).to_light);

    gcray::render::RenderSettings s;
    s.lighting.background = {0.1, 0.2, 0.3};
    const gcray::render::RenderSettings lit = gcray::scenes::with_scene_lighting(s, 7);
    EXPECT_EQ(lit.lighting.to_light, gcray::scenes::sample_lighting(7).to_light);
    EXPECT_EQ(lit.lighting.background, s.lighting.background);
    gcray::scenes::LightingRanges bad;
    bad.ambient_max = 0.97; // above total_min: the diffuse term could go negative
    EXPECT_THROW(gcray::scenes::sample_lighting(1, bad), InvalidArgument);
}
