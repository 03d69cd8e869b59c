// Seeded training scenes (DESIGN.md sections 6 and 7): from one seed a procedural object, a rig
// of cameras, the views rendered at render_size and cut by the one input path (model/data/crop),
// the patch-centre hit distances of the cropped cameras (exact, from the analytic surface) and a
// pool of SDF samples near the surface. Everything is kept in the object's own (world) frame:
// the normalised frame of DESIGN.md section 4 depends on which view comes first, so each view
// subset is normalised when it is drawn (model/data/example.hpp). The same seed gives the same
// scene.
#pragma once

#include "model/data/crop.hpp"
#include "model/geometry/camera.hpp"
#include "model/render/renderer.hpp"
#include "model/render/views.hpp"
#include "model/scenes/camera_sampling.hpp"
#include "model/scenes/procedural.hpp"

#include <Eigen/Core>

#include <cstdint>
#include <vector>

namespace gcray::data {

// The version of what a seed renders: bump it whenever objects, textures, lighting, cameras or
// the crop change, so that pre-rendered data made before (io/training_shards.hpp) is refused
// instead of silently mixing two generators.
constexpr int kSceneGeneratorVersion = 3;

struct SceneSourceOptions {
    int min_views = 2, max_views = 8; // N is uniform in [min_views, max_views] per seed
    int image_size = 64;              // the model's square input (the crop's out_size)
    int patch = 8;                    // rays at the centres of patch x patch pixel cells
    int render_size = 128;            // square renders, cropped down to image_size
    double crop_margin = 0.15;        // CropSettings::margin
    int near_samples = 1536;          // SDF samples within near_band of the surface (world)
    double near_band = 0.05;          // world units (the object fits the unit sphere)
    bool solid_textures = true;       // false: every object one uniform albedo (a study arm)
    render::RenderSettings render;    // its light's direction, ambient and diffuse vary per scene
                                      // (scenes::with_scene_lighting); the background is kept
    scenes::CameraRanges cameras;

    // Throws InvalidArgument naming the field for unusable values.
    void validate() const;
    CropSettings crop() const;
};

// One scene in the object's frame. Views are in rig order; all arrays are view-major.
struct TrainingScene {
    std::uint64_t seed = 0;
    int views = 0, image_size = 0, patch = 0;
    scenes::ProceduralObject object;   // inside the unit sphere
    std::vector<geom::Camera> cameras; // [views] the cropped cameras (image_size^2), world frame
    std::vector<CropBox> boxes;        // [views] the crop of each render_size render
    // 8-bit, as users' photos are: [views, I, I, 3] RGB and [views, I, I] mask (0..255).
    std::vector<std::uint8_t> rgb, mask;
    std::vector<float> hits;           // [views, S*S] camera-centre distance of each patch-centre
                                       // ray's first hit; < 0 for a miss
    std::vector<float> near_points;    // [near, 3] within near_band of the surface, world frame
    std::vector<float> near_distances; // [near] the CSG distance there

    int rays_per_view() const { return (image_size / patch) * (image_size / patch); }
    // Throws InvalidArgument naming `what` and the field when sizes disagree.
    void check(const char* what) const;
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
    const SceneSourceOptions& options() const { return options_; }

  private:
    SceneSourceOptions options_;
    render::Renderer renderer_;
};

} // namespace gcray::data
