// BVH build (binned SAH, median splits below a depth limit), its 2-wide host layout and the ray
// cast. Closest-point queries live in bvh_closest_point.cpp.
#include "model/geometry/bvh.hpp"

#include "model/geometry/bvh_walk.hpp"
#include "model/geometry/float_bounds.hpp"

#include "runtime/error.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cmath>
#include <string>

namespace gcray::geom {

using Eigen::Vector3d;

void validate_mesh(const TriangleMesh& mesh, const char* what) {
    if (mesh.faces.empty())
        throw InvalidArgument(std::string(what) + ": the mesh has no triangles");
    for (std::size_t i = 0; i < mesh.vertices.size(); ++i)
        if (!mesh.vertices[i].allFinite())
            throw InvalidArgument(std::string(what) + ": vertex " + std::to_string(i) +
                                  " is not finite");
    const long long n = static_cast<long long>(mesh.vertices.size());
    for (std::size_t f = 0; f < mesh.faces.size(); ++f)
        for (int k = 0; k < 3; ++k)
            if (mesh.faces[f][k] < 0 || mesh.faces[f][k] >= n)
                throw InvalidArgument(std::string(what) + ": face " + std::to_string(f) +
                                      " refers to vertex " + std::to_string(mesh.faces[f][k]) +
                                      " but there are " + std::to_string(n) + " vertices");
}

namespace {

// Closest point on segment [a, b] to p, as the parameter along it.
double segment_parameter(const Vector3d& p, const Vector3d& a, const Vector3d& b) {
    const Vector3d ab = b - a;
    const double len_sq = ab.squaredNorm();
    if (len_sq <= 0.0)
        return 0.0;
    return std::clamp((p - a).dot(ab) / len_sq, 0.0, 1.0);
}

// A zero-area triangle is its three edges; the feature is the nearest edge or its end.
TrianglePoint closest_on_degenerate(const Vector3d& p, const Vector3d& a, const Vector3d& b,
                                    const Vector3d& c) {
    const std::array<const Vector3d*, 3> v{&a, &b, &c};
    static constexpr std::array<TriangleFeature, 3> edge{
        TriangleFeature::edge_ab, TriangleFeature::edge_bc, TriangleFeature::edge_ca};
    static constexpr std::array<TriangleFeature, 3> vertex{
        TriangleFeature::vertex_a, TriangleFeature::vertex_b, TriangleFeature::vertex_c};
    TrianglePoint best{a, TriangleFeature::vertex_a};
    double best_sq = std::numeric_limits<double>::infinity();
    for (int e = 0; e < 3; ++e) {
        const Vector3d& s = *v[e];
        const Vector3d& t = *v[(e + 1) % 3];
        const double u = segment_parameter(p, s, t);
        const Vector3d q = s + u * (t - s);
        const double d_sq = (p - q).squaredNorm();
        if (d_sq < best_sq) {
            best_sq = d_sq;
            const TriangleFeature f =
                u <= 0.0 ? vertex[e] : (u >= 1.0 ? vertex[(e + 1) % 3] : edge[e]);
            best = {q, f};
        }
    }
    return best;
}

double box_area(const Vector3d& lo, const Vector3d& hi) {
    const Vector3d e = (hi - lo).cwiseMax(0.0);
    return 2.0 * (e.x() * e.y() + e.y() * e.z() + e.z() * e.x());
}

struct Box {
    Vector3d lo = Vector3d::Constant(std::numeric_limits<double>::infinity());
    Vector3d hi = Vector3d::Constant(-std::numeric_limits<double>::infinity());

    void grow(const Vector3d& p) {
        lo = lo.cwiseMin(p);
        hi = hi.cwiseMax(p);
    }
    void grow(const Box& b) {
        lo = lo.cwiseMin(b.lo);
        hi = hi.cwiseMax(b.hi);
    }
    double area() const { return lo.x() <= hi.x() ? box_area(lo, hi) : 0.0; }
};

struct Item {
    Box box;
    Vector3d centroid;
    int face;
};

// Below this depth splits are binned SAH; deeper, median splits bound the depth by
// sah_depth + log2(faces) < Bvh::max_depth for any mesh below 2^31 faces.
constexpr int sah_depth = 60;
constexpr int bins = 16;

class Builder {
  public:
    Builder(std::vector<Item>& items, std::vector<BvhNode>& nodes, int max_leaf)
        : items_(items), nodes_(nodes), max_leaf_(max_leaf) {}

