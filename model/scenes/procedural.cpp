// Drawing, evaluating and flattening procedural objects.
#include "model/scenes/procedural.hpp"

#include "model/scenes/object_bounds.hpp"
#include "model/scenes/random.hpp"
#include "runtime/error.hpp"

#include <Eigen/LU>
#include <cmath>
#include <string>

namespace gcray::scenes {
namespace {

Eigen::Vector3d random_colour(SplitMix64& rng) {
    return {rng.uniform(0.1, 0.95), rng.uniform(0.1, 0.95), rng.uniform(0.1, 0.95)};
}

// Sizes before normalisation, in units of a ~1-radius object; subtracted parts are smaller so
// they cut into the object rather than swallow it.
Primitive random_primitive(SplitMix64& rng, double size) {
    const auto type = static_cast<PrimitiveType>(rng.below(primitive_type_count));
    auto u = [&](double lo, double hi) { return size * rng.uniform(lo, hi); };
    switch (type) {
    case PrimitiveType::Sphere:
        return Primitive::sphere(u(0.25, 0.6));
    case PrimitiveType::Box:
        return Primitive::box({u(0.15, 0.5), u(0.15, 0.5), u(0.15, 0.5)});
    case PrimitiveType::Capsule:
        return Primitive::capsule(u(0.1, 0.5), u(0.1, 0.3));
    case PrimitiveType::Cylinder:
        return Primitive::cylinder(u(0.1, 0.4), u(0.1, 0.5));
    case PrimitiveType::Torus: {
        const double major = u(0.25, 0.5);
        return Primitive::torus(major, major * rng.uniform(0.15, 0.6));
    }
    case PrimitiveType::Cone:
        return Primitive::cone(u(0.15, 0.5), u(0.2, 0.5));
    }
    return Primitive::sphere(size * 0.5);
}

ProceduralObject draw_object(SplitMix64& rng) {
    ProceduralObject object;
    const auto count = static_cast<int>(2 + rng.below(5)); // 2..6 parts
    for (int i = 0; i < count; ++i) {
        Part part;
        part.op = (i > 0 && rng.chance(0.3)) ? CsgOp::Subtract : CsgOp::Union;
        part.primitive = random_primitive(rng, part.op == CsgOp::Subtract ? 0.6 : 1.0);
        part.rotation = uniform_rotation(rng);
        part.centre = (i == 0 ? 0.15 : 0.5) * uniform_in_ball(rng);
        part.colour = random_colour(rng);
        object.parts.push_back(part);
    }
    return object;
}

// Colours are drawn after normalisation so the texture frequencies are in the final units.
void draw_colours(SplitMix64& rng, ProceduralObject& object) {
    const bool solid = rng.uniform() >= 0.2;
    object.colour_mode = solid ? ColourMode::Solid : ColourMode::Uniform;
    object.colour_a = random_colour(rng);
    object.colour_b = random_colour(rng);
    object.texture_frequency = rng.uniform(2.0, 6.0);
    object.stripe_direction = uniform_direction(rng);
    if (solid)
        object.texture = random_solid_texture(rng);
}

bool is_rotation(const Eigen::Matrix3d& r, double tolerance) {
    return r.allFinite() && (r.transpose() * r - Eigen::Matrix3d::Identity()).norm() <= tolerance &&
           r.determinant() > 0.0;
}

bool is_colour(const Eigen::Vector3d& c) {
    return c.allFinite() && c.minCoeff() >= 0.0 && c.maxCoeff() <= 1.0;
}

// A layout value that must be a small non-negative integer below `limit`.
int read_code(float value, int limit, const std::string& what) {
    if (!std::isfinite(value) || value < 0.0f || value >= static_cast<float>(limit) ||
        value != std::floor(value))
        throw InvalidArgument("procedural object flat layout: " + what + " = " +
                              std::to_string(value) + " is not an integer in [0, " +
                              std::to_string(limit) + ")");
    return static_cast<int>(value);
}

} // namespace

ProceduralObject ProceduralObject::generate(std::uint64_t seed) {
    // Rarely the subtractions remove almost everything; then the next attempt of the same seed.
    for (std::uint64_t attempt = 0;; ++attempt) {
        SplitMix64 rng(derive_seed(seed, attempt));
        ProceduralObject object = draw_object(rng);
        const SurfaceBounds bounds = bound_surface(object);
        double union_radius = 0.0;
        for (const Part& part : object.parts) {
            if (part.op == CsgOp::Union)
                union_radius =
                    std::max(union_radius, part.centre.norm() + part.primitive.bounding_radius());
        }
        if (bounds.cells == 0 || bounds.radius < 0.25 * union_radius)
            continue;
        // As normalized_to_unit_sphere(), reusing the bounds just computed.
        const double scale = (1.0 - 1e-9) / bounds.radius;
        object = scaled_and_moved(object, scale, -scale * bounds.centre);
        draw_colours(rng, object);
        return object;
    }
}

ProceduralObject::Evaluation ProceduralObject::evaluate_with_part(const Eigen::Vector3d& x) const {
    if (parts.empty())
        throw InvalidArgument("ProceduralObject::evaluate: the object has no parts");
    Evaluation e{parts[0].sdf(x), 0};
    for (std::size_t i = 1; i < parts.size(); ++i) {
        const double d = parts[i].sdf(x);
        if (parts[i].op == CsgOp::Union ? d < e.distance : -d > e.distance)
            e = {parts[i].op == CsgOp::Union ? d : -d, static_cast<int>(i)};
    }
    return e;
}

Eigen::Vector3d ProceduralObject::gradient(const Eigen::Vector3d& x, double h) const {
    Eigen::Vector3d g;
    for (int k = 0; k < 3; ++k) {
        Eigen::Vector3d a = x, b = x;
        a[k] += h;
        b[k] -= h;
        g[k] = (evaluate(a) - evaluate(b)) / (2.0 * h);
    }
    return g;
}

Eigen::Vector3d ProceduralObject::normal(const Eigen::Vector3d& x) const {
    const Eigen::Vector3d g = gradient(x);
    const double n = g.norm();
    return n > 1e-12 ? Eigen::Vector3d(g / n) : Eigen::Vector3d::Zero();
}

Eigen::Vector3d ProceduralObject::albedo(const Eigen::Vector3d& x) const {
    switch (colour_mode) {
    case ColourMode::Uniform:
        return colour_a;
    case ColourMode::PerPart:
        return parts[static_cast<std::size_t>(evaluate_with_part(x).part)].colour;
    case ColourMode::Checker: {
        const Eigen::Vector3d cell = (texture_frequency * x).array().floor();
        const auto parity = static_cast<long long>(cell.sum()) & 1;
        return parity ? colour_b : colour_a;
    }
    case ColourMode::Stripes: {
        const auto band =
            static_cast<long long>(std::floor(texture_frequency * stripe_direction.dot(x)));
        return (band & 1) ? colour_b : colour_a;
    }
    case ColourMode::Solid:
        return texture.albedo(x);
    }
    return colour_a;
}

std::vector<float> ProceduralObject::to_flat_floats() const {
    validate();
    std::vector<float> flat(flat_header_floats + flat_part_floats * parts.size(), 0.0f);
    flat.reserve(flat_object_floats(parts.size()));
    auto put3 = [&](std::size_t at, const Eigen::Vector3d& v) {
        for (int k = 0; k < 3; ++k)
            flat[at + k] = static_cast<float>(v[k]);
    };
    flat[0] = static_cast<float>(parts.size());
    flat[1] = static_cast<float>(static_cast<int>(colour_mode));
    flat[2] = static_cast<float>(texture_frequency);
    put3(4, colour_a);
    put3(8, colour_b);
    put3(12, stripe_direction);
    for (std::size_t i = 0; i < parts.size(); ++i) {
        const Part& p = parts[i];
        const std::size_t base = flat_header_floats + flat_part_floats * i;
        flat[base + 0] = static_cast<float>(static_cast<int>(p.primitive.type));
        flat[base + 1] = static_cast<float>(static_cast<int>(p.op));
        for (int k = 0; k < 4; ++k)
            flat[base + 4 + k] = static_cast<float>(p.primitive.params[k]);
        put3(base + 8, p.centre);
        for (int row = 0; row < 3; ++row) // rows of rotation^T = columns of rotation
            put3(base + 12 + 4 * row, p.rotation.col(row));
        put3(base + 24, p.colour);
    }
    texture.append_flat_floats(flat);
    return flat;
}

ProceduralObject ProceduralObject::from_flat_floats(const float* data, std::size_t count) {
    if (data == nullptr || count < flat_header_floats)
        throw InvalidArgument("procedural object flat layout: " + std::to_string(count) +
                              " floats, fewer than the " + std::to_string(flat_header_floats) +
                              "-float header");
    for (std::size_t i = 0; i < count; ++i) {
        if (!std::isfinite(data[i]))
            throw InvalidArgument("procedural object flat layout: float " + std::to_string(i) +
                                  " is not finite");
    }
    const int part_count = read_code(data[0], 1 << 20, "part count");
    const std::size_t parts_end =
        flat_header_floats + flat_part_floats * static_cast<std::size_t>(part_count);
    const bool has_texture = count == parts_end + SolidTexture::flat_floats;
    if (count != parts_end && !has_texture)
        throw InvalidArgument("procedural object flat layout: " + std::to_string(count) +
                              " floats do not match " + std::to_string(part_count) +
                              " parts (expected " + std::to_string(parts_end) + " + " +
                              std::to_string(SolidTexture::flat_floats) + " texture floats)");
    auto get3 = [&](std::size_t at) {
        return Eigen::Vector3d(data[at], data[at + 1], data[at + 2]);
    };
    ProceduralObject object;
    object.colour_mode =
        static_cast<ColourMode>(read_code(data[1], colour_mode_count, "colour mode"));
    if (has_texture) {
        try {
            object.texture =
                SolidTexture::from_flat_floats(data + parts_end, SolidTexture::flat_floats);
        } catch (const InvalidArgument& e) {
            throw InvalidArgument(std::string("procedural object flat layout: ") + e.what());
        }
    } else if (object.colour_mode == ColourMode::Solid) {
        throw InvalidArgument("procedural object flat layout: Solid colour mode without the " +
                              std::to_string(SolidTexture::flat_floats) + "-float texture block");
    }
    object.texture_frequency = data[2];
    object.colour_a = get3(4);
    object.colour_b = get3(8);
    object.stripe_direction = get3(12);
    for (int i = 0; i < part_count; ++i) {
        const std::size_t base =
            flat_header_floats + flat_part_floats * static_cast<std::size_t>(i);
        const std::string which = "part " + std::to_string(i);
        Part p;
        p.primitive.type = static_cast<PrimitiveType>(
            read_code(data[base], primitive_type_count, which + " primitive type"));
        p.op = static_cast<CsgOp>(read_code(data[base + 1], 2, which + " CSG op"));
        for (int k = 0; k < 4; ++k)
            p.primitive.params[k] = data[base + 4 + k];
        p.centre = get3(base + 8);
        for (int row = 0; row < 3; ++row)
            p.rotation.col(row) = get3(base + 12 + 4 * row);
        p.colour = get3(base + 24);
        object.parts.push_back(p);
    }
    object.validate();
    return object;
}

void ProceduralObject::validate() const {
    const double rotation_tolerance = 1e-5;
    if (parts.empty())
        throw InvalidArgument("procedural object: no parts");
    if (parts[0].op != CsgOp::Union)
        throw InvalidArgument("procedural object: part 0 must be a union (it starts the solid)");
    for (std::size_t i = 0; i < parts.size(); ++i) {
        const Part& p = parts[i];
        const std::string which = "procedural object part " + std::to_string(i) + ": ";
        try {
            p.primitive.validate();
        } catch (const InvalidArgument& e) {
            throw InvalidArgument(which + e.what());
        }
        if (p.op != CsgOp::Union && p.op != CsgOp::Subtract)
            throw InvalidArgument(which + "unknown CSG op");
        if (!is_rotation(p.rotation, rotation_tolerance))
            throw InvalidArgument(which + "rotation is not a rotation matrix");
        if (!p.centre.allFinite())
            throw InvalidArgument(which + "centre is not finite");
        if (!is_colour(p.colour))
            throw InvalidArgument(which + "colour is outside [0, 1]");
    }
    const int mode = static_cast<int>(colour_mode);
    if (mode < 0 || mode >= colour_mode_count)
        throw InvalidArgument("procedural object: unknown colour mode " + std::to_string(mode));
    try {
        texture.validate();
    } catch (const InvalidArgument& e) {
        throw InvalidArgument(std::string("procedural object: ") + e.what());
    }
    if (!is_colour(colour_a) || !is_colour(colour_b))
        throw InvalidArgument("procedural object: colour_a or colour_b is outside [0, 1]");
    if (!std::isfinite(texture_frequency) || texture_frequency <= 0.0)
        throw InvalidArgument("procedural object: texture frequency must be positive");
    if (!stripe_direction.allFinite() ||
        std::abs(stripe_direction.norm() - 1.0) > rotation_tolerance)
        throw InvalidArgument("procedural object: stripe direction is not a unit vector");
}

} // namespace gcray::scenes
