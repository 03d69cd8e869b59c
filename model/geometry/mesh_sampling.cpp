// Area-weighted surface sampling of triangle meshes.
#include "model/geometry/mesh_sampling.hpp"

#include "model/scenes/random.hpp"
#include "runtime/error.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <string>

namespace gcray::geom {

void check_mesh(const TriangleMesh& mesh, const char* what) {
    const std::string prefix = std::string(what) + ": ";
    if (mesh.faces.empty())
        throw InvalidArgument(prefix + "the mesh has no faces");
    const auto n = static_cast<int>(mesh.vertices.size());
    for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
        if (!mesh.vertices[i].allFinite())
            throw InvalidArgument(prefix + "vertex " + std::to_string(i) + " is not finite");
    }
    for (std::size_t i = 0; i < mesh.faces.size(); ++i) {
        const auto& f = mesh.faces[i];
        if (f.minCoeff() < 0 || f.maxCoeff() >= n)
            throw InvalidArgument(prefix + "face " + std::to_string(i) +
                                  " refers to a vertex outside [0, " + std::to_string(n) + ")");
    }
    if (!(surface_area(mesh) > 0.0))
        throw InvalidArgument(prefix + "the mesh has zero surface area");
}

double surface_area(const TriangleMesh& mesh) {
    double area = 0.0;
    for (const auto& f : mesh.faces) {
        const Eigen::Vector3d& a = mesh.vertices[f[0]];
        area += 0.5 * (mesh.vertices[f[1]] - a).cross(mesh.vertices[f[2]] - a).norm();
    }
    return area;
}

SurfaceSamples sample_surface(const TriangleMesh& mesh, std::size_t count, std::uint64_t seed) {
    check_mesh(mesh, "sample_surface");
    // Cumulative face areas; a uniform draw over the total picks a face by binary search.
    std::vector<double> cumulative(mesh.faces.size());
    std::vector<Eigen::Vector3d> face_normals(mesh.faces.size(), Eigen::Vector3d::Zero());
    double total = 0.0;
    for (std::size_t i = 0; i < mesh.faces.size(); ++i) {
        const auto& f = mesh.faces[i];
        const Eigen::Vector3d& a = mesh.vertices[f[0]];
        const Eigen::Vector3d n = (mesh.vertices[f[1]] - a).cross(mesh.vertices[f[2]] - a);
        const double twice_area = n.norm();
        if (twice_area > 0.0)
            face_normals[i] = n / twice_area;
        total += 0.5 * twice_area;
        cumulative[i] = total;
    }
    scenes::SplitMix64 rng(seed);
    SurfaceSamples samples;
    samples.points.reserve(count);
    samples.normals.reserve(count);
    for (std::size_t k = 0; k < count; ++k) {
        const double pick = rng.uniform() * total;
        // upper_bound skips faces whose cumulative sum does not grow (zero area); a draw that
        // rounds up to the total takes the last face of positive area.
        auto it = std::upper_bound(cumulative.begin(), cumulative.end(), pick);
        if (it == cumulative.end())
            it = std::lower_bound(cumulative.begin(), cumulative.end(), total);
        const auto face = static_cast<std::size_t>(it - cumulative.begin());
        const auto& f = mesh.faces[face];
        // Uniform in the triangle: sqrt of one draw spreads the mass evenly from the vertex.
        const double r1 = std::sqrt(rng.uniform()), r2 = rng.uniform();
        const Eigen::Vector3d p = (1.0 - r1) * mesh.vertices[f[0]] +
                                  r1 * (1.0 - r2) * mesh.vertices[f[1]] +
                                  r1 * r2 * mesh.vertices[f[2]];
        samples.points.push_back(p);
        samples.normals.push_back(face_normals[face]);
    }
    return samples;
}

} // namespace gcray::geom
