// Point-mesh distance: closest points from the BVH, sign from pseudonormals or from a
// hierarchical winding number over the same BVH.
#include "model/geometry/mesh_distance.hpp"

#include "runtime/error.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <thread>
#include <utility>

namespace gcray::geom {

namespace {
// Leaves of 8: the plane test rejects most of a leaf's triangles for one dot product each, so
// fewer, larger leaves (fewer box tests) measured ~5-10% faster than 4 for uniform queries.
constexpr int leaf_size = 8;
} // namespace

using Eigen::Vector3d;

namespace {

constexpr double four_pi = 4.0 * 3.14159265358979323846;

// A face counts as zero-area, here and in closest_point_on_triangle, when the sine of its
// angle at a is below 1e-7: its normal is then rounding noise.
bool zero_area(const Vector3d& a, const Vector3d& b, const Vector3d& c) {
    const Vector3d ab = b - a, ac = c - a;
    const double cross_sq = ab.cross(ac).squaredNorm();
    return !(cross_sq > 1e-300) || !(cross_sq > 1e-14 * ab.squaredNorm() * ac.squaredNorm());
}

std::uint64_t edge_key(int from, int to) {
    return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(from)) << 32) |
           static_cast<std::uint32_t>(to);
}

// Directed edges of all faces, sorted by key, with the face each came from.
std::vector<std::pair<std::uint64_t, int>> directed_edges(const TriangleMesh& mesh) {
    std::vector<std::pair<std::uint64_t, int>> edges;
    edges.reserve(3 * mesh.faces.size());
    for (std::size_t f = 0; f < mesh.faces.size(); ++f)
        for (int k = 0; k < 3; ++k)
            edges.emplace_back(edge_key(mesh.faces[f][k], mesh.faces[f][(k + 1) % 3]),
                               static_cast<int>(f));
    std::sort(edges.begin(), edges.end());
    return edges;
}

// The face holding directed edge `key`, or -1.
int face_of_edge(const std::vector<std::pair<std::uint64_t, int>>& edges, std::uint64_t key) {
    const auto it = std::lower_bound(edges.begin(), edges.end(), std::make_pair(key, -1));
    return it != edges.end() && it->first == key ? it->second : -1;
}

// Solid angle of triangle (a, b, c) seen from p, positive when p is behind it (on the side its
// counter-clockwise normal points away from): Van Oosterom & Strackee 1983.
double solid_angle(const Vector3d& p, const Vector3d& a, const Vector3d& b, const Vector3d& c) {
    const Vector3d x = a - p, y = b - p, z = c - p;
    const double lx = x.norm(), ly = y.norm(), lz = z.norm();
    const double det = x.dot(y.cross(z));
    const double den = lx * ly * lz + x.dot(y) * lz + x.dot(z) * ly + y.dot(z) * lx;
    return 2.0 * std::atan2(det, den);
}

} // namespace

bool is_closed_oriented_manifold(const TriangleMesh& mesh) {
    if (mesh.faces.empty())
        return false;
    for (const Eigen::Vector3i& f : mesh.faces)
        if (f[0] == f[1] || f[1] == f[2] || f[2] == f[0])
            return false;
    const auto edges = directed_edges(mesh);
    for (std::size_t i = 0; i < edges.size(); ++i) {
        if (i + 1 < edges.size() && edges[i].first == edges[i + 1].first)
            return false; // two faces run along the same edge in the same direction
        const std::uint64_t key = edges[i].first;
        const int from = static_cast<int>(key >> 32), to = static_cast<int>(key & 0xffffffffu);
        if (face_of_edge(edges, edge_key(to, from)) < 0)
            return false; // a boundary edge, or a neighbour with the opposite orientation
    }
    // Around each vertex the opposite edges (j -> k of face (v, j, k)) must form one cycle; two
    // cones touching at a vertex pass the edge test but form two.
    std::vector<int> start(mesh.vertices.size() + 1, 0);
    for (const Eigen::Vector3i& f : mesh.faces)
        for (int k = 0; k < 3; ++k)
            ++start[f[k] + 1];
    for (std::size_t v = 0; v < mesh.vertices.size(); ++v)
        start[v + 1] += start[v];
    std::vector<std::pair<int, int>> link(3 * mesh.faces.size());
    std::vector<int> fill(start.begin(), start.end() - 1);
    for (const Eigen::Vector3i& f : mesh.faces)
        for (int k = 0; k < 3; ++k)
            link[fill[f[k]]++] = {f[(k + 1) % 3], f[(k + 2) % 3]};
    for (std::size_t v = 0; v < mesh.vertices.size(); ++v) {
        const int begin = start[v], end = start[v + 1];
        if (begin == end)
            continue;
        int at = link[begin].second, steps = 1;
        while (at != link[begin].first) {
            int next = -1;
            for (int i = begin; i < end; ++i)
                if (link[i].first == at) {
                    next = link[i].second;
                    break;
                }
            if (next < 0 || ++steps > end - begin)
                return false;
            at = next;
        }
        if (steps != end - begin)
            return false;
    }
    return true;
}

