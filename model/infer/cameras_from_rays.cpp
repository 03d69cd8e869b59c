// One camera per view from the model's rays (cameras_from_rays.hpp).
#include "model/infer/cameras_from_rays.hpp"

#include "model/geometry/rays.hpp"
#include "runtime/error.hpp"

#include <opencv2/core.hpp>

#include <cstddef>

namespace gcray::infer {

int CamerasFromRays::recovered() const {
    int n = 0;
    for (const std::optional<geom::Camera>& c : cameras)
        n += c ? 1 : 0;
    return n;
}

std::string CamerasFromRays::summary() const {
    std::string out;
    for (std::size_t i = 0; i < cameras.size(); ++i)
        if (!cameras[i])
            out += (out.empty() ? "" : "; ") + std::string("view ") + std::to_string(i) + ": " +
                   reasons[i];
    return out;
}

CamerasFromRays cameras_from_rays(const std::vector<float>& rays, int N, int S, int image_size,
                                  const CameraFromRaysOptions& options) {
    if (N < 1 || S < 1 || image_size < 1)
        throw InvalidArgument("cameras_from_rays: need N, S and image_size >= 1, got " +
                              std::to_string(N) + ", " + std::to_string(S) + ", " +
                              std::to_string(image_size));
    const std::size_t per_view = static_cast<std::size_t>(S) * S * geom::kRayDims;
    if (rays.size() != per_view * N)
        throw InvalidArgument("cameras_from_rays: " + std::to_string(rays.size()) + " floats for " +
                              std::to_string(N) + " views of " + std::to_string(S * S) +
                              " rays (need " + std::to_string(per_view * N) + ")");
    const auto per_view_count = [N](std::size_t n, const char* what) {
        if (n != 0 && n != static_cast<std::size_t>(N))
            throw InvalidArgument(std::string("cameras_from_rays: ") + what + " has " +
                                  std::to_string(n) + " entries for " + std::to_string(N) +
                                  " views");
    };
    per_view_count(options.principal_points.size(), "principal_points");
    per_view_count(options.known_K.size(), "known_K");
    if (!options.principal_points.empty() && options.known_K.empty() &&
        options.rays.intrinsics != geom::IntrinsicsModel::FocalOnly)
        throw InvalidArgument("cameras_from_rays: principal_points need the FocalOnly model");

    CamerasFromRays out;
    out.cameras.resize(static_cast<std::size_t>(N));
    out.reasons.resize(static_cast<std::size_t>(N));
    out.reports.resize(static_cast<std::size_t>(N));
    for (int i = 0; i < N; ++i) {
        const std::size_t at = static_cast<std::size_t>(i);
        geom::RaysToCameraOptions o = options.rays;
        if (!options.principal_points.empty())
            o.principal_point = options.principal_points[at];
        if (!options.known_K.empty()) {
            o.known_K = options.known_K[at];
            o.principal_point.reset(); // the known K carries its own
        }
        try {
            const geom::RayBundle bundle = geom::RayBundle::from_flat(
                rays.data() + at * per_view, per_view, S, image_size, image_size);
            geom::RaysToCameraResult r = geom::rays_to_camera(bundle, o);
            out.cameras[at] = r.camera;
            out.reports[at] = r.report;
        } catch (const InvalidArgument& e) {
            out.reasons[at] = e.what();
        } catch (const cv::Exception& e) { // findHomography on numerically hopeless directions
            out.reasons[at] = std::string("rays_to_camera: OpenCV: ") + e.what();
        }
    }
    return out;
}

} // namespace gcray::infer
