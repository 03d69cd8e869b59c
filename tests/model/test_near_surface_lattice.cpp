// infer::near_surface_lattice against the dense lattice of analytic fields: every cell with a sign
// change keeps its eight exact corners and every other point its true sign when the field's
// gradient stays within the bound; far fewer evaluations than G^3; the guards.
#include "model/infer/near_surface_lattice.hpp"
#include "runtime/error.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <functional>
#include <vector>

namespace {

using gcray::infer::near_surface_lattice;
using gcray::infer::NearSurfaceOptions;
using gcray::infer::NearSurfaceStats;

using Field = std::function<double(double, double, double)>;

// The lattice of `field` over [-0.5, 0.5]^3, as the evaluator callback sees it.
struct Lattice {
    int G;
    Field field;
    double h() const { return 1.0 / (G - 1); }
    float at(std::uint32_t i) const {
        const auto g = static_cast<std::uint32_t>(G);
        return static_cast<float>(
            field(-0.5 + h() * (i % g), -0.5 + h() * ((i / g) % g), -0.5 + h() * (i / (g * g))));
    }
    std::vector<float> dense() const {
        std::vector<float> v(static_cast<std::size_t>(G) * G * G);
        for (std::size_t i = 0; i < v.size(); ++i)
            v[i] = at(static_cast<std::uint32_t>(i));
        return v;
    }
    std::vector<float> near(const NearSurfaceOptions& o, NearSurfaceStats* stats) const {
        return near_surface_lattice(
            G, h(),
            [this](const std::vector<std::uint32_t>& idx, std::vector<float>& out) {
                ASSERT_EQ(out.size(), idx.size());
                for (std::size_t k = 0; k < idx.size(); ++k)
                    out[k] = at(idx[k]);
            },
            o, stats);
    }
};

// Counts the cells with a sign change in `dense` whose corners differ in `got`, and the points
// whose sign differs.
struct Mismatch {
    int crossing_cells = 0, corners_wrong = 0, signs_wrong = 0;
};
Mismatch compare(const std::vector<float>& dense, const std::vector<float>& got, int G) {
    Mismatch m;
    const auto at = [G](int x, int y, int z) {
        return static_cast<std::size_t>(x) + static_cast<std::size_t>(G) * (y + G * z);
    };
    for (std::size_t i = 0; i < dense.size(); ++i)
        m.signs_wrong += (dense[i] < 0.f) != (got[i] < 0.f);
    for (int z = 0; z + 1 < G; ++z)
        for (int y = 0; y + 1 < G; ++y)
            for (int x = 0; x + 1 < G; ++x) {
                int negative = 0;
                for (int c = 0; c < 8; ++c)
                    negative += dense[at(x + (c & 1), y + (c >> 1 & 1), z + (c >> 2))] < 0.f;
                if (negative == 0 || negative == 8)
                    continue;
                ++m.crossing_cells;
                for (int c = 0; c < 8; ++c) {
                    const std::size_t k = at(x + (c & 1), y + (c >> 1 & 1), z + (c >> 2));
                    m.corners_wrong += dense[k] != got[k];
                }
            }
    return m;
}

double sphere(double x, double y, double z) {
    return std::sqrt((x - 0.03) * (x - 0.03) + (y + 0.05) * (y + 0.05) + (z - 0.02) * (z - 0.02)) -
           0.31;
}

// A sphere's exact SDF (|grad| = 1) on a lattice of 97 (not a multiple of any block size).
TEST(NearSurfaceLattice, KeepsEveryCrossingCellOfAnExactSdf) {
    const Lattice L{97, sphere};
    NearSurfaceStats stats;
    const std::vector<float> dense = L.dense(), got = L.near({}, &stats);
    const Mismatch m = compare(dense, got, L.G);
    EXPECT_GT(m.crossing_cells, 1000);
    EXPECT_EQ(m.corners_wrong, 0);
    EXPECT_EQ(m.signs_wrong, 0);
    const std::size_t total = dense.size();
    EXPECT_LT(stats.evaluated, total / 2) << "the band should cost well under the dense lattice";
    EXPECT_EQ(stats.passes, 3); // two block levels, then the points
    EXPECT_GT(stats.exact, 0u);
}

// Two shells (a thin part: the gap between them is a few cells) and a field scaled by 3: with
// the bound set to 3 every crossing survives; the union of SDFs (min) stays 1-Lipschitz.
TEST(NearSurfaceLattice, ThinGapsAndSteeperFieldsWithTheirBound) {
    const Field shells = [](double x, double y, double z) {
        const double a = std::abs(sphere(x, y, z)) - 0.012; // a shell 2.4 % thick
        const double b = std::sqrt(x * x + y * y + z * z) - 0.1;
        return 3.0 * std::min(a, b);
    };
    const Lattice L{61, shells};
    NearSurfaceOptions o;
    o.lipschitz = 3.0;
    const std::vector<float> dense = L.dense(), got = L.near(o, nullptr);
    const Mismatch m = compare(dense, got, L.G);
    EXPECT_GT(m.crossing_cells, 1000);
    EXPECT_EQ(m.corners_wrong, 0);
    EXPECT_EQ(m.signs_wrong, 0);
}

// No block sizes: every point is evaluated, in one pass; a field without a zero crossing refines
// nothing and every point keeps its sign.
TEST(NearSurfaceLattice, DenseWithoutBlocksAndNothingToRefineWithoutASurface) {
    const Lattice L{19, sphere};
    NearSurfaceOptions dense_only;
    dense_only.block_sizes.clear();
    NearSurfaceStats stats;
    const std::vector<float> all = L.near(dense_only, &stats);
    EXPECT_EQ(all, L.dense());
    EXPECT_EQ(stats.evaluated, all.size());
    EXPECT_EQ(stats.passes, 1);

    const Lattice far{19, [](double x, double, double) { return 5.0 + x; }};
    const std::vector<float> v = far.near({}, &stats);
    for (float x : v)
        EXPECT_GT(x, 4.0f);
    EXPECT_EQ(stats.exact, 0u);
    EXPECT_EQ(stats.evaluated, 8u); // the 2^3 blocks of 16 that tile 19^3, one test each
}

TEST(NearSurfaceLattice, RefusesBadArguments) {
    const auto noop = [](const std::vector<std::uint32_t>&, std::vector<float>&) {};
    NearSurfaceOptions o;
    EXPECT_THROW(near_surface_lattice(1, 0.1, noop, o), gcray::InvalidArgument);
    EXPECT_THROW(near_surface_lattice(9, 0.0, noop, o), gcray::InvalidArgument);
    o.lipschitz = 0.0;
    EXPECT_THROW(near_surface_lattice(9, 0.1, noop, o), gcray::InvalidArgument);
    o = {};
    o.block_sizes = {4, 8};
    EXPECT_THROW(near_surface_lattice(9, 0.1, noop, o), gcray::InvalidArgument);
    o.block_sizes = {1};
    EXPECT_THROW(near_surface_lattice(9, 0.1, noop, o), gcray::InvalidArgument);
}

} // namespace