MeshDistance::MeshDistance(const TriangleMesh& mesh, SignMethod sign)
    : bvh_(mesh, leaf_size), sign_(sign) {
    if (sign_ != SignMethod::winding_number) {
        const bool closed = is_closed_oriented_manifold(mesh);
        if (sign_ == SignMethod::pseudonormal && !closed)
            throw InvalidArgument("MeshDistance: pseudonormal signs need a closed, oriented "
                                  "2-manifold mesh (every edge shared by two faces in opposite "
                                  "directions); use SignMethod::winding_number");
        bool degenerate = false;
        for (const Eigen::Vector3i& f : mesh.faces)
            degenerate = degenerate ||
                         zero_area(mesh.vertices[f[0]], mesh.vertices[f[1]], mesh.vertices[f[2]]);
        if (sign_ == SignMethod::automatic)
            sign_ = closed && !degenerate ? SignMethod::pseudonormal : SignMethod::winding_number;
    }

    if (sign_ == SignMethod::pseudonormal) {
        const std::size_t nf = mesh.faces.size();
        faces_ = mesh.faces;
        face_normals_.assign(nf, Vector3d::Zero());
        vertex_normals_.assign(mesh.vertices.size(), Vector3d::Zero());
        for (std::size_t f = 0; f < nf; ++f) {
            const Eigen::Vector3i& idx = mesh.faces[f];
            const Vector3d& a = mesh.vertices[idx[0]];
            const Vector3d& b = mesh.vertices[idx[1]];
            const Vector3d& c = mesh.vertices[idx[2]];
            if (zero_area(a, b, c))
                continue; // contributes nothing; its edges take the neighbours' normals
            const Vector3d n = (b - a).cross(c - a).normalized();
            face_normals_[f] = n;
            const std::array<const Vector3d*, 3> v{&a, &b, &c};
            for (int k = 0; k < 3; ++k) {
                const Vector3d e1 = *v[(k + 1) % 3] - *v[k], e2 = *v[(k + 2) % 3] - *v[k];
                const double angle = std::atan2(e1.cross(e2).norm(), e1.dot(e2));
                vertex_normals_[idx[k]] += angle * n;
            }
        }
        const auto edges = directed_edges(mesh);
        edge_normals_.resize(3 * nf);
        for (std::size_t f = 0; f < nf; ++f)
            for (int k = 0; k < 3; ++k) {
                const int other =
                    face_of_edge(edges, edge_key(mesh.faces[f][(k + 1) % 3], mesh.faces[f][k]));
                edge_normals_[3 * f + k] = face_normals_[f] + face_normals_[other];
            }
    }

    // Dipole clusters, bottom-up: children always follow their parent in the node array.
    const auto& nodes = bvh_.nodes();
    clusters_.resize(nodes.size());
    std::vector<double> area(nodes.size(), 0.0);
    std::vector<double> radius(nodes.size(), 0.0);
    for (std::size_t i = nodes.size(); i-- > 0;) {
        const BvhNode& node = nodes[i];
        Cluster& cl = clusters_[i];
        cl.normal.setZero();
        cl.moment.setZero();
        if (node.leaf()) {
            Vector3d weighted = Vector3d::Zero();
            for (int s = node.first; s < node.first + node.count; ++s) {
                const Vector3d n2 = 0.5 * (bvh_.corner(s, 1) - bvh_.corner(s, 0))
                                              .cross(bvh_.corner(s, 2) - bvh_.corner(s, 0));
                const double a = n2.norm();
                weighted += a * (bvh_.corner(s, 0) + bvh_.corner(s, 1) + bvh_.corner(s, 2)) / 3.0;
                area[i] += a;
                cl.normal += n2;
            }
            cl.centre =
                area[i] > 0.0 ? Vector3d(weighted / area[i]) : Vector3d(0.5 * (node.lo + node.hi));
            for (int s = node.first; s < node.first + node.count; ++s) {
                const Vector3d n2 = 0.5 * (bvh_.corner(s, 1) - bvh_.corner(s, 0))
                                              .cross(bvh_.corner(s, 2) - bvh_.corner(s, 0));
                const Vector3d centroid =
                    (bvh_.corner(s, 0) + bvh_.corner(s, 1) + bvh_.corner(s, 2)) / 3.0;
                cl.moment += (centroid - cl.centre) * n2.transpose();
                for (int k = 0; k < 3; ++k)
                    radius[i] = std::max(radius[i], (bvh_.corner(s, k) - cl.centre).norm());
            }
        } else {
            const std::size_t l = i + 1, r = static_cast<std::size_t>(node.first);
            area[i] = area[l] + area[r];
            cl.centre =
                area[i] > 0.0
                    ? Vector3d((area[l] * clusters_[l].centre + area[r] * clusters_[r].centre) /
                               area[i])
                    : Vector3d(0.5 * (node.lo + node.hi));
            for (const std::size_t c : {l, r}) {
                cl.normal += clusters_[c].normal;
                cl.moment += clusters_[c].moment +
                             (clusters_[c].centre - cl.centre) * clusters_[c].normal.transpose();
                radius[i] =
                    std::max(radius[i], (clusters_[c].centre - cl.centre).norm() + radius[c]);
            }
        }
        cl.radius_sq = beta * beta * radius[i] * radius[i];
    }
}

