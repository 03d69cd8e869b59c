// Double-precision host reference of the sphere-tracing kernel: the same algorithm (clip to the
// bounding sphere, march by the CSG distance, tetrahedral-difference normals), for tests and the
// benchmark's host peer. The mesh reference is in reference_mesh.hpp.
#pragma once

#include "model/geometry/camera.hpp"
#include "model/render/views.hpp"
#include "model/scenes/procedural.hpp"

#include <vector>

namespace gcray::render {

Views render_reference(const scenes::ProceduralObject& object,
                       const std::vector<geom::Camera>& cameras,
                       const RenderSettings& settings = {});

} // namespace gcray::render
