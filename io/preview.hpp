// preview.png of `gcray reconstruct` (DESIGN.md section 8): the mesh rendered from a viewpoint
// that sees every camera, the cameras drawn as numbered frusta (the first, which defines the
// frame, in orange), and below a strip of the model's input crops with the same numbers, so a
// user sees at a glance whether the poses and the surface make sense.
#pragma once

#include "io/image_io.hpp"
#include "model/geometry/camera.hpp"
#include "model/geometry/mesh.hpp"
#include "runtime/context.hpp"

#include <optional>
#include <vector>

namespace gcray::io {

struct PreviewSettings {
    int width = 640, height = 480; // the rendered view; the strip below adds one thumbnail row
    int thumbnail = 80;            // side of each input thumbnail in pixels
};

// cameras: per input, in the mesh's frame (nullopt: not recovered, drawn nowhere and its
// thumbnail crossed out). crops: per input, [I, I, 3] in [0, 1]. The mesh may be empty. Throws
// InvalidArgument when cameras and crops differ in count or a crop is not square RGB.
Image preview_picture(Context& ctx, const geom::TriangleMesh& mesh,
                      const std::vector<std::optional<geom::Camera>>& cameras,
                      const std::vector<std::vector<float>>& crops,
                      const PreviewSettings& settings = {});

} // namespace gcray::io
