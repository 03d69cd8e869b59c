// The model as an eval::PoseSource (DESIGN.md section 9, the "gcray" row): the subset's views,
// cropped to the model's input by whoever supplies them (the one input path of section 7 lives
// in model/data, and reading files is not this class's business), go through the sampler of a
// loaded GCRayNet; its rays become cameras with FocalOnly intrinsics and the principal point each
// crop implies, and the cameras are moved back to the source images' pixels.
//
// One subset per call (B = 1): the evaluation draws one seed per subset and the sampler draws
// its noise for the whole batch from one seed.
#pragma once

#include "model/diffusion/sampler.hpp"
#include "model/eval/pose_sources.hpp"
#include "model/infer/cameras_from_rays.hpp"
#include "model/net/gcray_net.hpp"

#include <Eigen/Core>

#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace gcray::infer {

// A square in source pixels (model/data's CropBox): source pixel coordinate u maps to
// (u - x0) I / side in the crop of side I.
struct CropWindow {
    double x0 = 0, y0 = 0, side = 0;
};

// One view as the model takes it.
struct PreparedView {
    std::vector<float> rgb; // [I, I, 3] in [0, 1]: the crop resampled to the model's image size
    CropWindow box;         // where the crop lies in the source image
    int source_width = 0, source_height = 0;
    // The source camera's principal point in source pixels; nullopt: the source image's centre
    // (what an uncalibrated photo is assumed to have).
    std::optional<Eigen::Vector2d> source_principal_point;
};

// The prepared views of `views` (indices into scene.cameras / scene.images), one per entry in
// that order; throws (naming the file) when a view cannot be read or cropped.
using ViewPreparer = std::function<std::vector<PreparedView>(const eval::EvalScene& scene,
                                                             const std::vector<int>& views)>;

// The principal point of the crop in its own pixels: (pp - (x0, y0)) I / side.
Eigen::Vector2d crop_principal_point(const PreparedView& view, int image_size);
// A camera of the crop (image_size^2) back in the source image: K = A^-1 K' for the crop's
// A = diag(s, s, 1) [1 0 -x0; 0 1 -y0; 0 0 1], s = image_size / side; R and t unchanged.
geom::Camera uncrop_camera(const geom::Camera& crop_camera, const CropWindow& box, int source_width,
                           int source_height);

// What predict does with the sampled rays [N S^2, 7] of N prepared views: cameras_from_rays with
// each crop's principal point, then every camera moved back to its source image by
// uncrop_camera. options.principal_points is replaced; the rest is used as given.
CamerasFromRays cameras_from_crop_rays(const std::vector<float>& rays,
                                       const std::vector<PreparedView>& views, int S,
                                       int image_size, CameraFromRaysOptions options = {});

// The sampler's rays [N S^2, 7] for N prepared views of one scene (B = 1): each view is checked
// against the model's image size, uploaded as [N, I, I, 3] in [-1, 1], and diffusion::sample_rays
// runs; the network's planes then hold that scene (batch size {1, N}, for SdfGridEvaluator).
// `images` is the caller's scratch for the upload. Throws InvalidArgument for N outside [1, the
// config's max_views] or a view of the wrong size, without a usable crop box, or with a
// non-finite pixel.
std::vector<float> sample_prepared_views(Context& ctx, net::GCRayNet& net,
                                         const std::vector<PreparedView>& views,
                                         const diffusion::SamplerOptions& sampler,
                                         std::vector<float>& images);

struct ModelPoseSourceOptions {
    std::string label = "gcray";
    // kind and steps; the seed is replaced by the evaluation's seed for each subset.
    diffusion::SamplerOptions sampler;
    // The intrinsics model and RANSAC settings; principal_points are set from the crops (and
    // known_K must stay empty: the model's source has no calibration).
    CameraFromRaysOptions cameras;
};

class ModelPoseSource : public eval::PoseSource {
  public:
    // The network must stay alive and is used from this thread only; the context drives it.
    ModelPoseSource(Context& ctx, net::GCRayNet& net, ViewPreparer prepare,
                    ModelPoseSourceOptions options = {});

    std::string name() const override { return options_.label; }
    // Cameras in the normalised frame the model predicts in (its first view at R = I,
    // t = (0, 0, 1)), intrinsics in source pixels. A view whose rays give no camera is nullopt
    // (the prediction's reason names it); none at all fails the prediction ("no_cameras").
    // Throws InvalidArgument for N outside [1, the config's max_views] or prepared views of the
    // wrong count or size, and whatever the preparer throws.
    // It computes no mesh (want_mesh is for the wrappers that do).
    eval::Prediction predict(const eval::EvalScene& scene, const std::vector<int>& views,
                             std::uint64_t seed, bool want_mesh) override;

    // The last prediction's rays [N S^2, 7]. The network's planes then still hold that subset
    // (batch size {1, N}), for SdfGridEvaluator.
    const std::vector<float>& last_rays() const { return rays_; }

  private:
    Context& ctx_;
    net::GCRayNet& net_;
    ViewPreparer prepare_;
    ModelPoseSourceOptions options_;
    std::vector<float> images_, rays_;
};

} // namespace gcray::infer
