// Procedural objects and camera rigs: exact primitive distances against known values, CSG,
// determinism from the seed, the unit-sphere normalisation, the Lipschitz bound sphere tracing
// needs, colours, the flat layout for the kernels, and the camera ranges of DESIGN.md section 7.
#include "model/scenes/camera_sampling.hpp"
#include "model/scenes/object_bounds.hpp"
#include "model/scenes/procedural.hpp"
#include "model/scenes/random.hpp"
#include "runtime/error.hpp"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>

using Eigen::Vector3d;
using gcray::InvalidArgument;
using gcray::scenes::CsgOp;
using gcray::scenes::Part;
using gcray::scenes::Primitive;
using gcray::scenes::PrimitiveType;
using gcray::scenes::ProceduralObject;
using gcray::scenes::SplitMix64;
using gcray::scenes::uniform_direction;

namespace {

constexpr double pi = 3.14159265358979323846;

Vector3d uniform_box(SplitMix64& rng, double half) {
    return {rng.uniform(-half, half), rng.uniform(-half, half), rng.uniform(-half, half)};
}

ProceduralObject single(const Primitive& primitive) {
    ProceduralObject o;
    Part p;
    p.primitive = primitive;
    o.parts.push_back(p);
    return o;
}

// Sphere tracing from `origin` along unit `dir`; returns false on a miss. The step d(x) is safe
// because d is Lipschitz 1.
bool trace(const ProceduralObject& o, const Vector3d& origin, const Vector3d& dir, Vector3d& hit) {
    double t = 0.0;
    for (int step = 0; step < 2000 && t < 6.0; ++step) {
        const Vector3d x = origin + t * dir;
        const double d = o.evaluate(x);
        if (d < 1e-10) {
            hit = x;
            return true;
        }
        t += d;
    }
    return false;
}

std::vector<Primitive> one_of_each() {
    return {Primitive::sphere(0.7),       Primitive::box({0.3, 0.6, 0.9}),
            Primitive::capsule(0.6, 0.3), Primitive::cylinder(0.5, 0.8),
            Primitive::torus(0.8, 0.25),  Primitive::cone(0.6, 0.7)};
}

} // namespace

TEST(PrimitiveSdf, KnownValues) {
    const double tol = 1e-12;
    const Primitive sphere = Primitive::sphere(2.0);
    EXPECT_NEAR(sphere.sdf({3, 0, 0}), 1.0, tol);
    EXPECT_NEAR(sphere.sdf({0, 0, 0}), -2.0, tol);

    const Primitive box = Primitive::box({1, 2, 3});
    EXPECT_NEAR(box.sdf({2, 0, 0}), 1.0, tol);            // off a face
    EXPECT_NEAR(box.sdf({2, 3, 0}), std::sqrt(2.0), tol); // off an edge
    EXPECT_NEAR(box.sdf({2, 3, 4}), std::sqrt(3.0), tol); // off a corner
    EXPECT_NEAR(box.sdf({0, 0, 0}), -1.0, tol);           // nearest face is x = 1
    EXPECT_NEAR(box.sdf({0.5, 0, 2.5}), -0.5, tol);

    const Primitive capsule = Primitive::capsule(1.0, 0.5); // segment z in [-1, 1]
    EXPECT_NEAR(capsule.sdf({0, 0, 3}), 1.5, tol);
    EXPECT_NEAR(capsule.sdf({1, 0, 0.3}), 0.5, tol);
    EXPECT_NEAR(capsule.sdf({0, 0, 0}), -0.5, tol);
    EXPECT_NEAR(capsule.sdf({3, 0, 4}), std::hypot(3.0, 3.0) - 0.5, tol);

    const Primitive cylinder = Primitive::cylinder(1.0, 2.0); // radius 1, z in [-2, 2]
    EXPECT_NEAR(cylinder.sdf({3, 0, 0}), 2.0, tol);
    EXPECT_NEAR(cylinder.sdf({0, 0, 5}), 3.0, tol);
    EXPECT_NEAR(cylinder.sdf({0, 2, 3}), std::sqrt(2.0), tol); // off the rim
    EXPECT_NEAR(cylinder.sdf({0, 0, 0}), -1.0, tol);
    EXPECT_NEAR(cylinder.sdf({0, 0, 1.5}), -0.5, tol);

    const Primitive torus = Primitive::torus(2.0, 0.5); // ring of radius 2 in the xy plane
    EXPECT_NEAR(torus.sdf({0, 0, 0}), 1.5, tol);
    EXPECT_NEAR(torus.sdf({3, 0, 0}), 0.5, tol);
    EXPECT_NEAR(torus.sdf({0, 2, 1}), 0.5, tol);
    EXPECT_NEAR(torus.sdf({2, 0, 0}), -0.5, tol);
    EXPECT_NEAR(torus.sdf({0, 0, 5}), std::hypot(2.0, 5.0) - 0.5, tol);

    // Cone: base radius 1 at z = -1, apex at z = 1; the slant line through (1, -1), (0, 1) in
    // the (rho, z) plane has unit normal (2, 1) / sqrt 5.
    const Primitive cone = Primitive::cone(1.0, 1.0);
    EXPECT_NEAR(cone.sdf({0, 0, 3}), 2.0, tol);  // above the apex
    EXPECT_NEAR(cone.sdf({0, 0, -2}), 1.0, tol); // below the base
    EXPECT_NEAR(cone.sdf({0, 0, 0}), -1.0 / std::sqrt(5.0), tol);
    EXPECT_NEAR(cone.sdf({2, 0, 0}), 3.0 / std::sqrt(5.0), tol);
    EXPECT_NEAR(cone.sdf({0, 0, -0.9}), -0.1, tol);         // nearest is the base
    EXPECT_NEAR(cone.sdf({2, 0, -2}), std::sqrt(2.0), tol); // off the rim
    EXPECT_NEAR(cone.sdf({0, 1, 2}), std::sqrt(2.0), tol);  // beside the apex, off its tip
}

