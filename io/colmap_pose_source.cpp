// COLMAP runs mapped onto eval::Prediction (see colmap_pose_source.hpp).
#include "io/colmap_pose_source.hpp"

#include "runtime/error.hpp"

#include <algorithm>

namespace gcray::io {

eval::Prediction ColmapPoseSource::predict(const eval::EvalScene& scene,
                                           const std::vector<int>& views, std::uint64_t,
                                           bool /*want_mesh*/) {
    if (scene.images.size() != scene.cameras.size())
        throw InvalidArgument("colmap: scene " + scene.name + " has no image files");
    std::vector<int> sorted = views;
    std::sort(sorted.begin(), sorted.end());
    const auto key = std::make_pair(scene.name, sorted);
    auto it = cache_.find(key);
    double wall_s = 0.0;
    if (it == cache_.end()) {
        std::vector<std::string> files;
        for (int v : sorted)
            files.push_back(scene.images.at(static_cast<size_t>(v)));
        it = cache_.emplace(key, run_colmap_on_files(files, sorted, options_)).first;
        ++runs_;
        wall_s = it->second.wall_s;
    }
    const ColmapResult& r = it->second;
    eval::Prediction p;
    p.failed = !r.ok();
    p.status = colmap_status_name(r.status);
    p.reason = r.reason;
    p.wall_s = wall_s;
    for (int v : views) {
        const size_t at =
            static_cast<size_t>(std::find(sorted.begin(), sorted.end(), v) - sorted.begin());
        p.cameras.push_back(r.ok() ? r.cameras[at] : std::nullopt);
    }
    return p;
}

} // namespace gcray::io
