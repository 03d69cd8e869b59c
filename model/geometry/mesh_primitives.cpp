// Generators for sphere, box and torus meshes.
#include "model/geometry/mesh_primitives.hpp"

#include "runtime/error.hpp"

#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <string>
#include <unordered_map>

namespace gcray::geom {

TriangleMesh icosphere(int subdivisions, double radius, const Eigen::Vector3d& centre) {
    if (subdivisions < 0 || subdivisions > 9)
        throw InvalidArgument("icosphere: subdivisions " + std::to_string(subdivisions) +
                              " is outside [0, 9]");
    if (!(radius > 0.0) || !std::isfinite(radius))
        throw InvalidArgument("icosphere: radius must be positive");
    const double phi = 0.5 * (1.0 + std::sqrt(5.0));
    TriangleMesh mesh;
    mesh.vertices = {{-1, phi, 0}, {1, phi, 0}, {-1, -phi, 0}, {1, -phi, 0},
                     {0, -1, phi}, {0, 1, phi}, {0, -1, -phi}, {0, 1, -phi},
                     {phi, 0, -1}, {phi, 0, 1}, {-phi, 0, -1}, {-phi, 0, 1}};
    mesh.faces = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                  {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                  {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                  {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
    for (auto& v : mesh.vertices)
        v.normalize();
    for (int s = 0; s < subdivisions; ++s) {
        // Each edge's midpoint is made once and shared by the two faces beside it.
        std::unordered_map<std::uint64_t, int> midpoint;
        auto mid = [&](int a, int b) {
            const std::uint64_t key = (static_cast<std::uint64_t>(std::min(a, b)) << 32) |
                                      static_cast<std::uint32_t>(std::max(a, b));
            auto it = midpoint.find(key);
            if (it != midpoint.end())
                return it->second;
            const int index = static_cast<int>(mesh.vertices.size());
            mesh.vertices.push_back((mesh.vertices[a] + mesh.vertices[b]).normalized());
            midpoint.emplace(key, index);
            return index;
        };
        std::vector<Eigen::Vector3i> faces;
        faces.reserve(mesh.faces.size() * 4);
        for (const auto& f : mesh.faces) {
            const int ab = mid(f[0], f[1]), bc = mid(f[1], f[2]), ca = mid(f[2], f[0]);
            faces.push_back({f[0], ab, ca});
            faces.push_back({f[1], bc, ab});
            faces.push_back({f[2], ca, bc});
            faces.push_back({ab, bc, ca});
        }
        mesh.faces.swap(faces);
    }
    for (auto& v : mesh.vertices)
        v = radius * v + centre;
    return mesh;
}

TriangleMesh uv_sphere(int stacks, int slices, double radius, const Eigen::Vector3d& centre) {
    if (stacks < 2 || slices < 3)
        throw InvalidArgument("uv_sphere: needs stacks >= 2 and slices >= 3, got " +
                              std::to_string(stacks) + " and " + std::to_string(slices));
    if (!(radius > 0.0) || !std::isfinite(radius))
        throw InvalidArgument("uv_sphere: radius must be positive");
    const double pi = 3.14159265358979323846;
    TriangleMesh mesh;
    mesh.vertices.push_back(centre + Eigen::Vector3d(0, 0, radius)); // north pole, index 0
    for (int i = 1; i < stacks; ++i) {
        const double theta = pi * i / stacks;
        for (int j = 0; j < slices; ++j) {
            const double az = 2.0 * pi * j / slices;
            mesh.vertices.push_back(
                centre + radius * Eigen::Vector3d(std::sin(theta) * std::cos(az),
                                                  std::sin(theta) * std::sin(az), std::cos(theta)));
        }
    }
    const int south = static_cast<int>(mesh.vertices.size());
    mesh.vertices.push_back(centre + Eigen::Vector3d(0, 0, -radius));
    auto ring = [&](int i, int j) { return 1 + (i - 1) * slices + (j % slices); };
    for (int j = 0; j < slices; ++j)
        mesh.faces.push_back({0, ring(1, j), ring(1, j + 1)});
    for (int i = 1; i + 1 < stacks; ++i) {
        for (int j = 0; j < slices; ++j) {
            mesh.faces.push_back({ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)});
            mesh.faces.push_back({ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)});
        }
    }
    for (int j = 0; j < slices; ++j)
        mesh.faces.push_back({south, ring(stacks - 1, j + 1), ring(stacks - 1, j)});
    return mesh;
}

TriangleMesh box_mesh(const Eigen::Vector3d& half_extents, const Eigen::Vector3d& centre) {
    if (!half_extents.allFinite() || half_extents.minCoeff() <= 0.0)
        throw InvalidArgument("box_mesh: half extents must be positive");
    TriangleMesh mesh;
    for (int k = 0; k < 8; ++k) // vertex k has coordinate signs from its bits (x: bit 0, ...)
        mesh.vertices.push_back(
            centre + half_extents.cwiseProduct(
                         Eigen::Vector3d((k & 1) ? 1 : -1, (k & 2) ? 1 : -1, (k & 4) ? 1 : -1)));
    // Two triangles per face, counter-clockwise seen from outside.
    mesh.faces = {{0, 2, 3}, {0, 3, 1}, {4, 5, 7}, {4, 7, 6}, {0, 1, 5}, {0, 5, 4},
                  {2, 6, 7}, {2, 7, 3}, {0, 4, 6}, {0, 6, 2}, {1, 3, 7}, {1, 7, 5}};
    return mesh;
}

TriangleMesh torus_mesh(double major, double minor, int nu, int nv) {
    if (nu < 3 || nv < 3)
        throw InvalidArgument("torus_mesh: needs nu >= 3 and nv >= 3, got " + std::to_string(nu) +
                              " and " + std::to_string(nv));
    if (!(minor > 0.0) || !(major > minor) || !std::isfinite(major))
        throw InvalidArgument("torus_mesh: needs 0 < minor < major");
    TriangleMesh m;
    const double two_pi = 2.0 * M_PI;
    for (int i = 0; i < nu; ++i)
        for (int j = 0; j < nv; ++j) {
            const double u = two_pi * i / nu, v = two_pi * j / nv;
            m.vertices.emplace_back((major + minor * std::cos(v)) * std::cos(u),
                                    (major + minor * std::cos(v)) * std::sin(u),
                                    minor * std::sin(v));
        }
    const auto id = [&](int i, int j) { return (i % nu) * nv + (j % nv); };
    for (int i = 0; i < nu; ++i)
        for (int j = 0; j < nv; ++j) {
            m.faces.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
            m.faces.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
        }
    return m;
}

TriangleMesh transformed(const TriangleMesh& mesh, double scale,
                         const Eigen::Vector3d& translation) {
    TriangleMesh out = mesh;
    for (auto& v : out.vertices)
        v = scale * v + translation;
    return out;
}

double signed_volume(const TriangleMesh& mesh) {
    double six_volume = 0.0;
    for (const auto& f : mesh.faces)
        six_volume += mesh.vertices[f[0]].dot(mesh.vertices[f[1]].cross(mesh.vertices[f[2]]));
    return six_volume / 6.0;
}

} // namespace gcray::geom
