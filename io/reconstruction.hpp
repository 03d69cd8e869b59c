// `gcray reconstruct` as a library call (DESIGN.md section 8): photos (+ masks) through the one
// input path (model/data/crop.hpp), the SDF-conditioned sampler, rays -> cameras, the SDF on a
// lattice and marching cubes. Two stages so that a batch job can check every input before it
// touches the device: prepare_photos reads and crops (all bad input fails here, naming the
// file), reconstruct runs the model. Writing the results is reconstruction_files.hpp's.
#pragma once

#include "io/image_io.hpp"
#include "io/photo_masks.hpp"
#include "model/data/crop.hpp"
#include "model/diffusion/sampler.hpp"
#include "model/geometry/camera.hpp"
#include "model/geometry/mesh.hpp"
#include "model/infer/model_pose_source.hpp"
#include "model/infer/near_surface_lattice.hpp"
#include "model/net/gcray_net.hpp"

#include <Eigen/Core>

#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace gcray::io {

struct PhotoInput {
    std::string image;
    std::string mask; // a mask file, or "" for the alpha channel / the background rule
};

// One photo cut for the model.
struct PreparedPhoto {
    std::string image;        // the path given
    infer::PreparedView view; // the crop in [0, 1], where it lies, the photo's size
    MaskOrigin mask_origin = MaskOrigin::background;
    std::string conversion; // Photo::conversion ("" when read as stored)
};

// Reads every photo (read_photo) and its mask (photo_mask), crops them (crop.out_size must be the
// model's image size). Throws InvalidArgument naming the file for anything photo_mask or
// read_photo refuse; checks nothing about the count (reconstruct does).
std::vector<PreparedPhoto> prepare_photos(const std::vector<PhotoInput>& photos,
                                          const data::CropSettings& crop,
                                          const BackgroundMaskSettings& background = {});

struct ReconstructOptions {
    // DDPM over all T steps by default; kind = ddim with `steps` for fewer deterministic ones.
    diffusion::SamplerOptions sampler;
    // Known intrinsics in each photo's pixels, one per photo (Procrustes instead of the focal
    // fit); empty: estimated (focal only, the principal point at the photo's centre).
    std::vector<Eigen::Matrix3d> intrinsics;
    int mesh_resolution = 128; // G of the G^3 SDF lattice
    double mesh_bound = 0.0;   // the lattice covers [-L, L]^3; 0: the triplane's bound
    // Evaluate the SDF at every lattice point. Off (the default), only near its zero level set
    // (infer::near_surface_lattice): the same mesh where |grad F| <= 2, at about a third of
    // the network evaluations.
    bool dense_sdf = false;
};

struct StageTime {
    std::string stage; // "sample", "cameras", "sdf_grid", "marching_cubes"
    double seconds = 0.0;
};

struct Reconstruction {
    // Per photo, in the normalised frame (DESIGN.md section 4: the first photo at R = I,
    // t = (0, 0, 1)), intrinsics in the photo's pixels; nullopt where the rays gave no camera.
    std::vector<std::optional<geom::Camera>> cameras;
    std::vector<std::string> reasons; // why a camera is missing ("" if not)
    std::vector<float> rays;          // the sampler's [N S^2, 7]
    geom::TriangleMesh mesh;          // the SDF's zero level set, normalised frame (may be empty)
    int mesh_resolution = 0;
    double mesh_bound = 0.0;
    infer::NearSurfaceStats sdf_stats; // network evaluations of the SDF lattice
    std::vector<StageTime> stages;
};

// Called as each stage of reconstruct begins, with its name (for progress bars).
using StageObserver = std::function<void(const std::string& stage)>;

// Runs the model on prepared photos. Throws InvalidArgument for fewer than 2 photos, more than the
// model's max_views, intrinsics neither empty nor one per photo, a mesh resolution outside
// [2, ops::kSdfMaxGrid] or a bound that is not finite and >= 0.
Reconstruction reconstruct(Context& ctx, net::GCRayNet& net,
                           const std::vector<PreparedPhoto>& photos,
                           const ReconstructOptions& options, const StageObserver& observer = {});

} // namespace gcray::io
