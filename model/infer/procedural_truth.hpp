// Ground truth of a procedural object (model/scenes/procedural.hpp) where the network's
// predictions live: its analytic SDF on the lattice of ops::sdf_grid in a given frame (the
// normalised frame of a view subset), for SDF errors on a grid and for the GT mesh by marching
// cubes (io/sdf_mesh.hpp).
#pragma once

#include "model/geometry/normalize.hpp"
#include "model/scenes/procedural.hpp"

#include <vector>

namespace gcray::infer {

// values[x + G (y + G z)] = d_frame(-L + x h, -L + y h, -L + z h), h = 2L / (G - 1), where
// d_frame(x) = s d(T^-1 x) is the object's CSG distance moved by T = world_to_frame (scale s):
// distances scale with the frame. Throws InvalidArgument for G < 2 or a bound that is not finite
// and > 0.
std::vector<double> procedural_sdf_grid(const scenes::ProceduralObject& object,
                                        const geom::SimilarityTransform& world_to_frame,
                                        int resolution, double bound);

} // namespace gcray::infer
