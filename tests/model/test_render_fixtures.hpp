// Shared by the renderer tests: simple scenes, cameras and comparisons of rendered views.
#pragma once

#include "model/geometry/camera.hpp"
#include "model/render/views.hpp"
#include "model/scenes/procedural.hpp"
#include "tests/model/geometry_fixtures.hpp"

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <random>
#include <vector>

namespace gcray::render::testing {

inline scenes::ProceduralObject sphere_object(double radius) {
    scenes::ProceduralObject o;
    scenes::Part p;
    p.primitive = scenes::Primitive::sphere(radius);
    o.parts.push_back(p);
    o.colour_a = Eigen::Vector3d(0.9, 0.5, 0.2);
    return o;
}

inline std::vector<geom::Camera> random_cameras(int count, int size, unsigned seed) {
    std::mt19937_64 rng(seed);
    std::vector<geom::Camera> cams;
    for (int i = 0; i < count; ++i)
        cams.push_back(geom::testing::random_camera(rng, size));
    return cams;
}

// Per-pixel agreement of two renders of the same cameras.
struct Diff {
    int mask_mismatches = 0;   // pixels hit in one render only
    int both_hit = 0;          // pixels hit in both
    double max_depth = 0;      // over pixels hit in both
    double max_normal_deg = 0; // angle between normals, over pixels hit in both
    double max_rgb = 0;        // over all pixels
    std::vector<double> depth_errors, normal_errors_deg, rgb_errors;

    // The q-quantile (0..1) of a list of errors (0 for an empty list).
    static double quantile(std::vector<double> v, double q) {
        if (v.empty())
            return 0;
        std::sort(v.begin(), v.end());
        return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
    }
};

inline Diff compare(const Views& a, const Views& b) {
    Diff d;
    for (std::size_t g = 0; g < a.pixels(); ++g) {
        double rgb = 0;
        for (std::size_t k = 0; k < 3; ++k)
            rgb =
                std::max(rgb, std::fabs(static_cast<double>(a.rgb[3 * g + k]) - b.rgb[3 * g + k]));
        if ((a.mask[g] > 0.5f) != (b.mask[g] > 0.5f)) {
            ++d.mask_mismatches;
            continue;
        }
        d.rgb_errors.push_back(rgb);
        d.max_rgb = std::max(d.max_rgb, rgb);
        if (a.mask[g] < 0.5f)
            continue;
        ++d.both_hit;
        const double dz = std::fabs(static_cast<double>(a.depth[g]) - b.depth[g]);
        Eigen::Vector3d na, nb;
        for (int k = 0; k < 3; ++k) {
            na[k] = a.normal[3 * g + static_cast<std::size_t>(k)];
            nb[k] = b.normal[3 * g + static_cast<std::size_t>(k)];
        }
        const double cosine = std::clamp(na.normalized().dot(nb.normalized()), -1.0, 1.0);
        const double deg = std::acos(cosine) * 180.0 / geom::testing::kPi;
        d.depth_errors.push_back(dz);
        d.normal_errors_deg.push_back(deg);
        d.max_depth = std::max(d.max_depth, dz);
        d.max_normal_deg = std::max(d.max_normal_deg, deg);
    }
    return d;
}

// True when pixel g's mask differs from one of its 4-neighbours in `v` (a silhouette pixel).
inline bool on_silhouette(const Views& v, int view, int i, int j) {
    const bool m = v.mask[v.index(view, i, j)] > 0.5f;
    const int di[4] = {1, -1, 0, 0}, dj[4] = {0, 0, 1, -1};
    for (int k = 0; k < 4; ++k) {
        const int ii = i + di[k], jj = j + dj[k];
        if (ii < 0 || jj < 0 || ii >= v.width || jj >= v.height)
            continue;
        if ((v.mask[v.index(view, ii, jj)] > 0.5f) != m)
            return true;
    }
    return false;
}

} // namespace gcray::render::testing