// An exact SDF has |gradient| = 1 almost everywhere, and stepping back by d along the gradient
// lands on the surface; a mere bound would fail both.
TEST(PrimitiveSdf, GradientHasUnitNormAndProjectsOntoSurface) {
    SplitMix64 rng(11);
    for (const Primitive& primitive : one_of_each()) {
        const ProceduralObject o = single(primitive);
        int unit = 0, tested = 0;
        for (int k = 0; k < 2000; ++k) {
            const Vector3d x = uniform_box(rng, 1.6);
            const Vector3d g = o.gradient(x);
            ++tested;
            if (std::abs(g.norm() - 1.0) > 1e-6)
                continue; // on or next to a medial axis (a set of measure zero)
            ++unit;
            const Vector3d y = x - o.evaluate(x) * g;
            EXPECT_NEAR(o.evaluate(y), 0.0, 1e-6) << primitive_type_name(primitive.type);
        }
        EXPECT_GT(unit, 0.97 * tested) << primitive_type_name(primitive.type);
    }
}

TEST(PrimitiveSdf, PosedPartIsTheRigidMotionOfThePrimitive) {
    SplitMix64 rng(3);
    Part part;
    part.primitive = Primitive::torus(0.8, 0.2);
    part.rotation = Eigen::AngleAxisd(0.7, Vector3d(1, 2, 3).normalized()).toRotationMatrix();
    part.centre = {0.3, -0.2, 0.5};
    for (int k = 0; k < 100; ++k) {
        const Vector3d local = uniform_box(rng, 1.5);
        const Vector3d world = part.rotation * local + part.centre;
        EXPECT_NEAR(part.sdf(world), part.primitive.sdf(local), 1e-12);
    }
}

TEST(PrimitiveSdf, RejectsBadParameters) {
    EXPECT_THROW(Primitive::sphere(-1.0).validate(), InvalidArgument);
    EXPECT_THROW(Primitive::box({1.0, 0.0, 1.0}).validate(), InvalidArgument);
    EXPECT_THROW(Primitive::cylinder(NAN, 1.0).validate(), InvalidArgument);
    EXPECT_THROW(Primitive::torus(0.5, 0.5).validate(), InvalidArgument); // not a ring
    EXPECT_NO_THROW(Primitive::cone(0.5, 0.5).validate());
}

