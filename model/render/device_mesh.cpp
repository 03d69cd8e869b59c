// Flattening of a Bvh into the render kernel's node and triangle arrays. The Bvh's nodes are
// already depth-first with the left child next and the right child at `first`, which is the
// kernel's order, so the nodes copy over one to one; triangles follow triangle_order().
#include "model/render/device_mesh.hpp"

#include "runtime/error.hpp"

#include <Eigen/Geometry>

#include <cmath>
#include <string>

namespace gcray::render {

std::vector<Eigen::Vector3d> vertex_normals(const geom::TriangleMesh& mesh) {
    std::vector<Eigen::Vector3d> n(mesh.vertices.size(), Eigen::Vector3d::Zero());
    for (const Eigen::Vector3i& f : mesh.faces) {
        const Eigen::Vector3d& a = mesh.vertices[static_cast<std::size_t>(f[0])];
        const Eigen::Vector3d& b = mesh.vertices[static_cast<std::size_t>(f[1])];
        const Eigen::Vector3d& c = mesh.vertices[static_cast<std::size_t>(f[2])];
        const Eigen::Vector3d area_normal = (b - a).cross(c - a); // |.| = twice the area
        for (int k = 0; k < 3; ++k)
            n[static_cast<std::size_t>(f[k])] += area_normal;
    }
    for (Eigen::Vector3d& v : n) {
        const double len = v.norm();
        v = len > 1e-300 ? Eigen::Vector3d(v / len) : Eigen::Vector3d::Zero();
    }
    return n;
}

std::array<Eigen::Vector3d, 3> corner_normals(const geom::TriangleMesh& mesh,
                                              const std::vector<Eigen::Vector3d>& vnormals,
                                              int face) {
    const Eigen::Vector3i& f = mesh.faces[static_cast<std::size_t>(face)];
    const Eigen::Vector3d& a = mesh.vertices[static_cast<std::size_t>(f[0])];
    const Eigen::Vector3d face_normal =
        (mesh.vertices[static_cast<std::size_t>(f[1])] - a)
            .cross(mesh.vertices[static_cast<std::size_t>(f[2])] - a)
            .normalized();
    std::array<Eigen::Vector3d, 3> out;
    for (int k = 0; k < 3; ++k) {
        const Eigen::Vector3d& v = vnormals[static_cast<std::size_t>(f[k])];
        out[static_cast<std::size_t>(k)] = v.squaredNorm() > 0 ? v : face_normal;
    }
    return out;
}

FlatMesh flatten(const geom::TriangleMesh& mesh, const geom::Bvh& bvh) {
    geom::validate_mesh(mesh, "render mesh");
    if (bvh.face_count() != static_cast<int>(mesh.faces.size()))
        throw InvalidArgument("render mesh: the BVH holds " + std::to_string(bvh.face_count()) +
                              " triangles but the mesh has " + std::to_string(mesh.faces.size()) +
                              " (build the BVH over this mesh)");
    if (bvh.depth() > ops::render_max_bvh_depth)
        throw InvalidArgument("render mesh: BVH depth " + std::to_string(bvh.depth()) +
                              " exceeds the render kernel's traversal stack of " +
                              std::to_string(ops::render_max_bvh_depth));
    FlatMesh flat;
    const auto& nodes = bvh.nodes();
    flat.nodes = static_cast<int>(nodes.size());
    flat.slots = bvh.face_count();
    flat.depth = bvh.depth();
    flat.boxes.assign(8 * nodes.size(), 0.f);
    flat.refs.assign(2 * nodes.size(), 0);
    for (std::size_t k = 0; k < nodes.size(); ++k) {
        // Rounded outwards so the float box still contains every float triangle corner.
        for (int a = 0; a < 3; ++a) {
            const auto lo = static_cast<float>(nodes[k].lo[a]);
            const auto hi = static_cast<float>(nodes[k].hi[a]);
            flat.boxes[8 * k + static_cast<std::size_t>(a)] =
                static_cast<double>(lo) > nodes[k].lo[a] ? std::nextafter(lo, -HUGE_VALF) : lo;
            flat.boxes[8 * k + 4 + static_cast<std::size_t>(a)] =
                static_cast<double>(hi) < nodes[k].hi[a] ? std::nextafter(hi, HUGE_VALF) : hi;
        }
        flat.refs[2 * k] = nodes[k].first;
        flat.refs[2 * k + 1] = nodes[k].count;
    }
    const std::vector<Eigen::Vector3d> vn = vertex_normals(mesh);
    const auto slots = static_cast<std::size_t>(flat.slots);
    flat.tris.assign(12 * slots, 0.f);
    flat.vnormals.assign(12 * slots, 0.f);
    for (std::size_t s = 0; s < slots; ++s) {
        const int face = bvh.triangle_order()[s];
        const Eigen::Vector3d& a = bvh.corner(static_cast<int>(s), 0);
        const Eigen::Vector3d e1 = bvh.corner(static_cast<int>(s), 1) - a;
        const Eigen::Vector3d e2 = bvh.corner(static_cast<int>(s), 2) - a;
        const std::array<Eigen::Vector3d, 3> cn = corner_normals(mesh, vn, face);
        for (int k = 0; k < 3; ++k) {
            const auto kk = static_cast<std::size_t>(k);
            flat.tris[12 * s + kk] = static_cast<float>(a[k]);
            flat.tris[12 * s + 4 + kk] = static_cast<float>(e1[k]);
            flat.tris[12 * s + 8 + kk] = static_cast<float>(e2[k]);
            for (std::size_t c = 0; c < 3; ++c)
                flat.vnormals[12 * s + 4 * c + kk] = static_cast<float>(cn[c][k]);
        }
    }
    return flat;
}

DeviceMesh::DeviceMesh(Context& ctx, const geom::TriangleMesh& mesh, const geom::Bvh& bvh) {
    upload(ctx, flatten(mesh, bvh));
}

DeviceMesh::DeviceMesh(Context& ctx, const geom::TriangleMesh& mesh) {
    geom::validate_mesh(mesh, "render mesh");
    upload(ctx, flatten(mesh, geom::Bvh(mesh)));
}

void DeviceMesh::upload(Context& ctx, const FlatMesh& flat) {
    buffers_.nodes = flat.nodes;
    buffers_.slots = flat.slots;
    buffers_.depth = flat.depth;
    buffers_.boxes = ctx.tensor({flat.nodes, 8}, DType::f32, "render.boxes");
    buffers_.refs = ctx.tensor({flat.nodes, 2}, DType::i32, "render.refs");
    buffers_.tris = ctx.tensor({flat.slots, 12}, DType::f32, "render.tris");
    buffers_.vnormals = ctx.tensor({flat.slots, 12}, DType::f32, "render.vnormals");
    ctx.write(buffers_.boxes, flat.boxes);
    ctx.write(buffers_.refs, flat.refs);
    ctx.write(buffers_.tris, flat.tris);
    ctx.write(buffers_.vnormals, flat.vnormals);
}

} // namespace gcray::render
