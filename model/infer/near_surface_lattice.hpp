// A G^3 SDF lattice for marching cubes that evaluates the field only near its zero level set
// (DESIGN.md section 8's "SDF grid"): a dense 128^3 lattice is 2.1M network evaluations, over a
// third of `gcray reconstruct`'s time on a CPU, though only the cells the surface crosses shape
// the mesh. Blocks of the lattice are tested coarse to fine: one value per block, and a block whose
// |value| exceeds lipschitz * (the distance from that point to the farthest lattice point of the
// block grown by one cell) cannot hold a zero crossing if the field's gradient norm stays below
// `lipschitz` there, so it is filled with that value (the right sign) and not refined. Every
// lattice point of the finest active blocks is evaluated.
//
// What this guarantees: if |F(p) - F(q)| <= lipschitz |p - q| holds, every cell with a sign change
// has all eight corners evaluated exactly, and every other point has its true sign, so marching
// cubes gives the mesh of the dense lattice. A trained SDF is pushed to |grad F| = 1 by the
// eikonal loss; the default factor of 2 leaves room for where it is not. Values away from the
// surface are not the field's (a block's one value): use the dense lattice for anything but the
// mesh (e.g. validation's SDF L1).
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

namespace gcray::infer {

struct NearSurfaceOptions {
    double lipschitz = 2.0;              // the assumed bound on |grad F| (> 0)
    std::vector<int> block_sizes{16, 4}; // lattice points per block edge, coarse to fine (> 1)
};

struct NearSurfaceStats {
    std::size_t evaluated = 0; // field evaluations in all, the block tests included
    std::size_t exact = 0;     // lattice points of the final, point-by-point pass
    int passes = 0;            // calls to the evaluator
};

// values[x + G (y + G z)] for lattice points x, y, z in [0, G); h = the lattice spacing in the
// field's units. `evaluate(indices, out)` fills out[k] = F(lattice point indices[k]) (out has
// indices.size() entries). Throws InvalidArgument for G < 2, h <= 0, lipschitz <= 0, or a block
// size < 2 or not smaller than the one before it.
using LatticeEvaluator =
    std::function<void(const std::vector<std::uint32_t>& indices, std::vector<float>& out)>;
std::vector<float> near_surface_lattice(int G, double h, const LatticeEvaluator& evaluate,
                                        const NearSurfaceOptions& options = {},
                                        NearSurfaceStats* stats = nullptr);

} // namespace gcray::infer