TEST(Csg, UnionAndSubtractionKnownValues) {
    ProceduralObject o = single(Primitive::sphere(1.0));
    Part bite;
    bite.primitive = Primitive::sphere(0.5);
    bite.centre = {1.0, 0.0, 0.0};
    bite.op = CsgOp::Subtract;
    o.parts.push_back(bite);
    EXPECT_NEAR(o.evaluate({0.75, 0, 0}), 0.25, 1e-12); // inside the bite: outside the solid
    EXPECT_NEAR(o.evaluate({0, 0, 0}), -0.5, 1e-12);    // the bite's boundary is nearer
    EXPECT_NEAR(o.evaluate({-2, 0, 0}), 1.0, 1e-12);
    EXPECT_EQ(o.evaluate_with_part({0.75, 0, 0}).part, 1);

    Part arm;
    arm.primitive = Primitive::box({0.5, 0.5, 0.5});
    arm.centre = {0.0, 0.0, 2.0};
    o.parts.push_back(arm);
    EXPECT_NEAR(o.evaluate({0, 0, 3}), 0.5, 1e-12);
    EXPECT_NEAR(o.evaluate({0, 0, -3}), 2.0, 1e-12);
    EXPECT_EQ(o.evaluate_with_part({0, 0, 3}).part, 2);
}

TEST(ProceduralObject, SameSeedGivesTheSameObject) {
    for (std::uint64_t seed : {0ull, 1ull, 12345ull, 0xFFFFFFFFFFFFull}) {
        const ProceduralObject a = ProceduralObject::generate(seed);
        const ProceduralObject b = ProceduralObject::generate(seed);
        EXPECT_EQ(a.to_flat_floats(), b.to_flat_floats()); // bit for bit
        SplitMix64 rng(seed);
        for (int k = 0; k < 50; ++k) {
            const Vector3d x = uniform_box(rng, 1.2);
            EXPECT_EQ(a.evaluate(x), b.evaluate(x));
        }
    }
    EXPECT_NE(ProceduralObject::generate(1).to_flat_floats(),
              ProceduralObject::generate(2).to_flat_floats());
}

// Pins the draw itself: a change of the generator (or a platform whose arithmetic differs)
// shows up here. The header and part 0 of seed 7, as recorded from this implementation; float
// tolerance, so an FMA-contracting compiler still passes.
TEST(ProceduralObject, GoldenObjectOfSeedSeven) {
    const std::vector<float> flat = ProceduralObject::generate(7).to_flat_floats();
    ASSERT_EQ(flat.size(), 16u + 28u * 5u + 40u);
    const std::vector<float> golden = {
        5, 0, 4.9301486f, 0, 0.632224739f, 0.607480347f, 0.388293356f, 0, 0.305325806f, 0.68670398f,
        0.654628158f, 0, -0.358235598f, -0.863487244f, -0.35504505f, 0,
        // part 0: a box
        1, 0, 0, 0, 0.327911437f, 0.387255967f, 0.332036644f, 0, 0.0632653832f, 0.155766279f,
        -0.24641034f, 0, 0.564280093f, 0.502187729f, -0.655282736f, 0, -0.732931316f, 0.670054674f,
        -0.117636755f, 0, 0.379999548f, 0.546657324f, 0.7461676f, 0, 0.135184631f, 0.486353755f,
        0.406117737f, 0};
    for (std::size_t i = 0; i < golden.size(); ++i)
        EXPECT_NEAR(flat[i], golden[i], 1e-5) << "float " << i;
}

TEST(ProceduralObject, DrawsTwoToSixPartsOfEveryKind) {
    std::set<int> counts, types, ops, modes;
    for (std::uint64_t seed = 0; seed < 60; ++seed) {
        const ProceduralObject o = ProceduralObject::generate(seed);
        counts.insert(static_cast<int>(o.parts.size()));
        modes.insert(static_cast<int>(o.colour_mode));
        EXPECT_EQ(o.parts[0].op, CsgOp::Union);
        for (const Part& p : o.parts) {
            types.insert(static_cast<int>(p.primitive.type));
            ops.insert(static_cast<int>(p.op));
        }
    }
    EXPECT_EQ(counts, (std::set<int>{2, 3, 4, 5, 6}));
    EXPECT_EQ(types, (std::set<int>{0, 1, 2, 3, 4, 5}));
    EXPECT_EQ(ops, (std::set<int>{0, 1}));
    EXPECT_EQ(modes, (std::set<int>{0, 4})); // Uniform and Solid only (test_solid_texture.cpp)
}

