// Host reference of kernels/render.cl render_sdf in double, pixel by pixel in the kernel's order.
#include "model/render/reference.hpp"

#include "model/render/reference_common.hpp"
#include "runtime/error.hpp"

#include <Eigen/Geometry>

#include <cmath>
#include <string>

namespace gcray::render {

Views render_reference(const scenes::ProceduralObject& object,
                       const std::vector<geom::Camera>& cameras, const RenderSettings& settings) {
    object.validate();
    Views v = detail::start_views(cameras, settings);
    const double bound = settings.bound_radius, eps = settings.hit_epsilon;
    const double h = settings.normal_epsilon;
    const Eigen::Vector3d k[4] = {{1, -1, -1}, {-1, -1, 1}, {-1, 1, -1}, {1, 1, 1}};
    for (int c = 0; c < v.count; ++c)
        for (int j = 0; j < v.height; ++j)
            for (int i = 0; i < v.width; ++i) {
                const PixelRay r =
                    pixel_ray(cameras[static_cast<std::size_t>(c)], i + 0.5, j + 0.5);
                bool hit = false;
                double t = 0;
                const double b = r.origin.dot(r.direction);
                const double disc = b * b - (r.origin.squaredNorm() - bound * bound);
                if (disc > 0) {
                    const double s = std::sqrt(disc), t_exit = -b + s;
                    t = std::max(-b - s, 0.0);
                    for (int step = 0; step < settings.max_steps && t <= t_exit; ++step) {
                        const double d = object.evaluate(r.origin + t * r.direction);
                        if (d < eps) {
                            hit = true;
                            break;
                        }
                        t += d;
                    }
                }
                Eigen::Vector3d n = Eigen::Vector3d::Zero(), albedo = Eigen::Vector3d::Zero();
                if (hit) {
                    const Eigen::Vector3d x = r.origin + t * r.direction;
                    Eigen::Vector3d grad = Eigen::Vector3d::Zero();
                    for (const Eigen::Vector3d& kk : k)
                        grad += kk * object.evaluate(x + h * kk);
                    if (grad.norm() > 0)
                        n = grad.normalized();
                    albedo = object.albedo(x);
                }
                detail::store_pixel(v, v.index(c, i, j), hit, t * r.z_per_t, n, albedo,
                                    settings.lighting);
            }
    return v;
}

} // namespace gcray::render
