// The solid primitives of the procedural objects (DESIGN.md section 7) with their exact signed
// distance functions, each in its own frame: centred at the origin, axis of symmetry along +z.
#pragma once

#include <Eigen/Core>

#include <array>

namespace gcray::scenes {

// The numbers are part of the flat layout the renderer kernels read; do not renumber.
enum class PrimitiveType : int {
    Sphere = 0,
    Box = 1,
    Capsule = 2,
    Cylinder = 3,
    Torus = 4,
    Cone = 5
};
constexpr int primitive_type_count = 6;

const char* primitive_type_name(PrimitiveType type);

// params, by type (lengths in the primitive's frame):
//   Sphere   [radius]
//   Box      [half extent x, half extent y, half extent z]
//   Capsule  [half length of the core segment (z from -h to h), radius]
//   Cylinder [radius, half height]                           (capped, z from -h to h)
//   Torus    [major radius, minor radius], ring in the xy plane, minor < major
//   Cone     [base radius, half height]: solid cone, base disc at z = -h, apex at z = +h
struct Primitive {
    PrimitiveType type = PrimitiveType::Sphere;
    std::array<double, 4> params{};

    static Primitive sphere(double radius);
    static Primitive box(const Eigen::Vector3d& half_extents);
    static Primitive capsule(double half_length, double radius);
    static Primitive cylinder(double radius, double half_height);
    static Primitive torus(double major_radius, double minor_radius);
    static Primitive cone(double base_radius, double half_height);

    // Exact Euclidean signed distance (negative inside) at a point of the primitive's frame;
    // exact means |gradient| = 1 almost everywhere, which sphere tracing relies on.
    double sdf(const Eigen::Vector3d& p) const;
    // Radius of a sphere about the frame's origin that contains the solid.
    double bounding_radius() const;
    // The same shape with every length multiplied by `factor`.
    Primitive scaled(double factor) const;
    // Throws InvalidArgument when a parameter is not finite or positive, or a torus is not a
    // ring (minor >= major, where |q| - r stops being the exact distance inside).
    void validate() const;
};

} // namespace gcray::scenes
