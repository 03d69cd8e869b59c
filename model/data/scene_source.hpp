// On-the-fly training scenes (DESIGN.md sections 6 and 7): from one seed, a procedural object, a
// rig of N cameras (N drawn from the seed), the rendered views (left on the device, host copies on
// request), the ground-truth neural bundle rays and SDF samples, all in the normalised frame of
// section 4 (camera 0 at R = I, t = (0, 0, 1)). The same seed gives the same scene.
#pragma once

#include "model/geometry/camera.hpp"
#include "model/geometry/normalize.hpp"
#include "model/geometry/rays.hpp"
#include "model/render/renderer.hpp"
#include "model/render/views.hpp"
#include "model/scenes/camera_sampling.hpp"
#include "model/scenes/procedural.hpp"

#include <cstdint>
#include <vector>

namespace gcray::data {

struct SceneSourceOptions {
    int min_views = 2, max_views = 8; // N is uniform in [min_views, max_views] per seed
    int image_size = 64;              // square images
    int patch = 8;                    // rays at the centres of patch x patch pixel cells
    int near_samples = 1024;          // SDF samples within near_band of the surface
    double near_band = 0.05;          // world units (the object fits the unit sphere)
    int uniform_samples = 1024;       // SDF samples uniform in the cube [-cube_bound, cube_bound]^3
    double cube_bound = 1.0;          // of the normalised frame (the triplane's cube)
    bool host_images = false;         // also copy the rendered views to the host
    render::RenderSettings render;    // its light's direction, ambient and diffuse vary per scene
                                      // (scenes::with_scene_lighting); the background is kept
    scenes::CameraRanges cameras;

    // Throws InvalidArgument naming the field for unusable values.
    void validate() const;
};

struct TrainingScene {
    std::uint64_t seed = 0;
    int views = 0;
    scenes::ProceduralObject object;         // in its own (world) frame, inside the unit sphere
    geom::SimilarityTransform to_normalized; // world -> normalised frame
    std::vector<geom::Camera> cameras;       // [views], normalised frame
    std::vector<geom::RayBundle> rays;       // [views], normalised frame, S x S each
    std::vector<float> rays_flat;            // [views, S*S, 7]: (v, m, d) per ray
    std::vector<float> ray_mask;             // [views, S*S]: 1 foreground, 0 background
    // SDF samples in the normalised frame: the near-surface ones first, then the uniform ones.
    std::vector<float> sdf_points;    // [near + uniform, 3]
    std::vector<float> sdf_distances; // [near + uniform]: the CSG distance times the frame's scale
    render::Views host_views;         // filled only with SceneSourceOptions::host_images
};

// Seeds of the parts of a scene, shared with `gcray render` so that a scene written to disk from
// seed k has the object and cameras of SceneSource's scene k: the object is
// ProceduralObject::generate(seed) itself.
std::uint64_t rig_seed(std::uint64_t scene_seed);
int view_count(std::uint64_t scene_seed, int min_views, int max_views);

// Distance along the unit direction from origin to the first hit of the object's surface, by
// sphere tracing the analytic CSG distance in double precision: the march stops once the distance
// is below `epsilon`. Because the CSG distance is Lipschitz 1 and the march starts outside, no
// step crosses the surface, so at the returned point 0 <= sdf < epsilon. +inf for no hit (the ray
// misses the sphere of `bound_radius`, leaves it, or takes more than max_steps).
double trace_surface(const scenes::ProceduralObject& object, const Eigen::Vector3d& origin,
                     const Eigen::Vector3d& direction, double epsilon = 1e-9,
                     double bound_radius = 1.05, int max_steps = 4096);

class SceneSource {
  public:
    SceneSource(Context& ctx, SceneSourceOptions options = {});

    // The scene of `seed`, with N = view_count(seed, ...) views or `views` when given (>= 2).
    TrainingScene generate(std::uint64_t seed);
    TrainingScene generate(std::uint64_t seed, int views);

    // The rendered views of the last generated scene on the device (views, height, width as in
    // render::Views); overwritten by the next generate().
    const ops::RenderTargets& device_views() const;
    const SceneSourceOptions& options() const { return options_; }

  private:
    Context& ctx_;
    SceneSourceOptions options_;
    render::Renderer renderer_;
    ops::RenderTargets last_; // exact-size views of the renderer's targets
    bool has_last_ = false;
};

} // namespace gcray::data