// The solid lies in the unit sphere: d > 0 everywhere outside it, and every surface point found
// by sphere tracing has |x| <= 1. The bound is also tight (within the octree's cell) and centred.
TEST(ProceduralObject, FitsTheUnitSphere) {
    for (std::uint64_t seed = 100; seed < 120; ++seed) {
        const ProceduralObject o = ProceduralObject::generate(seed);
        SplitMix64 rng(seed);
        for (int k = 0; k < 2000; ++k) {
            const Vector3d x = rng.uniform(1.0, 2.0) * uniform_direction(rng);
            ASSERT_GT(o.evaluate(x), -1e-12) << "seed " << seed << " at |x| = " << x.norm();
        }
        double max_radius = 0.0;
        int hits = 0;
        for (int k = 0; k < 1000; ++k) {
            const Vector3d origin = 2.0 * uniform_direction(rng);
            const Vector3d target = 0.8 * rng.uniform() * uniform_direction(rng);
            Vector3d hit;
            if (!trace(o, origin, (target - origin).normalized(), hit))
                continue;
            ++hits;
            max_radius = std::max(max_radius, hit.norm());
        }
        EXPECT_GT(hits, 100) << "seed " << seed;
        EXPECT_LE(max_radius, 1.0 + 1e-9) << "seed " << seed;
        // Sparse traced hits miss thin extremities, so this only guards against a grossly loose
        // bound; NormalisationOfKnownShapes checks the tightness.
        EXPECT_GT(max_radius, 0.8) << "seed " << seed;
        const auto bounds = gcray::scenes::bound_surface(o);
        EXPECT_LT(bounds.centre.norm(), 2.0 * bounds.cell_size) << "seed " << seed;
        EXPECT_NEAR(bounds.radius, 1.0, 2.0 * std::sqrt(3.0) * bounds.cell_size) << "seed " << seed;
    }
}

// Known shapes come out at the known centre and scale, within the octree's slack: the bound
// exceeds the true radius by at most one cell diagonal, sqrt(3) * cell_size.
TEST(ProceduralObject, NormalisationOfKnownShapes) {
    using gcray::scenes::bound_surface;
    using gcray::scenes::normalized_to_unit_sphere;
    {
        ProceduralObject o = single(Primitive::sphere(0.4));
        o.parts[0].centre = {0.3, -0.1, 0.2};
        const double slack = std::sqrt(3.0) * bound_surface(o).cell_size / 0.4; // relative
        const ProceduralObject n = normalized_to_unit_sphere(o);
        EXPECT_LT(n.parts[0].centre.norm(), slack);
        EXPECT_LE(n.parts[0].primitive.params[0], 1.0);
        EXPECT_GT(n.parts[0].primitive.params[0], 1.0 - 2.0 * slack);
    }
    {
        // A rotated box: its farthest points are the corners, at |half extents| from its centre.
        ProceduralObject o = single(Primitive::box({0.2, 0.3, 0.5}));
        o.parts[0].rotation = Eigen::AngleAxisd(0.4, Vector3d(1, -1, 2).normalized()).matrix();
        o.parts[0].centre = {-0.2, 0.1, 0.0};
        const double radius = Vector3d(0.2, 0.3, 0.5).norm();
        const double slack = std::sqrt(3.0) * bound_surface(o).cell_size / radius;
        const ProceduralObject n = normalized_to_unit_sphere(o);
        EXPECT_LT(n.parts[0].centre.norm(), slack);
        const double scale = n.parts[0].primitive.params[0] / 0.2;
        EXPECT_LE(scale * radius, 1.0);
        EXPECT_GT(scale * radius, 1.0 - 2.0 * slack);
    }
    {
        // A unit sphere minus the half-space x > 0 (a big box): a hemisphere whose bounding box
        // is [-1, 0] x [-1, 1]^2, centre (-0.5, 0, 0); its farthest points from that centre
        // are the rim, at sqrt(1.25). Bounds from the primitives alone would say 1 about 0.
        ProceduralObject o = single(Primitive::sphere(1.0));
        Part cut;
        cut.primitive = Primitive::box({2.0, 2.0, 2.0});
        cut.centre = {2.0, 0.0, 0.0};
        cut.op = CsgOp::Subtract;
        o.parts.push_back(cut);
        const auto b = bound_surface(o);
        const double cell = std::sqrt(3.0) * b.cell_size;
        EXPECT_LT((b.centre - Vector3d(-0.5, 0, 0)).norm(), cell);
        EXPECT_GE(b.radius, std::sqrt(1.25));
        EXPECT_LT(b.radius, std::sqrt(1.25) + 2.0 * cell);
        const ProceduralObject n = normalized_to_unit_sphere(o);
        EXPECT_NEAR(n.parts[0].primitive.params[0], 1.0 / b.radius, 1e-9);
    }
    {
        // Everything subtracted: no surface, a clear error.
        ProceduralObject o = single(Primitive::sphere(0.5));
        Part cut;
        cut.primitive = Primitive::sphere(1.0);
        cut.op = CsgOp::Subtract;
        o.parts.push_back(cut);
        EXPECT_EQ(bound_surface(o).cells, 0u);
        EXPECT_THROW(normalized_to_unit_sphere(o), InvalidArgument);
    }
}