double MeshDistance::unsigned_distance(const Vector3d& p) const {
    return std::sqrt(bvh_.closest_point(p).distance_sq);
}

double MeshDistance::pseudonormal_sign(const Vector3d& p, const ClosestPoint& c) const {
    const int f = c.face;
    const Eigen::Vector3i& idx = faces_[f];
    const Vector3d* n = nullptr;
    switch (c.feature) {
    case TriangleFeature::face:
        n = &face_normals_[f];
        break;
    case TriangleFeature::vertex_a:
        n = &vertex_normals_[idx[0]];
        break;
    case TriangleFeature::vertex_b:
        n = &vertex_normals_[idx[1]];
        break;
    case TriangleFeature::vertex_c:
        n = &vertex_normals_[idx[2]];
        break;
    case TriangleFeature::edge_ab:
        n = &edge_normals_[3 * f];
        break;
    case TriangleFeature::edge_bc:
        n = &edge_normals_[3 * f + 1];
        break;
    case TriangleFeature::edge_ca:
        n = &edge_normals_[3 * f + 2];
        break;
    }
    return (p - c.point).dot(*n);
}

double MeshDistance::signed_distance(const Vector3d& p) const {
    return signed_from(p, bvh_.closest_point(p));
}

double MeshDistance::signed_from(const Vector3d& p, const ClosestPoint& c) const {
    const double d = std::sqrt(c.distance_sq);
    if (d == 0.0 || c.face < 0) // on the surface, or p not finite (d is NaN)
        return d;
    const bool inside =
        sign_ == SignMethod::pseudonormal ? pseudonormal_sign(p, c) < 0.0 : winding_number(p) > 0.5;
    return inside ? -d : d;
}

