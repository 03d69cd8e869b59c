// The output folder of `gcray reconstruct` (DESIGN.md section 8), written all or nothing
// (write_folder_atomic: a temporary sibling renamed into place, so a failure leaves no partial
// folder):
//
//   mesh.ply             the surface in the normalised frame (absent when the SDF has none)
//   cameras.json         gcray's cameras (io/cameras_json.hpp), image paths relative to the folder
//   colmap/              COLMAP's text model: cameras.txt, images.txt, points3D.txt (no points)
//   transforms.json      nerfstudio's cameras
//   preview.png          the mesh with the camera frusta and the input crops (io/preview.hpp)
//   reconstruction.json  per photo: mask origin, conversion, crop box, camera or why none; the
//                        stage times; the record's settings (weights, sampler, device, ...)
//
// Cameras are in the normalised frame (the first photo at R = I, t = (0, 0, 1)), intrinsics in
// each photo's own pixels. Photos without a camera are left out of the camera files and listed
// in reconstruction.json with the reason.
#pragma once

#include "io/reconstruction.hpp"
#include "runtime/context.hpp"

#include <filesystem>
#include <string>
#include <utility>
#include <vector>

namespace gcray::io {

struct ReconstructionRecord {
    // (key, value) pairs written under "settings" in reconstruction.json, in order.
    std::vector<std::pair<std::string, std::string>> settings;
    std::vector<StageTime> extra_stages; // e.g. "load" and "encode", timed by the caller
};

// The name COLMAP's images.txt gets for a photo: its file name with whitespace replaced by '_'
// (the text format splits on whitespace).
std::string colmap_image_name(const std::string& image_path);

// Writes the folder described above into `out`. An existing `out` is replaced only when
// `overwrite`. Throws InvalidArgument naming the file on failure, leaving `out` as it was.
void write_reconstruction(Context& ctx, const std::filesystem::path& out, bool overwrite,
                          const std::vector<PreparedPhoto>& photos, const Reconstruction& r,
                          const ReconstructionRecord& record);

} // namespace gcray::io