// |d(x) - d(y)| <= |x - y| (what sphere tracing needs) and |gradient| = 1 away from seams.
TEST(ProceduralObject, IsLipschitzOneWithUnitGradientAwayFromSeams) {
    for (std::uint64_t seed = 200; seed < 220; ++seed) {
        const ProceduralObject o = ProceduralObject::generate(seed);
        SplitMix64 rng(seed);
        for (int k = 0; k < 2000; ++k) {
            const Vector3d x = uniform_box(rng, 1.3);
            const Vector3d y = x + rng.uniform(0.0, 0.5) * uniform_direction(rng);
            ASSERT_LE(std::abs(o.evaluate(x) - o.evaluate(y)), (x - y).norm() * (1 + 1e-12) + 1e-15)
                << "seed " << seed;
        }
        int unit = 0;
        for (int k = 0; k < 1000; ++k) {
            const double g = o.gradient(uniform_box(rng, 1.3)).norm();
            EXPECT_LE(g, 1.0 + 1e-6);
            unit += std::abs(g - 1.0) < 1e-6 ? 1 : 0;
        }
        EXPECT_GT(unit, 950) << "seed " << seed;
    }
}

TEST(ProceduralObject, NormalIsTheOutwardGradient) {
    const ProceduralObject o = single(Primitive::sphere(0.8));
    SplitMix64 rng(5);
    for (int k = 0; k < 50; ++k) {
        const Vector3d n = uniform_direction(rng);
        EXPECT_LT((o.normal(0.8 * n) - n).norm(), 1e-8);
    }
    EXPECT_EQ(o.normal(Vector3d::Zero()), Vector3d::Zero()); // the gradient vanishes there
}

TEST(ProceduralObject, ColourModes) {
    ProceduralObject o = single(Primitive::sphere(0.5));
    Part second;
    second.primitive = Primitive::box({0.3, 0.3, 0.3});
    second.centre = {1.0, 0.0, 0.0};
    second.colour = {0.1, 0.9, 0.2};
    o.parts[0].colour = {0.7, 0.3, 0.3};
    o.parts.push_back(second);

    o.colour_mode = gcray::scenes::ColourMode::Uniform;
    EXPECT_EQ(o.albedo({-0.5, 0, 0}), o.colour_a);
    EXPECT_EQ(o.albedo({1.3, 0, 0}), o.colour_a);

    o.colour_mode = gcray::scenes::ColourMode::PerPart;
    EXPECT_EQ(o.albedo({-0.5, 0, 0}), o.parts[0].colour);
    EXPECT_EQ(o.albedo({1.3, 0, 0}), second.colour);

    o.colour_mode = gcray::scenes::ColourMode::Checker;
    o.texture_frequency = 4.0; // cells of 0.25
    EXPECT_EQ(o.albedo({0.1, 0.1, 0.1}), o.colour_a);
    EXPECT_EQ(o.albedo({0.35, 0.1, 0.1}), o.colour_b);
    EXPECT_EQ(o.albedo({0.35, 0.35, 0.1}), o.colour_a);

    o.colour_mode = gcray::scenes::ColourMode::Stripes;
    o.stripe_direction = {0, 0, 1};
    EXPECT_EQ(o.albedo({0.4, -0.3, 0.1}), o.colour_a);
    EXPECT_EQ(o.albedo({0.4, -0.3, 0.3}), o.colour_b);
}

