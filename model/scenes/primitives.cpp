// Exact signed distances of the primitives. Solids of revolution (capsule, cylinder, torus, cone)
// reduce to a 2-D distance in the meridian half-plane (rho = distance from the axis, z): the
// nearest surface point of a point lies in its own meridian plane.
#include "model/scenes/primitives.hpp"

#include "runtime/error.hpp"

#include <algorithm>
#include <cmath>
#include <string>

namespace gcray::scenes {
namespace {

// Distance from 2-D point p to the segment a-b.
double segment_distance(const Eigen::Vector2d& p, const Eigen::Vector2d& a,
                        const Eigen::Vector2d& b) {
    const Eigen::Vector2d ab = b - a;
    const double len2 = ab.squaredNorm();
    const double s = len2 > 0.0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
    return (p - (a + s * ab)).norm();
}

double sdf_box(const Eigen::Vector3d& p, const Eigen::Vector3d& half) {
    const Eigen::Vector3d q = p.cwiseAbs() - half;
    return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0);
}

double sdf_capsule(const Eigen::Vector3d& p, double half_length, double radius) {
    const double z = std::clamp(p.z(), -half_length, half_length);
    return (p - Eigen::Vector3d(0.0, 0.0, z)).norm() - radius;
}

double sdf_cylinder(const Eigen::Vector3d& p, double radius, double half_height) {
    const Eigen::Vector2d d(std::hypot(p.x(), p.y()) - radius, std::abs(p.z()) - half_height);
    return std::min(d.maxCoeff(), 0.0) + d.cwiseMax(0.0).norm();
}

double sdf_torus(const Eigen::Vector3d& p, double major, double minor) {
    return std::hypot(std::hypot(p.x(), p.y()) - major, p.z()) - minor;
}

// The meridian profile of the cone is the triangle (0,-h), (r,-h), (0,h); its surface is the
// base segment and the slanted segment (the axis edge is interior to the solid).
double sdf_cone(const Eigen::Vector3d& p, double radius, double half_height) {
    const Eigen::Vector2d q(std::hypot(p.x(), p.y()), p.z());
    const Eigen::Vector2d base_centre(0.0, -half_height), rim(radius, -half_height),
        apex(0.0, half_height);
    const double unsigned_distance =
        std::min(segment_distance(q, base_centre, rim), segment_distance(q, rim, apex));
    const bool inside = std::abs(q.y()) <= half_height &&
                        q.x() <= radius * (half_height - q.y()) / (2.0 * half_height);
    return inside ? -unsigned_distance : unsigned_distance;
}

int param_count(PrimitiveType type) {
    switch (type) {
    case PrimitiveType::Sphere:
        return 1;
    case PrimitiveType::Box:
        return 3;
    default:
        return 2;
    }
}

} // namespace

const char* primitive_type_name(PrimitiveType type) {
    switch (type) {
    case PrimitiveType::Sphere:
        return "sphere";
    case PrimitiveType::Box:
        return "box";
    case PrimitiveType::Capsule:
        return "capsule";
    case PrimitiveType::Cylinder:
        return "cylinder";
    case PrimitiveType::Torus:
        return "torus";
    case PrimitiveType::Cone:
        return "cone";
    }
    return "unknown";
}

Primitive Primitive::sphere(double radius) {
    return {PrimitiveType::Sphere, {radius, 0, 0, 0}};
}
Primitive Primitive::box(const Eigen::Vector3d& half_extents) {
    return {PrimitiveType::Box, {half_extents.x(), half_extents.y(), half_extents.z(), 0}};
}
Primitive Primitive::capsule(double half_length, double radius) {
    return {PrimitiveType::Capsule, {half_length, radius, 0, 0}};
}
Primitive Primitive::cylinder(double radius, double half_height) {
    return {PrimitiveType::Cylinder, {radius, half_height, 0, 0}};
}
Primitive Primitive::torus(double major_radius, double minor_radius) {
    return {PrimitiveType::Torus, {major_radius, minor_radius, 0, 0}};
}
Primitive Primitive::cone(double base_radius, double half_height) {
    return {PrimitiveType::Cone, {base_radius, half_height, 0, 0}};
}

double Primitive::sdf(const Eigen::Vector3d& p) const {
    const auto& a = params;
    switch (type) {
    case PrimitiveType::Sphere:
        return p.norm() - a[0];
    case PrimitiveType::Box:
        return sdf_box(p, Eigen::Vector3d(a[0], a[1], a[2]));
    case PrimitiveType::Capsule:
        return sdf_capsule(p, a[0], a[1]);
    case PrimitiveType::Cylinder:
        return sdf_cylinder(p, a[0], a[1]);
    case PrimitiveType::Torus:
        return sdf_torus(p, a[0], a[1]);
    case PrimitiveType::Cone:
        return sdf_cone(p, a[0], a[1]);
    }
    throw InvalidArgument("Primitive::sdf: unknown primitive type " +
                          std::to_string(static_cast<int>(type)));
}

double Primitive::bounding_radius() const {
    const auto& a = params;
    switch (type) {
    case PrimitiveType::Sphere:
        return a[0];
    case PrimitiveType::Box:
        return std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    case PrimitiveType::Capsule:
        return a[0] + a[1];
    case PrimitiveType::Cylinder:
    case PrimitiveType::Cone: // the farthest points are the rim (r, -h) and, for the cone, the apex
        return std::hypot(a[0], a[1]);
    case PrimitiveType::Torus:
        return a[0] + a[1];
    }
    throw InvalidArgument("Primitive::bounding_radius: unknown primitive type " +
                          std::to_string(static_cast<int>(type)));
}

Primitive Primitive::scaled(double factor) const {
    Primitive out = *this;
    for (int i = 0; i < param_count(type); ++i)
        out.params[i] *= factor;
    return out;
}

void Primitive::validate() const {
    const int t = static_cast<int>(type);
    if (t < 0 || t >= primitive_type_count)
        throw InvalidArgument("primitive: unknown type " + std::to_string(t));
    for (int i = 0; i < param_count(type); ++i) {
        if (!std::isfinite(params[i]) || params[i] <= 0.0)
            throw InvalidArgument(std::string("primitive ") + primitive_type_name(type) +
                                  ": parameter " + std::to_string(i) + " = " +
                                  std::to_string(params[i]) + " is not a positive number");
    }
    if (type == PrimitiveType::Torus && params[1] >= params[0])
        throw InvalidArgument("primitive torus: minor radius " + std::to_string(params[1]) +
                              " must be below the major radius " + std::to_string(params[0]));
}

} // namespace gcray::scenes