    int build(int begin, int end, int depth) {
        const int index = static_cast<int>(nodes_.size());
        nodes_.emplace_back();
        depth_ = std::max(depth_, depth + 1);
        Box bounds, centroids;
        for (int i = begin; i < end; ++i) {
            bounds.grow(items_[i].box);
            centroids.grow(items_[i].centroid);
        }
        nodes_[index].lo = bounds.lo;
        nodes_[index].hi = bounds.hi;
        const int n = end - begin;
        if (n <= max_leaf_) {
            nodes_[index].first = begin;
            nodes_[index].count = n;
            return index;
        }
        const int mid = depth < sah_depth ? sah_split(begin, end, centroids)
                                          : median_split(begin, end, centroids);
        build(begin, mid, depth + 1); // lands at index + 1
        const int right = build(mid, end, depth + 1);
        nodes_[index].first = right;
        nodes_[index].count = 0;
        return index;
    }

    int depth() const { return depth_; }

  private:
    int median_split(int begin, int end, const Box& centroids) {
        int axis = 0;
        (centroids.hi - centroids.lo).maxCoeff(&axis);
        const int mid = begin + (end - begin) / 2;
        std::nth_element(
            items_.begin() + begin, items_.begin() + mid, items_.begin() + end,
            [axis](const Item& a, const Item& b) { return a.centroid[axis] < b.centroid[axis]; });
        return mid;
    }

    // Binned SAH over all three axes (Wald 2007); falls back to a median split when every
    // centroid falls into one bin.
    int sah_split(int begin, int end, const Box& centroids) {
        double best_cost = std::numeric_limits<double>::infinity();
        int best_axis = -1, best_bin = 0;
        const Vector3d extent = centroids.hi - centroids.lo;
        for (int axis = 0; axis < 3; ++axis) {
            if (!(extent[axis] > 0.0))
                continue;
            const double scale = bins / extent[axis];
            std::array<Box, bins> box{};
            std::array<int, bins> count{};
            for (int i = begin; i < end; ++i) {
                const int b = bin_of(items_[i].centroid[axis], centroids.lo[axis], scale);
                box[b].grow(items_[i].box);
                ++count[b];
            }
            // Sweep from the right to get the cost of every right part, then from the left.
            std::array<double, bins> right_cost{};
            Box acc;
            int acc_n = 0;
            for (int b = bins - 1; b > 0; --b) {
                acc.grow(box[b]);
                acc_n += count[b];
                right_cost[b] = acc.area() * acc_n;
            }
            acc = Box{};
            acc_n = 0;
            for (int b = 0; b < bins - 1; ++b) {
                acc.grow(box[b]);
                acc_n += count[b];
                const double cost = acc.area() * acc_n + right_cost[b + 1];
                if (acc_n > 0 && acc_n < end - begin && cost < best_cost) {
                    best_cost = cost;
                    best_axis = axis;
                    best_bin = b;
                }
            }
        }
        if (best_axis < 0)
            return median_split(begin, end, centroids);
        const double lo = centroids.lo[best_axis];
        const double scale = bins / extent[best_axis];
        const auto mid_it =
            std::partition(items_.begin() + begin, items_.begin() + end, [&](const Item& item) {
                return bin_of(item.centroid[best_axis], lo, scale) <= best_bin;
            });
        return static_cast<int>(mid_it - items_.begin());
    }

    static int bin_of(double x, double lo, double scale) {
        return std::clamp(static_cast<int>((x - lo) * scale), 0, bins - 1);
    }