TEST(FlatLayout, RoundTripsToFloatPrecision) {
    for (std::uint64_t seed = 300; seed < 310; ++seed) {
        const ProceduralObject o = ProceduralObject::generate(seed);
        const std::vector<float> flat = o.to_flat_floats();
        ASSERT_EQ(flat.size(), 16 + 28 * o.parts.size() + 40);
        EXPECT_EQ(flat[0], static_cast<float>(o.parts.size()));
        const ProceduralObject back = ProceduralObject::from_flat_floats(flat.data(), flat.size());
        EXPECT_EQ(back.colour_mode, o.colour_mode);
        ASSERT_EQ(back.parts.size(), o.parts.size());
        SplitMix64 rng(seed);
        for (int k = 0; k < 200; ++k) {
            const Vector3d x = uniform_box(rng, 1.2);
            EXPECT_NEAR(back.evaluate(x), o.evaluate(x), 2e-6);
        }
        // The documented part layout: x_primitive = rows . (x - centre).
        const float* p0 = flat.data() + 16;
        const Vector3d x(0.3, -0.1, 0.2);
        Vector3d local;
        for (int r = 0; r < 3; ++r)
            local[r] = p0[12 + 4 * r] * (x[0] - p0[8]) + p0[13 + 4 * r] * (x[1] - p0[9]) +
                       p0[14 + 4 * r] * (x[2] - p0[10]);
        EXPECT_NEAR(o.parts[0].primitive.sdf(local), o.parts[0].sdf(x), 2e-6);
    }
}

TEST(FlatLayout, RejectsMalformedArrays) {
    const std::vector<float> good = ProceduralObject::generate(9).to_flat_floats();
    auto read = [](std::vector<float> v) {
        return ProceduralObject::from_flat_floats(v.data(), v.size());
    };
    EXPECT_NO_THROW(read(good));
    EXPECT_THROW(read({}), InvalidArgument);
    EXPECT_THROW(read(std::vector<float>(good.begin(), good.end() - 1)), InvalidArgument);
    auto broken = good;
    broken[16] = 6.0f; // no primitive type 6
    EXPECT_THROW(read(broken), InvalidArgument);
    broken = good;
    broken[17] = 0.5f; // CSG op is not an integer
    EXPECT_THROW(read(broken), InvalidArgument);
    broken = good;
    broken[20] = NAN;
    EXPECT_THROW(read(broken), InvalidArgument);
    broken = good;
    broken[16 + 12] *= 2.0f; // not a rotation any more
    EXPECT_THROW(read(broken), InvalidArgument);
    try {
        broken = good;
        broken[0] = 99.0f;
        read(broken);
        FAIL() << "expected an error";
    } catch (const InvalidArgument& e) {
        EXPECT_NE(std::string(e.what()).find("99 parts"), std::string::npos) << e.what();
    }
}

TEST(CameraSampling, RangesOfSectionSeven) {
    using gcray::scenes::sample_cameras;
    const auto cameras = sample_cameras(77, 400, 64, 48);
    const double deg = 180.0 / pi;
    double az_min = 360, az_max = 0, el_min = 90, el_max = -90, span_min = 1, span_max = 0;
    for (const auto& c : cameras) {
        const Vector3d eye = c.centre();
        const double distance = eye.norm();
        const double elevation = deg * std::asin(eye.z() / distance);
        double azimuth = deg * std::atan2(eye.y(), eye.x());
        if (azimuth < 0)
            azimuth += 360.0;
        el_min = std::min(el_min, elevation);
        el_max = std::max(el_max, elevation);
        az_min = std::min(az_min, azimuth);
        az_max = std::max(az_max, azimuth);
        // Vertical field of view from the focal length.
        const double fov = 2.0 * deg * std::atan(0.5 * c.height / c.K(1, 1));
        EXPECT_GE(fov, 30.0 - 1e-9);
        EXPECT_LE(fov, 50.0 + 1e-9);
        // The unit sphere spans 60-95% of the image height: its silhouette's half-angle is
        // asin(1 / distance), against the half field of view.
        const double span = std::tan(std::asin(1.0 / distance)) / std::tan(0.5 * fov / deg);
        EXPECT_GE(span, 0.60 - 1e-9);
        EXPECT_LE(span, 0.95 + 1e-9);
        span_min = std::min(span_min, span);
        span_max = std::max(span_max, span);
        EXPECT_NEAR(distance, gcray::scenes::framing_distance(span, fov / deg), 1e-9);
        EXPECT_EQ(c.width, 64);
        EXPECT_EQ(c.height, 48);
        // Looks at the origin up to the jitter: the optical axis passes within 0.02 of it.
        const Vector3d axis = c.R.row(2).transpose();
        EXPECT_LE((eye - eye.dot(axis) * axis).norm(), 0.02 + 1e-12);
        EXPECT_LT(eye.dot(axis), 0.0); // facing the object
        // up = +z: image x is horizontal and image y (down) points downward.
        EXPECT_NEAR(c.R(0, 2), 0.0, 1e-12);
        EXPECT_LT(c.R(1, 2), 0.0);
    }
    EXPECT_GE(el_min, -10.0 - 1e-9);
    EXPECT_LE(el_max, 60.0 + 1e-9);
    EXPECT_LT(el_min, -8.0); // 400 draws cover the range
    EXPECT_GT(el_max, 58.0);
    EXPECT_LT(az_min, 5.0);
    EXPECT_GT(az_max, 355.0);
    EXPECT_LT(span_min, 0.62);
    EXPECT_GT(span_max, 0.93);
    // The nearest and farthest eyes of the ranges.
    EXPECT_NEAR(gcray::scenes::framing_distance(0.95, 50.0 / deg), 2.47, 0.01);
    EXPECT_NEAR(gcray::scenes::framing_distance(0.60, 30.0 / deg), 6.30, 0.01);
}

