// Pose sources for `gcray eval` (DESIGN.md section 9): something that, given a scene and an
// ordered subset of its views, predicts one camera per view or says it could not. Ground truth
// with added noise (a sanity check and a calibration of the metrics) and a floor (every camera at
// the training rig's mean relative pose) live here; COLMAP is in io/colmap_pose_source.hpp since
// it needs the images on disk.
#pragma once

#include "model/geometry/camera.hpp"
#include "model/geometry/mesh.hpp"

#include <Eigen/Core>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace gcray::eval {

// One scene as the evaluation sees it: ground-truth cameras in view order and where the images
// are. Pose sources that need pixels read them from `images`.
struct EvalScene {
    std::string name;
    std::vector<geom::Camera> cameras; // ground truth, one per view
    std::vector<std::string> images;   // image file per view (empty for in-memory scenes)
    // The ground-truth scene centre of the normalised frame (our renders: the object centre, the
    // origin of the stored scene). nullopt: the least-squares point nearest the GT optical axes.
    std::optional<Eigen::Vector3d> centre = Eigen::Vector3d::Zero();
    // The ground-truth surface in the world frame, for the surface metrics of sources that
    // predict a mesh; nullptr: none (the subset gets no surface scores).
    std::shared_ptr<const geom::TriangleMesh> surface;
};

// What a pose source returns for one subset: per subset entry a camera or nullopt (not
// registered). A failed run (crash, timeout, no model) has every entry nullopt and failed set.
struct Prediction {
    std::vector<std::optional<geom::Camera>> cameras;
    bool failed = false;
    std::string status = "ok"; // e.g. "ok", "timed_out", "no_model", "error"
    std::string reason;        // one line when not ok
    double wall_s = 0.0;
    // The predicted surface in the prediction's normalised frame (its first view at R = I,
    // t = (0, 0, 1)); nullopt: the source predicts no surface; empty: it predicted one and found
    // nothing, which scores as a miss.
    std::optional<geom::TriangleMesh> mesh;
};

class PoseSource {
  public:
    virtual ~PoseSource() = default;
    // The row label of the tables, e.g. "gt-noise:5", "colmap".
    virtual std::string name() const = 0;
    // Whether predictions carry a mesh (so the evaluation needs the scenes' GT surfaces).
    virtual bool predicts_mesh() const { return false; }
    // `views` are indices into scene.cameras, in subset order (the first defines the frame);
    // `seed` is fixed per (run seed, scene, N, subset), for sources that draw random numbers.
    // `want_mesh`: whether the evaluation scores this subset's surface; a source with meshes
    // may skip computing one when it is false (a mesh costs more than the poses).
    virtual Prediction predict(const EvalScene& scene, const std::vector<int>& views,
                               std::uint64_t seed, bool want_mesh) = 0;
};

// Noise of gt-noise: every predicted rotation is the GT rotation turned by exactly rotation_deg
// about a uniformly random axis, and every centre (in the GT normalised frame, where camera 0 is
// at distance 1 from the scene centre) moves by centre_sigma * N(0, I3).
struct GtNoise {
    double rotation_deg = 0.0;
    double centre_sigma = 0.0;
};
// "" -> no noise; "S" -> rotation_deg = S, centre_sigma = S * pi / 180 (the displacement of a
// camera at distance 1 turned by S degrees about the centre, so one number sets both to the
// same angular size); "R,T" -> rotation_deg = R, centre_sigma = T. Throws InvalidArgument for
// anything else, negative or non-finite values.
GtNoise parse_gt_noise(const std::string& spec);

class GtNoisePoseSource : public PoseSource {
  public:
    explicit GtNoisePoseSource(GtNoise noise, std::string label = "");
    std::string name() const override { return label_; }
    Prediction predict(const EvalScene& scene, const std::vector<int>& views, std::uint64_t seed,
                       bool want_mesh) override;

  private:
    GtNoise noise_;
    std::string label_;
};

// The floor: camera 0 of the subset at the normalised frame's reference pose (R = I,
// t = (0, 0, 1)) and every other camera at the mean pose of camera 1 relative to camera 0 over
// `rigs` rigs of the training camera sampler (model/scenes/camera_sampling.hpp) in that frame:
// the chordal mean of the rotations and the mean of the centres. Uses no image.
class FloorPoseSource : public PoseSource {
  public:
    explicit FloorPoseSource(int rigs = 2000);
    std::string name() const override { return "floor"; }
    Prediction predict(const EvalScene& scene, const std::vector<int>& views, std::uint64_t seed,
                       bool want_mesh) override;
    const geom::Camera& mean_relative_pose() const { return mean_; }

  private:
    geom::Camera mean_;
};

} // namespace gcray::eval