double MeshDistance::winding_number(const Vector3d& p) const {
    if (!p.allFinite())
        return std::numeric_limits<double>::quiet_NaN();
    const auto& nodes = bvh_.nodes();
    std::array<int, Bvh::max_depth + 1> stack;
    int top = 0;
    stack[top++] = 0;
    double w = 0.0;
    while (top > 0) {
        const int i = stack[--top];
        const Cluster& cl = clusters_[i];
        const Vector3d d = cl.centre - p;
        const double r_sq = d.squaredNorm();
        if (r_sq > cl.radius_sq) {
            const double inv_r3 = 1.0 / (r_sq * std::sqrt(r_sq));
            w += cl.normal.dot(d) * inv_r3 +
                 (cl.moment.trace() - 3.0 * d.dot(cl.moment * d) / r_sq) * inv_r3;
            continue;
        }
        const BvhNode& node = nodes[i];
        if (node.leaf()) {
            for (int s = node.first; s < node.first + node.count; ++s)
                w += solid_angle(p, bvh_.corner(s, 0), bvh_.corner(s, 1), bvh_.corner(s, 2));
            continue;
        }
        stack[top++] = node.first;
        stack[top++] = i + 1;
    }
    return w / four_pi;
}

namespace {

// Interleaves the low 21 bits of x with two zero bits between each.
std::uint64_t spread_bits(std::uint64_t x) {
    x &= 0x1fffff;
    x = (x | x << 32) & 0x1f00000000ffffULL;
    x = (x | x << 16) & 0x1f0000ff0000ffULL;
    x = (x | x << 8) & 0x100f00f00f00f00fULL;
    x = (x | x << 4) & 0x10c30c30c30c30c3ULL;
    x = (x | x << 2) & 0x1249249249249249ULL;
    return x;
}

// Query order along a Morton curve over the mesh's box: neighbouring queries then walk the same
// nodes and triangles, which turns most cache misses into hits (1.4-1.5x on a 100k mesh).
std::vector<std::uint32_t> morton_order(const Vector3d* points, std::size_t count,
                                        const BvhNode& root) {
    const Vector3d extent = (root.hi - root.lo).cwiseMax(1e-300);
    std::vector<std::pair<std::uint64_t, std::uint32_t>> keys(count);
    for (std::size_t i = 0; i < count; ++i) {
        std::uint64_t key = 0;
        for (int a = 0; a < 3; ++a) {
            const double t = std::clamp((points[i][a] - root.lo[a]) / extent[a], 0.0, 1.0);
            // NaN coordinates sort first; they still get their own (NaN) answer.
            const auto cell = static_cast<std::uint64_t>(std::isnan(t) ? 0.0 : t * 2097151.0);
            key |= spread_bits(cell) << a;
        }
        keys[i] = {key, static_cast<std::uint32_t>(i)};
    }
    // LSD radix sort, 6 passes of 11 bits over the 63-bit keys: stable, so equal keys keep
    // their index order (the order std::sort of the pairs gives), at ~1/4 of its time, which
    // matters because the sort runs before the threads start.
    constexpr int digit_bits = 11;
    constexpr std::size_t buckets = std::size_t{1} << digit_bits;
    std::vector<std::pair<std::uint64_t, std::uint32_t>> other(count);
    for (int shift = 0; shift < 63; shift += digit_bits) {
        std::vector<std::size_t> start(buckets + 1, 0);
        for (const auto& k : keys)
            ++start[((k.first >> shift) & (buckets - 1)) + 1];
        for (std::size_t b = 0; b < buckets; ++b)
            start[b + 1] += start[b];
        for (const auto& k : keys)
            other[start[(k.first >> shift) & (buckets - 1)]++] = k;
        keys.swap(other);
    }
    std::vector<std::uint32_t> order(count);
    for (std::size_t i = 0; i < count; ++i)
        order[i] = keys[i].second;
    return order;
}

} // namespace

