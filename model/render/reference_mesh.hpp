// Double-precision host reference of the mesh ray-casting kernel: nearest hit through
// geom::Bvh::intersect, the same normals (face or barycentric vertex normals) and shading.
#pragma once

#include "model/geometry/bvh.hpp"
#include "model/geometry/camera.hpp"
#include "model/geometry/mesh.hpp"
#include "model/render/views.hpp"

#include <vector>

namespace gcray::render {

// bvh must have been built over mesh.
Views render_reference(const geom::TriangleMesh& mesh, const geom::Bvh& bvh,
                       const std::vector<geom::Camera>& cameras,
                       const RenderSettings& settings = {});

} // namespace gcray::render
