// Settings checks, the camera layout of the render kernels and the shared shading formula.
#include "model/render/views.hpp"

#include "runtime/error.hpp"
#include "runtime/ops/render.hpp"

#include <Eigen/LU>

#include <cmath>
#include <string>

namespace gcray::render {
namespace {

void require(bool ok, const std::string& what) {
    if (!ok)
        throw InvalidArgument("render settings: " + what);
}

} // namespace

void RenderSettings::validate() const {
    require(lighting.to_light.allFinite() && lighting.to_light.norm() > 1e-12,
            "lighting.to_light must be a finite non-zero vector");
    require(std::isfinite(lighting.ambient) && std::isfinite(lighting.diffuse) &&
                lighting.ambient >= 0 && lighting.diffuse >= 0,
            "lighting.ambient and lighting.diffuse must be finite and >= 0");
    require(lighting.background.allFinite(), "lighting.background must be finite");
    require(max_steps >= 1, "max_steps must be >= 1, got " + std::to_string(max_steps));
    require(std::isfinite(hit_epsilon) && hit_epsilon > 0, "hit_epsilon must be positive");
    require(std::isfinite(normal_epsilon) && normal_epsilon > 0, "normal_epsilon must be positive");
    require(std::isfinite(bound_radius) && bound_radius > 0, "bound_radius must be positive");
    require(mesh_albedo.allFinite(), "mesh_albedo must be finite");
    if (mesh_texture) {
        try {
            mesh_texture->validate();
        } catch (const InvalidArgument& e) {
            require(false, std::string("mesh_texture: ") + e.what());
        }
    }
}

scenes::SolidTexture RenderSettings::mesh_surface() const {
    return mesh_texture ? *mesh_texture : scenes::SolidTexture::uniform(mesh_albedo);
}

void Views::resize(int views, int w, int h) {
    count = views;
    width = w;
    height = h;
    rgb.assign(3 * pixels(), 0.f);
    mask.assign(pixels(), 0.f);
    depth.assign(pixels(), 0.f);
    normal.assign(3 * pixels(), 0.f);
}

std::vector<float> pack_cameras(const std::vector<geom::Camera>& cameras) {
    if (cameras.empty())
        throw InvalidArgument("render: no cameras given");
    const int w = cameras[0].width, h = cameras[0].height;
    std::vector<float> out(cameras.size() * ops::render_camera_floats, 0.f);
    for (std::size_t c = 0; c < cameras.size(); ++c) {
        const geom::Camera& cam = cameras[c];
        const std::string which = "render: camera " + std::to_string(c);
        if (cam.width < 1 || cam.height < 1)
            throw InvalidArgument(which + " has image size " + std::to_string(cam.width) + "x" +
                                  std::to_string(cam.height));
        if (cam.width != w || cam.height != h)
            throw InvalidArgument(which + " is " + std::to_string(cam.width) + "x" +
                                  std::to_string(cam.height) + " but camera 0 is " +
                                  std::to_string(w) + "x" + std::to_string(h) +
                                  " (one launch renders one image size)");
        if (!cam.R.allFinite() || !cam.t.allFinite() || !cam.K.allFinite())
            throw InvalidArgument(which + " has non-finite R, t or K");
        if ((cam.R.transpose() * cam.R - Eigen::Matrix3d::Identity()).norm() > 1e-6 ||
            cam.R.determinant() < 0)
            throw InvalidArgument(which + ": R is not a rotation");
        if (std::fabs(cam.K.determinant()) < 1e-12)
            throw InvalidArgument(which + ": K is singular");
        const Eigen::Matrix3d M = cam.R.transpose() * cam.K.inverse();
        const Eigen::Vector3d centre = cam.centre();
        float* o = out.data() + c * ops::render_camera_floats;
        for (int k = 0; k < 3; ++k)
            o[k] = static_cast<float>(centre[k]);
        for (int r = 0; r < 3; ++r)
            for (int k = 0; k < 3; ++k)
                o[3 + 3 * r + k] = static_cast<float>(M(r, k));
        for (int k = 0; k < 3; ++k)
            o[12 + k] = static_cast<float>(cam.R(2, k));
    }
    return out;
}

PixelRay pixel_ray(const geom::Camera& camera, double u, double v) {
    const Eigen::Matrix3d M = camera.R.transpose() * camera.K.inverse();
    PixelRay r;
    r.origin = camera.centre();
    r.direction = (M * Eigen::Vector3d(u, v, 1.0)).normalized();
    r.z_per_t = camera.R.row(2).dot(r.direction);
    return r;
}

Eigen::Vector3d shade(const Eigen::Vector3d& albedo, const Eigen::Vector3d& normal,
                      const Lighting& lighting) {
    const double lambert = std::max(normal.dot(lighting.to_light.normalized()), 0.0);
    return albedo * (lighting.ambient + lighting.diffuse * lambert);
}

} // namespace gcray::render