    std::vector<Item>& items_;
    std::vector<BvhNode>& nodes_;
    int max_leaf_;
    int depth_ = 0;
};

} // namespace

TrianglePoint closest_point_on_triangle(const Vector3d& p, const Vector3d& a, const Vector3d& b,
                                        const Vector3d& c) {
    const Vector3d ab = b - a, ac = c - a, ap = p - a;
    const double d1 = ab.dot(ap), d2 = ac.dot(ap);
    if (d1 <= 0.0 && d2 <= 0.0)
        return {a, TriangleFeature::vertex_a};
    const Vector3d bp = p - b;
    const double d3 = ab.dot(bp), d4 = ac.dot(bp);
    if (d3 >= 0.0 && d4 <= d3)
        return {b, TriangleFeature::vertex_b};
    const double vc = d1 * d4 - d3 * d2;
    if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
        const double denom = d1 - d3;
        if (denom > 0.0)
            return {a + (d1 / denom) * ab, TriangleFeature::edge_ab};
    }
    const Vector3d cp = p - c;
    const double d5 = ab.dot(cp), d6 = ac.dot(cp);
    if (d6 >= 0.0 && d5 <= d6)
        return {c, TriangleFeature::vertex_c};
    const double vb = d5 * d2 - d1 * d6;
    if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
        const double denom = d2 - d6;
        if (denom > 0.0)
            return {a + (d2 / denom) * ac, TriangleFeature::edge_ca};
    }
    const double va = d3 * d6 - d5 * d4;
    if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
        const double denom = (d4 - d3) + (d5 - d6);
        if (denom > 0.0)
            return {b + ((d4 - d3) / denom) * (c - b), TriangleFeature::edge_bc};
    }
    const double sum = va + vb + vc;
    // va + vb + vc is |ab x ac|^2; zero (or rounding noise around it) means no interior.
    if (!(sum > 1e-300) || !(sum > 1e-14 * ab.squaredNorm() * ac.squaredNorm()))
        return closest_on_degenerate(p, a, b, c);
    const double v = vb / sum, w = vc / sum;
    return {a + v * ab + w * ac, TriangleFeature::face};
}

Bvh::Bvh(const TriangleMesh& mesh, int max_leaf_size) {
    validate_mesh(mesh, "Bvh");
    if (max_leaf_size < 1 || max_leaf_size > 64)
        throw InvalidArgument("Bvh: max_leaf_size must be in [1, 64], got " +
                              std::to_string(max_leaf_size));
    if (mesh.faces.size() > static_cast<std::size_t>(std::numeric_limits<std::int32_t>::max() / 3))
        throw InvalidArgument("Bvh: too many faces (" + std::to_string(mesh.faces.size()) + ")");
    const int n = static_cast<int>(mesh.faces.size());
    std::vector<Item> items(static_cast<std::size_t>(n));
    for (int f = 0; f < n; ++f) {
        Item& item = items[f];
        for (int k = 0; k < 3; ++k)
            item.box.grow(mesh.vertices[mesh.faces[f][k]]);
        item.centroid = 0.5 * (item.box.lo + item.box.hi);
        item.face = f;
    }
    nodes_.reserve(static_cast<std::size_t>(2 * n / max_leaf_size + 1));
    Builder builder(items, nodes_, max_leaf_size);
    builder.build(0, n, 0);
    depth_ = builder.depth();
    order_.resize(static_cast<std::size_t>(n));
    corners_.resize(3 * static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i) {
        order_[i] = items[i].face;
        for (int k = 0; k < 3; ++k)
            corners_[3 * i + k] = mesh.vertices[mesh.faces[items[i].face][k]];
    }
    build_wide_nodes();
    build_quad_nodes();
    slot_of_face_.resize(static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i)
        slot_of_face_[static_cast<std::size_t>(order_[i])] = i;
    build_triangle_blocks();
}

