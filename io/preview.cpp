// The preview picture (preview.hpp): the mesh through the OpenCL renderer, frusta and the strip
// drawn with OpenCV.
#include "io/preview.hpp"

#include "model/render/device_mesh.hpp"
#include "model/render/renderer.hpp"
#include "runtime/error.hpp"

#include <Eigen/LU>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <string>

namespace gcray::io {

namespace {

constexpr double kPi = 3.14159265358979323846;

const cv::Scalar kFirst(255, 140, 0), kOther(40, 120, 255), kMissing(200, 40, 40); // RGB

// A viewpoint behind and above the cameras' mean centre, far enough that every camera centre and
// the object fall inside the field of view; image-up follows the first recovered camera's.
geom::Camera overview_camera(const std::vector<std::optional<geom::Camera>>& cameras,
                             const PreviewSettings& s) {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero(), up = -Eigen::Vector3d::UnitY();
    double reach = 0.6; // the object lies within ~0.5 of the origin in the normalised frame
    int count = 0;
    for (const auto& c : cameras)
        if (c) {
            if (count == 0)
                up = -c->R.row(1).transpose(); // the first camera's image-up in the world
            mean += c->centre();
            reach = std::max(reach, c->centre().norm());
            ++count;
        }
    // Cameras all round the object average to about nothing: then look from camera 0's side.
    Eigen::Vector3d dir = count > 0 ? Eigen::Vector3d(mean / count) : Eigen::Vector3d(0, 0, -1);
    if (dir.norm() < 0.2 * reach)
        dir = Eigen::Vector3d(0, 0, -1); // the normalised frame's camera 0 centre
    dir = (dir.normalized() + 0.6 * up.normalized()).normalized();
    const double fov = 45.0 * kPi / 180.0;
    // The sphere of radius `reach` about the origin (cameras and object) just fits the view.
    const double distance = 1.1 * reach / std::sin(0.5 * fov);
    return geom::Camera::look_at(distance * dir, Eigen::Vector3d::Zero(), up, fov, s.width,
                                 s.height);
}

cv::Point to_point(const Eigen::Vector2d& p) {
    return {static_cast<int>(std::lround(p.x())), static_cast<int>(std::lround(p.y()))};
}

// The frustum of `c` as lines in the overview: centre to the four image corners at a depth of
// `size` (world units), and the corners' rectangle. Parts behind the overview camera are skipped.
void draw_frustum(cv::Mat& canvas, const geom::Camera& view, const geom::Camera& c, double size,
                  const cv::Scalar& colour, const std::string& label) {
    const Eigen::Vector3d centre = c.centre();
    const Eigen::Matrix3d Kinv = c.K.inverse();
    const double w = c.width, h = c.height;
    const Eigen::Vector2d px[4] = {{0, 0}, {w, 0}, {w, h}, {0, h}};
    Eigen::Vector3d corner[4];
    for (int k = 0; k < 4; ++k) {
        const Eigen::Vector3d cam = Kinv * Eigen::Vector3d(px[k].x(), px[k].y(), 1.0);
        corner[k] = centre + c.R.transpose() * (cam / cam.z() * size);
    }
    const auto visible = [&](const Eigen::Vector3d& x) { return view.depth(x) > 1e-3; };
    const auto line = [&](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
        if (visible(a) && visible(b))
            cv::line(canvas, to_point(view.project(a)), to_point(view.project(b)), colour, 2,
                     cv::LINE_AA);
    };
    for (int k = 0; k < 4; ++k) {
        line(centre, corner[k]);
        line(corner[k], corner[(k + 1) % 4]);
    }
    if (visible(centre))
        cv::putText(canvas, label, to_point(view.project(centre)) + cv::Point(4, -4),
                    cv::FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv::LINE_AA);
}

} // namespace

Image preview_picture(Context& ctx, const geom::TriangleMesh& mesh,
                      const std::vector<std::optional<geom::Camera>>& cameras,
                      const std::vector<std::vector<float>>& crops, const PreviewSettings& s) {
    if (cameras.size() != crops.size())
        throw InvalidArgument("preview_picture: " + std::to_string(cameras.size()) +
                              " cameras for " + std::to_string(crops.size()) + " crops");
    if (s.width < 16 || s.height < 16 || s.thumbnail < 8)
        throw InvalidArgument("preview_picture: the picture is too small");
    const geom::Camera view = overview_camera(cameras, s);
    const int strip = crops.empty() ? 0 : s.thumbnail + 8;
    cv::Mat canvas(s.height + strip, s.width, CV_8UC3, cv::Scalar(235, 235, 235));

    if (!mesh.empty()) {
        render::RenderSettings rs;
        rs.lighting.to_light =
            (view.centre().normalized() - view.R.row(1).transpose()).normalized();
        rs.lighting.background = {235.0 / 255.0, 235.0 / 255.0, 235.0 / 255.0};
        const render::DeviceMesh device_mesh(ctx, mesh);
        render::Renderer renderer(ctx);
        const render::Views v = renderer.render(device_mesh, {view}, rs);
        for (int j = 0; j < s.height; ++j)
            for (int i = 0; i < s.width; ++i) {
                const std::size_t p = v.index(0, i, j);
                cv::Vec3b& px = canvas.at<cv::Vec3b>(j, i);
                for (int ch = 0; ch < 3; ++ch)
                    px[ch] = cv::saturate_cast<std::uint8_t>(255.0f * v.rgb[3 * p + ch]);
            }
    } else {
        cv::putText(canvas, "no surface (the SDF does not cross zero)", {12, 24},
                    cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(90, 90, 90), 1, cv::LINE_AA);
    }

    double spread = 0.0; // frusta sized to the rig
    for (const auto& c : cameras)
        if (c)
            spread = std::max(spread, c->centre().norm());
    for (std::size_t i = 0; i < cameras.size(); ++i)
        if (cameras[i])
            draw_frustum(canvas, view, *cameras[i], 0.18 * std::max(spread, 0.5),
                         i == 0 ? kFirst : kOther, std::to_string(i));

    for (std::size_t i = 0; i < crops.size(); ++i) {
        const std::size_t side = static_cast<std::size_t>(
            std::lround(std::sqrt(static_cast<double>(crops[i].size()) / 3.0)));
        if (side == 0 || side * side * 3 != crops[i].size())
            throw InvalidArgument("preview_picture: crop " + std::to_string(i) +
                                  " is not a square RGB image");
        cv::Mat crop(static_cast<int>(side), static_cast<int>(side), CV_8UC3);
        for (std::size_t k = 0; k < side * side; ++k)
            for (int ch = 0; ch < 3; ++ch)
                crop.data[3 * k + static_cast<std::size_t>(ch)] =
                    cv::saturate_cast<std::uint8_t>(255.0f * crops[i][3 * k + ch]);
        const int x = 4 + static_cast<int>(i) * (s.thumbnail + 4);
        if (x + s.thumbnail > s.width)
            break; // more inputs than fit in one row: the rest are left out of the strip
        const cv::Rect at(x, s.height + 4, s.thumbnail, s.thumbnail);
        cv::Mat cell = canvas(at); // a view: resize writes into the canvas
        cv::resize(crop, cell, at.size(), 0, 0, cv::INTER_NEAREST);
        const cv::Scalar colour = !cameras[i] ? kMissing : i == 0 ? kFirst : kOther;
        cv::rectangle(canvas, at, colour, 2);
        if (!cameras[i])
            cv::line(canvas, at.tl(), at.br(), kMissing, 2, cv::LINE_AA);
        cv::putText(canvas, std::to_string(i), at.tl() + cv::Point(4, 16), cv::FONT_HERSHEY_SIMPLEX,
                    0.5, colour, 1, cv::LINE_AA);
    }

    Image out(canvas.cols, canvas.rows, 3);
    std::copy(canvas.data, canvas.data + out.data.size(), out.data.begin());
    return out;
}

} // namespace gcray::io