TEST(CameraSampling, SeededAndIndependentOfRigSize) {
    using gcray::scenes::sample_cameras;
    const auto a = sample_cameras(5, 8, 32, 32), b = sample_cameras(5, 3, 32, 32);
    for (int i = 0; i < 3; ++i) {
        EXPECT_EQ(a[i].R, b[i].R);
        EXPECT_EQ(a[i].t, b[i].t);
        EXPECT_EQ(a[i].K, b[i].K);
    }
    EXPECT_NE(sample_cameras(6, 1, 32, 32)[0].t, a[0].t);
}

// Dense captures: the Kronecker rig keeps the ranges, spreads 30 azimuths with no gap above
// 25 degrees (independent draws leave ~50), and like the independent rig, camera i does not
// depend on the rig size.
TEST(CameraSampling, LowDiscrepancyRigsSpreadTheViews) {
    using gcray::scenes::sample_cameras;
    gcray::scenes::CameraRanges dense;
    dense.low_discrepancy = true;
    const double deg = 180.0 / pi;
    for (std::uint64_t seed : {1u, 2u, 3u, 4u}) {
        const auto cams = sample_cameras(seed, 30, 64, 64, dense);
        std::vector<double> azimuths;
        for (const auto& c : cams) {
            const Vector3d eye = c.centre();
            double azimuth = deg * std::atan2(eye.y(), eye.x());
            azimuths.push_back(azimuth < 0 ? azimuth + 360.0 : azimuth);
            const double elevation = deg * std::asin(eye.z() / eye.norm());
            EXPECT_GE(elevation, -10.0 - 1e-9);
            EXPECT_LE(elevation, 60.0 + 1e-9);
        }
        std::sort(azimuths.begin(), azimuths.end());
        double gap = 360.0 - azimuths.back() + azimuths.front();
        for (std::size_t i = 1; i < azimuths.size(); ++i)
            gap = std::max(gap, azimuths[i] - azimuths[i - 1]);
        EXPECT_LT(gap, 25.0) << "seed " << seed;
        const auto prefix = sample_cameras(seed, 5, 64, 64, dense);
        for (int i = 0; i < 5; ++i)
            EXPECT_EQ(prefix[i].t, cams[i].t);
        EXPECT_NE(sample_cameras(seed, 1, 64, 64)[0].t, cams[0].t);
    }
}

TEST(CameraSampling, RejectsBadInput) {
    using gcray::scenes::sample_cameras;
    EXPECT_THROW(sample_cameras(1, 0, 32, 32), InvalidArgument);
    EXPECT_THROW(sample_cameras(1, 2, 0, 32), InvalidArgument);
    gcray::scenes::CameraRanges r;
    r.elevation_max_deg = 90.0; // looking straight down meets the up vector
    EXPECT_THROW(sample_cameras(1, 2, 32, 32, r), InvalidArgument);
    r = {};
    r.span_min = 0.99; // min above max
    EXPECT_THROW(sample_cameras(1, 2, 32, 32, r), InvalidArgument);
    r = {};
    r.span_max = 1.2; // the sphere would overflow the image
    EXPECT_THROW(sample_cameras(1, 2, 32, 32, r), InvalidArgument);
    r = {};
    r.target_jitter = 1.0; // the look-at point could leave the gap to the nearest eye
    EXPECT_THROW(sample_cameras(1, 2, 32, 32, r), InvalidArgument);
}
