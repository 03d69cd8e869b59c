// COLMAP as a pose source for `gcray eval`: runs io/colmap_runner on the subset's images (in
// COLMAP's own frame and scale; the metrics are similarity-invariant). A crash, timeout or no
// model is a failed subset; views COLMAP leaves out are unregistered. Results are cached per
// scene and set of views, since COLMAP does not depend on the order of its input images and
// subsets of the same views in another order would otherwise rerun it.
#pragma once

#include "io/colmap_runner.hpp"
#include "model/eval/pose_sources.hpp"

#include <map>
#include <string>
#include <utility>
#include <vector>

namespace gcray::io {

class ColmapPoseSource : public eval::PoseSource {
  public:
    explicit ColmapPoseSource(ColmapOptions options = {}) : options_(std::move(options)) {}
    std::string name() const override { return "colmap"; }
    // Throws InvalidArgument when the scene has no image paths.
    eval::Prediction predict(const eval::EvalScene& scene, const std::vector<int>& views,
                             std::uint64_t seed, bool want_mesh) override;
    int runs() const { return runs_; } // COLMAP runs made (not cached)

  private:
    ColmapOptions options_;
    std::map<std::pair<std::string, std::vector<int>>, ColmapResult> cache_;
    int runs_ = 0;
};

} // namespace gcray::io
