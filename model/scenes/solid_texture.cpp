// Host (double) evaluation, drawing and flat layout of solid textures; kernels/render.cl
// solid_albedo is the float twin of SolidTexture::albedo, step for step.
#include "model/scenes/solid_texture.hpp"

#include "runtime/error.hpp"

#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <string>

namespace gcray::scenes {
namespace {

constexpr double kPi = 3.14159265358979323846;
// Hash stream of the pattern cells; the octaves of the noise use seed + 0 .. seed + 7.
constexpr std::uint32_t kPatternStream = 64;
constexpr int kMaxOctaves = 8;
constexpr std::uint32_t kSeedLimit = 1u << 24;

// lowbias32 (Chris Wellons' integer hash prospector): a full-avalanche 32-bit mixer.
std::uint32_t mix32(std::uint32_t h) {
    h ^= h >> 16;
    h *= 0x7feb352du;
    h ^= h >> 15;
    h *= 0x846ca68bu;
    h ^= h >> 16;
    return h;
}

// The random word of lattice cell (ix, iy, iz) in stream `seed`. Signed cells wrap to unsigned
// modulo 2^32 exactly as OpenCL's (uint) conversion does.
std::uint32_t lattice_hash(std::int64_t ix, std::int64_t iy, std::int64_t iz, std::uint32_t seed) {
    std::uint32_t h = mix32(seed ^ 0x9e3779b9u);
    h = mix32(h ^ static_cast<std::uint32_t>(ix));
    h = mix32(h ^ static_cast<std::uint32_t>(iy));
    return mix32(h ^ static_cast<std::uint32_t>(iz));
}

// The top 24 bits as a value in [0, 1): exact in float as well.
double unit(std::uint32_t h) {
    return static_cast<double>(h >> 8) * (1.0 / 16777216.0);
}

// Perlin's improved-noise gradient: the dot product of (dx, dy, dz) with one of 12 cube-edge
// directions (with four repeated to make 16), picked by the low 4 bits.
double gradient_dot(std::uint32_t h, double dx, double dy, double dz) {
    const std::uint32_t b = h & 15u;
    const double u = b < 8 ? dx : dy;
    const double v = b < 4 ? dy : (b == 12 || b == 14 ? dx : dz);
    return ((b & 1u) ? -u : u) + ((b & 2u) ? -v : v);
}

double fade(double t) {
    return t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
}
double lerp(double a, double b, double t) {
    return a + t * (b - a);
}

double gradient_noise(const Eigen::Vector3d& p, std::uint32_t seed) {
    const double fx = std::floor(p.x()), fy = std::floor(p.y()), fz = std::floor(p.z());
    const auto ix = static_cast<std::int64_t>(fx), iy = static_cast<std::int64_t>(fy),
               iz = static_cast<std::int64_t>(fz);
    const double x = p.x() - fx, y = p.y() - fy, z = p.z() - fz;
    auto corner = [&](int i, int j, int k) {
        return gradient_dot(lattice_hash(ix + i, iy + j, iz + k, seed), x - i, y - j, z - k);
    };
    const double wx = fade(x), wy = fade(y), wz = fade(z);
    const double x00 = lerp(corner(0, 0, 0), corner(1, 0, 0), wx);
    const double x10 = lerp(corner(0, 1, 0), corner(1, 1, 0), wx);
    const double x01 = lerp(corner(0, 0, 1), corner(1, 0, 1), wx);
    const double x11 = lerp(corner(0, 1, 1), corner(1, 1, 1), wx);
    return lerp(lerp(x00, x10, wy), lerp(x01, x11, wy), wz);
}

double fbm(Eigen::Vector3d p, const SolidTexture& t) {
    const Eigen::Vector3d shift(0.31, 0.53, 0.71);
    double sum = 0.0, norm = 0.0, amplitude = 1.0;
    for (int k = 0; k < t.octaves; ++k) {
        sum += amplitude * gradient_noise(p, t.seed + static_cast<std::uint32_t>(k));
        norm += amplitude;
        amplitude *= t.gain;
        p = 2.0 * p + shift;
    }
    return sum / norm;
}

// The pattern value in [0, 1] at pattern coordinate q (Marble is handled by the caller: it
// needs the noise).
double pattern(const SolidTexture& t, const Eigen::Vector3d& q) {
    const Eigen::Vector3d cell = q.array().floor();
    const Eigen::Vector3d f = q - cell;
    const std::uint32_t h =
        lattice_hash(static_cast<std::int64_t>(cell.x()), static_cast<std::int64_t>(cell.y()),
                     static_cast<std::int64_t>(cell.z()), t.seed + kPatternStream);
    switch (t.kind) {
    case TextureKind::Cells:
        return unit(h);
    case TextureKind::Dots: {
        // Centre within [feature, 1 - feature] of the cell and radius <= feature: the dot never
        // crosses into a neighbour, so one cell decides.
        const double reach = 0.5 - t.feature;
        double d2 = 0.0;
        for (int k = 0; k < 3; ++k) {
            const double u = static_cast<double>((h >> (10 * k)) & 1023u) / 1023.0;
            const double c = 0.5 + reach * (2.0 * u - 1.0);
            d2 += (f[k] - c) * (f[k] - c);
        }
        const double radius = t.feature * (0.7 + 0.1 * static_cast<double>(h >> 30));
        // Each dot its own shade, so that dots differ from one another.
        return d2 < radius * radius ? 0.55 + 0.45 * unit(mix32(h)) : 0.0;
    }
    case TextureKind::Grid: {
        double d = 1.0;
        for (int k = 0; k < 3; ++k)
            d = std::min(d, std::min(f[k], 1.0 - f[k]));
        return d < t.feature ? 1.0 : 0.0;
    }
    default:
        return 0.0;
    }
}

bool is_colour(const Eigen::Vector3d& c) {
    return c.allFinite() && c.minCoeff() >= 0.0 && c.maxCoeff() <= 1.0;
}

Eigen::Vector3d uniform_vector(SplitMix64& rng, double lo, double hi) {
    return {rng.uniform(lo, hi), rng.uniform(lo, hi), rng.uniform(lo, hi)};
}

} // namespace

const char* texture_kind_name(TextureKind kind) {
    switch (kind) {
    case TextureKind::Uniform:
        return "uniform";
    case TextureKind::Noise:
        return "noise";
    case TextureKind::Marble:
        return "marble";
    case TextureKind::Cells:
        return "cells";
    case TextureKind::Dots:
        return "dots";
    case TextureKind::Grid:
        return "grid";
    }
    return "unknown";
}

SolidTexture SolidTexture::uniform(const Eigen::Vector3d& colour) {
    SolidTexture t;
    t.colours = {colour, colour, colour};
    return t;
}

Eigen::Vector3d SolidTexture::albedo(const Eigen::Vector3d& x) const {
    if (kind == TextureKind::Uniform)
        return colours[0];
    const Eigen::Vector3d u = rotation * x;
    const double n_raw = fbm(noise_frequency * u + offset, *this);
    const double n = 0.5 + 0.5 * contrast * n_raw;
    const Eigen::Vector3d q =
        pattern_frequency * u + offset + Eigen::Vector3d::Constant(turbulence * n_raw);
    double s = n;
    if (kind == TextureKind::Marble)
        s = (1.0 - detail) * (0.5 + 0.5 * std::sin(kPi * q.x())) + detail * n;
    else if (kind != TextureKind::Noise)
        s = (1.0 - detail) * pattern(*this, q) + detail * n;
    s = std::clamp(s, 0.0, 1.0);
    return s < 0.5 ? Eigen::Vector3d(colours[0] + (colours[1] - colours[0]) * (2.0 * s))
                   : Eigen::Vector3d(colours[1] + (colours[2] - colours[1]) * (2.0 * s - 1.0));
}

void SolidTexture::append_flat_floats(std::vector<float>& out) const {
    validate();
    const std::size_t base = out.size();
    out.resize(base + flat_floats, 0.0f);
    float* f = out.data() + base;
    auto put3 = [&](std::size_t at, const Eigen::Vector3d& v) {
        for (int k = 0; k < 3; ++k)
            f[at + static_cast<std::size_t>(k)] = static_cast<float>(v[k]);
    };
    f[0] = static_cast<float>(static_cast<int>(kind));
    f[1] = static_cast<float>(octaves);
    f[2] = static_cast<float>(noise_frequency);
    f[3] = static_cast<float>(pattern_frequency);
    f[4] = static_cast<float>(gain);
    f[5] = static_cast<float>(contrast);
    f[6] = static_cast<float>(turbulence);
    f[7] = static_cast<float>(detail);
    f[8] = static_cast<float>(feature);
    f[9] = static_cast<float>(seed);
    for (std::size_t c = 0; c < 3; ++c)
        put3(12 + 4 * c, colours[c]);
    for (int row = 0; row < 3; ++row)
        put3(24 + 4 * static_cast<std::size_t>(row), rotation.row(row).transpose());
    put3(36, offset);
}

std::vector<float> SolidTexture::to_flat_floats() const {
    std::vector<float> out;
    append_flat_floats(out);
    return out;
}

SolidTexture SolidTexture::from_flat_floats(const float* data, std::size_t count) {
    if (data == nullptr || count != flat_floats)
        throw InvalidArgument("solid texture flat layout: " + std::to_string(count) +
                              " floats, expected " + std::to_string(flat_floats));
    for (std::size_t i = 0; i < count; ++i)
        if (!std::isfinite(data[i]))
            throw InvalidArgument("solid texture flat layout: float " + std::to_string(i) +
                                  " is not finite");
    auto integer = [&](std::size_t i, double limit, const char* what) {
        if (data[i] < 0.0f || data[i] >= limit || data[i] != std::floor(data[i]))
            throw InvalidArgument(std::string("solid texture flat layout: ") + what + " = " +
                                  std::to_string(data[i]) + " is not an integer in [0, " +
                                  std::to_string(limit) + ")");
        return static_cast<std::int64_t>(data[i]);
    };
    auto get3 = [&](std::size_t at) {
        return Eigen::Vector3d(data[at], data[at + 1], data[at + 2]);
    };
    SolidTexture t;
    t.kind = static_cast<TextureKind>(integer(0, texture_kind_count, "kind"));
    t.octaves = static_cast<int>(integer(1, kMaxOctaves + 1, "octaves"));
    t.noise_frequency = data[2];
    t.pattern_frequency = data[3];
    t.gain = data[4];
    t.contrast = data[5];
    t.turbulence = data[6];
    t.detail = data[7];
    t.feature = data[8];
    t.seed = static_cast<std::uint32_t>(integer(9, kSeedLimit, "seed"));
    for (std::size_t c = 0; c < 3; ++c)
        t.colours[c] = get3(12 + 4 * c);
    for (int row = 0; row < 3; ++row)
        t.rotation.row(row) = get3(24 + 4 * static_cast<std::size_t>(row)).transpose();
    t.offset = get3(36);
    t.validate();
    return t;
}

void SolidTexture::validate() const {
    auto fail = [](const std::string& what) { throw InvalidArgument("solid texture: " + what); };
    const int k = static_cast<int>(kind);
    if (k < 0 || k >= texture_kind_count)
        fail("unknown kind " + std::to_string(k));
    if (octaves < 1 || octaves > kMaxOctaves)
        fail("octaves " + std::to_string(octaves) + " outside [1, 8]");
    const double positive[] = {noise_frequency, pattern_frequency, contrast};
    for (double v : positive)
        if (!std::isfinite(v) || v <= 0.0)
            fail("frequencies and contrast must be finite and positive");
    if (!std::isfinite(gain) || gain <= 0.0 || gain > 1.0)
        fail("gain must be in (0, 1]");
    if (!std::isfinite(turbulence))
        fail("turbulence must be finite");
    if (!std::isfinite(detail) || detail < 0.0 || detail > 1.0)
        fail("detail must be in [0, 1]");
    if (!std::isfinite(feature) || feature <= 0.0 || feature >= 0.5)
        fail("feature must be in (0, 0.5)");
    if (seed >= kSeedLimit)
        fail("seed must be below 2^24 (it travels as a float)");
    for (const Eigen::Vector3d& c : colours)
        if (!is_colour(c))
            fail("a colour is outside [0, 1]");
    // Loose enough for rotations read back from floats.
    if (!rotation.allFinite() ||
        (rotation.transpose() * rotation - Eigen::Matrix3d::Identity()).norm() > 1e-5 ||
        rotation.determinant() <= 0.0)
        fail("rotation is not a rotation matrix");
    if (!offset.allFinite())
        fail("offset is not finite");
}

SolidTexture random_solid_texture(SplitMix64& rng) {
    SolidTexture t;
    const double u = rng.uniform();
    // Dots and grids are the most regular, so the rarest: repeated features match ambiguously.
    t.kind = u < 0.35  ? TextureKind::Noise
             : u < 0.6 ? TextureKind::Marble
             : u < 0.8 ? TextureKind::Cells
             : u < 0.9 ? TextureKind::Dots
                       : TextureKind::Grid;
    // Coarsest noise cells of 1/8 to 1/4 of the object's radius (thin meshes show little more
    // than that of their surface); the finest octave stays at or above ~1/32 of a unit (about
    // three pixels at 256 px): finer detail is sampled once per pixel, so it aliases differently
    // in every view and only blurs the features SIFT matches.
    t.noise_frequency = rng.uniform(4.0, 8.0);
    t.octaves = 4 + static_cast<int>(rng.below(2));
    while (t.octaves > 3 && t.noise_frequency * std::ldexp(1.0, t.octaves - 1) > 32.0)
        --t.octaves;
    // Gain near 0.7 keeps the finer octaves strong (SIFT finds its blobs at 4-30 px). The fbm's
    // standard deviation is only ~0.1, so a contrast of 3-4.5 spreads it over the whole palette,
    // clipping only its peaks: more clipping leaves flat patches, in which SIFT finds nothing.
    t.gain = rng.uniform(0.6, 0.75);
    t.contrast = rng.uniform(3.0, 4.5);
    t.pattern_frequency = t.noise_frequency;
    t.detail = 0.0;
    switch (t.kind) {
    case TextureKind::Marble:
        t.pattern_frequency = rng.uniform(1.5, 4.0); // vein period 2 / f: 0.5 to 1.3 units
        t.turbulence = rng.uniform(1.5, 3.0);
        t.detail = rng.uniform(0.2, 0.35);
        break;
    // The noise warps the lattices too (turbulence in pattern cells), so that cells, dots and
    // lines are irregular: a regular pattern repeats, and repeated features match ambiguously.
    case TextureKind::Cells:
        t.pattern_frequency = rng.uniform(5.0, 12.0);
        t.turbulence = rng.uniform(0.5, 1.2);
        t.detail = rng.uniform(0.3, 0.45);
        break;
    case TextureKind::Dots:
        t.pattern_frequency = rng.uniform(5.0, 10.0);
        t.feature = rng.uniform(0.3, 0.45); // dots cover ~10-35% of a surface
        t.turbulence = rng.uniform(0.4, 0.9);
        t.detail = rng.uniform(0.45, 0.6);
        break;
    case TextureKind::Grid:
        t.pattern_frequency = rng.uniform(3.0, 7.0);
        t.feature = rng.uniform(0.05, 0.1);
        t.turbulence = rng.uniform(0.6, 1.2);
        t.detail = rng.uniform(0.45, 0.6);
        break;
    default:
        break;
    }
    t.seed = static_cast<std::uint32_t>(rng.next() >> 40);
    // Dark, middle and bright: SIFT sees luminance, so the ends differ in every channel.
    t.colours = {uniform_vector(rng, 0.02, 0.2), uniform_vector(rng, 0.2, 0.8),
                 uniform_vector(rng, 0.7, 1.0)};
    t.rotation = uniform_rotation(rng);
    t.offset = uniform_vector(rng, 0.0, 4.0);
    return t;
}

SolidTexture sample_solid_texture(std::uint64_t seed) {
    SplitMix64 rng(derive_seed(seed, 0x74657874ull)); // "text"
    return random_solid_texture(rng);
}

} // namespace gcray::scenes
