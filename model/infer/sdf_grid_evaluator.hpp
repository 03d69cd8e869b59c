// The network's SDF on a G^3 lattice (DESIGN.md section 8: "SDF grid (64-256^3, on the SDF
// kernel)"), for marching cubes (io/sdf_mesh.hpp) and for grid metrics in validation: the planes
// of one scene of the last encode, through ops::sdf_grid on the device. The evaluator owns one
// device grid for its resolution, allocated at its first use, so a loop over scenes allocates
// nothing after the first.
#pragma once

#include "model/infer/near_surface_lattice.hpp"
#include "model/net/gcray_net.hpp"
#include "runtime/context.hpp"
#include "runtime/tensor.hpp"

#include <vector>

namespace gcray::infer {

class SdfGridEvaluator {
  public:
    // A G^3 lattice over [-bound, bound]^3 of the normalised frame (bound need not be the
    // triplane's: a tighter cube gives finer cells; past it the planes read their border).
    // Throws InvalidArgument for G outside [2, ops::kSdfMaxGrid], a bound that is not finite and
    // > 0, or a grid larger than the device allocates in one buffer.
    SdfGridEvaluator(Context& ctx, int resolution, double bound);

    int resolution() const { return resolution_; }
    double bound() const { return bound_; }

    // values[x + G (y + G z)] = F(scene_b's planes, (-L + x h, -L + y h, -L + z h)), h = 2L / (G -
    // 1) (io::marching_cubes' layout), for the planes net holds for batch size s: those of the last
    // net.encode (diffusion::sample_rays runs one). Reads the grid back (one blocking read).
    // Throws InvalidArgument unless 0 <= scene_b < s.B. The second form reuses `values`.
    std::vector<float> evaluate(Context& ctx, net::GCRayNet& net, const net::BatchSize& s,
                                int scene_b);
    void evaluate(Context& ctx, net::GCRayNet& net, const net::BatchSize& s, int scene_b,
                  std::vector<float>& values);

    // The same lattice for marching cubes only (near_surface_lattice.hpp): the field is evaluated
    // near its zero level set, through ops::sdf_forward at the lattice's own coordinates, so the
    // values it computes are bit-identical to evaluate()'s; elsewhere a block's one value stands
    // for its points. Same mesh as evaluate()'s wherever |grad F| <= options.lipschitz.
    std::vector<float> evaluate_near_surface(Context& ctx, net::GCRayNet& net,
                                             const net::BatchSize& s, int scene_b,
                                             const NearSurfaceOptions& options = {},
                                             NearSurfaceStats* stats = nullptr);

  private:
    Tensor scene_planes(net::GCRayNet& net, const net::BatchSize& s, int scene_b) const;

    int resolution_;
    double bound_;
    Tensor grid_;              // [G, G, G], made by the first evaluate()
    Tensor points_, values_;   // near-surface passes: [capacity, 3] and [capacity]
    std::size_t capacity_ = 0; // points the two hold
};

// One grid without keeping an evaluator (allocates its device grid each call).
std::vector<float> sdf_grid_values(Context& ctx, net::GCRayNet& net, const net::BatchSize& s,
                                   int scene_b, int resolution, double bound);

} // namespace gcray::infer
