// One training example from a scene and an ordered subset of its views (DESIGN.md sections 4
// and 6): the subset's normalised frame (its first view at R = I, t = (0, 0, 1), the object
// centre at the origin), the views' images in the model's range, the GT rays and foreground
// mask in that frame, and SDF / eikonal sample points with their distances in that frame; then
// B examples, timesteps and noise packed into the network's HostBatch.
#pragma once

#include "model/data/scene_source.hpp"
#include "model/geometry/normalize.hpp"
#include "model/net/batch.hpp"
#include "model/scenes/random.hpp"

#include <vector>

namespace gcray::data {

struct ExampleOptions {
    int sdf_near = 768;       // L_sdf samples from the scene's near-surface pool
    int sdf_uniform = 256;    // L_sdf samples uniform in the cube [-cube_bound, cube_bound]^3
    int eik_near = 128;       // L_eik points: near-surface pool points, jittered
    int eik_uniform = 128;    // L_eik points uniform in the cube
    double cube_bound = 1.5;  // of the normalised frame: the triplane's (config triplane.bound)
    double eik_jitter = 0.02; // normalised units, uniform per axis

    int sdf_points() const { return sdf_near + sdf_uniform; }
    int eik_points() const { return eik_near + eik_uniform; }
    void validate() const;
};

struct Example {
    int views = 0;
    std::vector<int> view_ids;               // the subset, in order
    geom::SimilarityTransform to_normalized; // world -> the subset's normalised frame
    std::vector<geom::Camera> cameras;       // [N] normalised (GT for the metrics)
    std::vector<float> images;               // [N, I, I, 3] in [-1, 1]
    std::vector<float> rays;                 // [N S^2, 7]
    std::vector<float> fg;                   // [N S^2]
    std::vector<float> sdf_points;           // [Q, 3]
    std::vector<float> sdf_values;           // [Q]
    std::vector<float> eik_points;           // [E, 3]
};

// Throws InvalidArgument for an empty or out-of-range subset, a repeated view, or a scene whose
// near pool is empty while options ask for near samples. Draws from `rng` (pool indices,
// uniform points, jitter) in a fixed order.
Example make_example(const TrainingScene& scene, const std::vector<int>& views,
                     const ExampleOptions& options, scenes::SplitMix64& rng);

// `count` distinct views of `num_views` in random order (a partial Fisher-Yates shuffle).
std::vector<int> random_views(int num_views, int count, scenes::SplitMix64& rng);

// B examples of the same N with their timesteps [B] and noise [B M, 7] as one batch.
net::HostBatch pack_batch(const std::vector<Example>& examples, const std::vector<int>& t,
                          const std::vector<float>& noise, const net::ModelConfig& config);

} // namespace gcray::data
