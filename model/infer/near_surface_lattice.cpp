// Coarse-to-fine evaluation of an SDF lattice near its zero level set (near_surface_lattice.hpp).
#include "model/infer/near_surface_lattice.hpp"

#include "runtime/error.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <string>

namespace gcray::infer {
namespace {

// An axis-aligned box of lattice points: origin and extent per axis.
struct Block {
    std::array<int, 3> origin{}, extent{};
};

std::uint32_t lattice_index(int G, int x, int y, int z) {
    return static_cast<std::uint32_t>(x) +
           static_cast<std::uint32_t>(G) *
               (static_cast<std::uint32_t>(y) +
                static_cast<std::uint32_t>(G) * static_cast<std::uint32_t>(z));
}

// The blocks of edge `size` that tile `parent` (the last ones cut at its end).
void split(const Block& parent, int size, std::vector<Block>& out) {
    for (int z = 0; z < parent.extent[2]; z += size)
        for (int y = 0; y < parent.extent[1]; y += size)
            for (int x = 0; x < parent.extent[0]; x += size) {
                Block b;
                const int at[3] = {x, y, z};
                for (int a = 0; a < 3; ++a) {
                    b.origin[a] = parent.origin[a] + at[a];
                    b.extent[a] = std::min(size, parent.extent[a] - at[a]);
                }
                out.push_back(b);
            }
}

// The block's test point (its middle lattice point) and the distance, in lattice steps, from it
// to the farthest point of the block grown by one cell (clamped to the lattice): a zero crossing
// in any cell that touches the block lies within that distance.
std::array<int, 3> test_point(const Block& b) {
    std::array<int, 3> p{};
    for (int a = 0; a < 3; ++a)
        p[a] = b.origin[a] + std::min(b.extent[a] / 2, b.extent[a] - 1);
    return p;
}

double reach(const Block& b, const std::array<int, 3>& p, int G) {
    double sum = 0.0;
    for (int a = 0; a < 3; ++a) {
        const int lo = std::max(b.origin[a] - 1, 0);
        const int hi = std::min(b.origin[a] + b.extent[a], G - 1);
        const int d = std::max(p[a] - lo, hi - p[a]);
        sum += static_cast<double>(d) * d;
    }
    return std::sqrt(sum);
}

} // namespace

std::vector<float> near_surface_lattice(int G, double h, const LatticeEvaluator& evaluate,
                                        const NearSurfaceOptions& options,
                                        NearSurfaceStats* stats) {
    const std::string what = "near_surface_lattice: ";
    if (G < 2 || G > 1024)
        throw InvalidArgument(what + "lattice size " + std::to_string(G) + " not in [2, 1024]");
    if (!(std::isfinite(h) && h > 0.0))
        throw InvalidArgument(what + "the lattice spacing must be finite and > 0");
    if (!(std::isfinite(options.lipschitz) && options.lipschitz > 0.0))
        throw InvalidArgument(what + "the Lipschitz bound must be finite and > 0");
    for (std::size_t l = 0; l < options.block_sizes.size(); ++l) {
        const int s = options.block_sizes[l];
        if (s < 2 || (l > 0 && s >= options.block_sizes[l - 1]))
            throw InvalidArgument(what + "block sizes must be >= 2 and decrease, got " +
                                  std::to_string(s) + " at level " + std::to_string(l));
    }
    NearSurfaceStats st;
    std::vector<float> values(static_cast<std::size_t>(G) * G * G, 0.f);
    std::vector<std::uint32_t> indices;
    std::vector<float> out;
    const auto run = [&] {
        out.assign(indices.size(), 0.f);
        if (!indices.empty())
            evaluate(indices, out);
        st.evaluated += indices.size();
        ++st.passes;
    };

    Block whole;
    whole.extent = {G, G, G};
    std::vector<Block> candidates{whole}, next;
    for (const int size : options.block_sizes) {
        next.clear();
        for (const Block& b : candidates)
            split(b, size, next);
        candidates.swap(next);
        indices.clear();
        for (const Block& b : candidates) {
            const std::array<int, 3> p = test_point(b);
            indices.push_back(lattice_index(G, p[0], p[1], p[2]));
        }
        run();
        next.clear();
        for (std::size_t k = 0; k < candidates.size(); ++k) {
            const Block& b = candidates[k];
            const float v = out[k];
            if (std::abs(static_cast<double>(v)) <=
                options.lipschitz * h * reach(b, test_point(b), G)) {
                next.push_back(b); // a crossing may be near: refine
                continue;
            }
            for (int z = b.origin[2]; z < b.origin[2] + b.extent[2]; ++z)
                for (int y = b.origin[1]; y < b.origin[1] + b.extent[1]; ++y)
                    for (int x = b.origin[0]; x < b.origin[0] + b.extent[0]; ++x)
                        values[lattice_index(G, x, y, z)] = v;
        }
        candidates.swap(next);
    }
    // Every lattice point of the finest blocks that may hold a crossing.
    indices.clear();
    for (const Block& b : candidates)
        for (int z = b.origin[2]; z < b.origin[2] + b.extent[2]; ++z)
            for (int y = b.origin[1]; y < b.origin[1] + b.extent[1]; ++y)
                for (int x = b.origin[0]; x < b.origin[0] + b.extent[0]; ++x)
                    indices.push_back(lattice_index(G, x, y, z));
    run();
    for (std::size_t k = 0; k < indices.size(); ++k)
        values[indices[k]] = out[k];
    st.exact = indices.size();
    if (stats)
        *stats = st;
    return values;
}

} // namespace gcray::infer