template <typename Finish>
void MeshDistance::batch(const Vector3d* points, std::size_t count, double* out, int threads,
                         const char* what, const Finish& finish) const {
    if (count == 0)
        return;
    if (points == nullptr || out == nullptr)
        throw InvalidArgument(std::string(what) + ": null points or output");
    if (threads < 0)
        throw InvalidArgument(std::string(what) + ": threads must be >= 0, got " +
                              std::to_string(threads));
    if (count > std::numeric_limits<std::uint32_t>::max())
        throw InvalidArgument(std::string(what) + ": at most 2^32 - 1 points per call");
    std::size_t n_threads = threads > 0 ? static_cast<std::size_t>(threads)
                                        : std::max(1u, std::thread::hardware_concurrency());
    // Below a few thousand queries, sorting and threads cost more than they save.
    n_threads = std::min(n_threads, std::max<std::size_t>(1, count / 4096));
    const std::vector<std::uint32_t> order =
        count >= 4096 ? morton_order(points, count, bvh_.nodes()[0]) : std::vector<std::uint32_t>{};
    const auto run = [&](std::size_t begin, std::size_t end) {
        if (order.empty()) {
            int hint = -1; // the previous query's closest face: an upper bound close to the answer
            for (std::size_t i = begin; i < end; ++i) {
                const ClosestPoint c = bvh_.closest_point(points[i], hint);
                hint = c.face;
                out[i] = finish(points[i], c);
            }
            return;
        }
        // Neighbours along the curve walk the tree together; the previous packet's answers seed
        // the bounds.
        constexpr int width = Bvh::packet_size;
        int hints[width];
        int hint_count = 0;
        for (std::size_t i = begin; i < end; i += width) {
            const int m = static_cast<int>(std::min<std::size_t>(width, end - i));
            Vector3d p[width];
            ClosestPoint c[width];
            for (int k = 0; k < m; ++k)
                p[k] = points[order[i + static_cast<std::size_t>(k)]];
            bvh_.closest_points(p, m, hints, hint_count, c);
            for (int k = 0; k < m; ++k) {
                out[order[i + static_cast<std::size_t>(k)]] = finish(p[k], c[k]);
                hints[k] = c[k].face;
            }
            hint_count = m;
        }
    };
    if (n_threads == 1) {
        run(0, count);
        return;
    }
    // Threads take contiguous runs of the curve (each a region of the mesh) from a shared
    // counter: queries far from the surface cost several times those near it, so equal shares
    // up front would leave threads idle.
    constexpr std::size_t run_length = 2048;
    std::atomic<std::size_t> next{0};
    const auto worker = [&] {
        for (std::size_t begin; (begin = next.fetch_add(run_length)) < count;)
            run(begin, std::min(count, begin + run_length));
    };
    std::vector<std::thread> pool;
    pool.reserve(n_threads - 1);
    for (std::size_t t = 1; t < n_threads; ++t)
        pool.emplace_back(worker);
    worker();
    for (std::thread& th : pool)
        th.join();
}

void MeshDistance::signed_distances(const Vector3d* points, std::size_t count, double* out,
                                    int threads) const {
    batch(points, count, out, threads, "MeshDistance::signed_distances",
          [this](const Vector3d& p, const ClosestPoint& c) { return signed_from(p, c); });
}

void MeshDistance::unsigned_distances(const Vector3d* points, std::size_t count, double* out,
                                      int threads) const {
    batch(points, count, out, threads, "MeshDistance::unsigned_distances",
          [](const Vector3d&, const ClosestPoint& c) { return std::sqrt(c.distance_sq); });
}

std::vector<double> MeshDistance::signed_distances(const std::vector<Vector3d>& points,
                                                   int threads) const {
    std::vector<double> out(points.size());
    signed_distances(points.data(), points.size(), out.data(), threads);
    return out;
}

ClosestPoint closest_point_brute_force(const TriangleMesh& mesh, const Vector3d& p) {
    validate_mesh(mesh, "closest_point_brute_force");
    ClosestPoint best;
    for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
        const Eigen::Vector3i& idx = mesh.faces[f];
        const TrianglePoint tp = closest_point_on_triangle(
            p, mesh.vertices[idx[0]], mesh.vertices[idx[1]], mesh.vertices[idx[2]]);
        const double d_sq = (p - tp.point).squaredNorm();
        if (d_sq < best.distance_sq) {
            best = {tp.point, d_sq, static_cast<int>(f), tp.feature};
        }
    }
    return best;
}

double winding_number_exact(const TriangleMesh& mesh, const Vector3d& p) {
    validate_mesh(mesh, "winding_number_exact");
    double w = 0.0;
    for (const Eigen::Vector3i& idx : mesh.faces)
        w += solid_angle(p, mesh.vertices[idx[0]], mesh.vertices[idx[1]], mesh.vertices[idx[2]]);
    return w / four_pi;
}

} // namespace gcray::geom