void Bvh::build_wide_nodes() {
    std::vector<int> wide_index(nodes_.size(), -1);
    int inner = 0;
    for (std::size_t i = 0; i < nodes_.size(); ++i)
        if (!nodes_[i].leaf())
            wide_index[i] = inner++;
    const auto set_child = [&](WideNode& w, int k, const BvhNode* c) {
        for (int a = 0; a < 3; ++a) {
            // An absent child gets an empty box: its distance is infinite, so it is never visited.
            w.lo[a][k] = c ? round_down(c->lo[a]) : std::numeric_limits<float>::infinity();
            w.hi[a][k] = c ? round_up(c->hi[a]) : -std::numeric_limits<float>::infinity();
        }
        if (c == nullptr) {
            w.child[k] = ~0;
            w.count[k] = 0;
        } else if (c->leaf()) {
            w.child[k] = ~c->first;
            w.count[k] = c->count;
        } else {
            w.child[k] = wide_index[static_cast<std::size_t>(c - nodes_.data())];
            w.count[k] = 0;
        }
    };
    if (inner == 0) { // the root is a leaf: one wide node with it as its only child
        wide_.resize(1);
        set_child(wide_[0], 0, &nodes_[0]);
        set_child(wide_[0], 1, nullptr);
        return;
    }
    wide_.resize(static_cast<std::size_t>(inner));
    for (std::size_t i = 0; i < nodes_.size(); ++i)
        if (!nodes_[i].leaf()) {
            WideNode& w = wide_[static_cast<std::size_t>(wide_index[i])];
            set_child(w, 0, &nodes_[i + 1]);
            set_child(w, 1, &nodes_[static_cast<std::size_t>(nodes_[i].first)]);
        }
}

std::optional<RayHit> Bvh::intersect(const Vector3d& origin, const Vector3d& direction,
                                     double t_min, double t_max) const {
    std::optional<RayHit> hit;
    // NaN would pass every slab test and walk the whole tree to hit nothing.
    if (!origin.allFinite() || !direction.allFinite() || direction.isZero(0.0) ||
        std::isnan(t_min) || std::isnan(t_max))
        return hit;
    const Vector3d inv = direction.cwiseInverse();
    double t_best = t_max;
    const auto test_leaf = [&](int first, int count) {
        for (int s = first; s < first + count; ++s) {
            // Moller-Trumbore.
            const Vector3d& a = corners_[3 * s];
            const Vector3d e1 = corners_[3 * s + 1] - a, e2 = corners_[3 * s + 2] - a;
            const Vector3d pv = direction.cross(e2);
            const double det = e1.dot(pv);
            if (det == 0.0)
                continue;
            const double inv_det = 1.0 / det;
            const Vector3d tv = origin - a;
            const double u = tv.dot(pv) * inv_det;
            if (u < 0.0 || u > 1.0)
                continue;
            const Vector3d qv = tv.cross(e1);
            const double v = direction.dot(qv) * inv_det;
            if (v < 0.0 || u + v > 1.0)
                continue;
            const double t = e2.dot(qv) * inv_det;
            if (t > t_min && t < t_best) {
                t_best = t;
                hit = RayHit{t, order_[static_cast<std::size_t>(s)], u, v};
            }
        }
    };
    constexpr double miss = std::numeric_limits<double>::infinity();
    // Entry distance into a child's box, or infinity on a miss. A NaN slab (origin on a box
    // plane with zero direction there) fails both comparisons: inside that slab.
    const auto enter = [&](const WideNode& w, int k) {
        double t_near = t_min, t_far = t_best;
        for (int a = 0; a < 3; ++a) {
            double t0 = (static_cast<double>(w.lo[a][k]) - origin[a]) * inv[a];
            double t1 = (static_cast<double>(w.hi[a][k]) - origin[a]) * inv[a];
            if (t0 > t1)
                std::swap(t0, t1);
            if (t0 > t_near)
                t_near = t0;
            if (t1 < t_far)
                t_far = t1;
        }
        return t_near <= t_far && w.count[k] + (w.child[k] >= 0 ? 1 : 0) > 0 ? t_near : miss;
    };
    walk_two_wide<max_depth>(
        wide_.data(), enter, [&] { return t_best; }, test_leaf);
    return hit;
}

} // namespace gcray::geom
