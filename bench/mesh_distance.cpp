// bench_mesh_distance: point-mesh signed distance queries/s on two ~100k-triangle closed meshes (a
// bumpy torus, whose hole is a hard case, and a bumpy icosphere), for uniform points in the
// bounding box and for points near the surface, with pseudonormal signs and winding-number signs,
// on 1 and all threads; beside the peers: CGAL's AABB tree (squared distances, one thread, when
// built with CGAL) on the same points, and brute force (every triangle per query) on a subset.
// Before timing, our distances are checked against CGAL's. Host only: no OpenCL device is used.
#include "model/geometry/mesh_distance.hpp"
#include "bench/support/bench_util.hpp"
#include "model/geometry/mesh_primitives.hpp"

#if defined(GCRAY_HAVE_CGAL)
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Simple_cartesian.h>
#endif

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <thread>
#include <vector>

using namespace gcray;
using namespace gcray::bench;
using Eigen::Vector3d;
using gcray::geom::MeshDistance;
using gcray::geom::SignMethod;
using gcray::geom::TriangleMesh;

namespace {

const char* const kUsage =
    "bench_mesh_distance: BVH signed distance vs brute force on a 100k-triangle mesh\n"
    "usage: bench_mesh_distance [--quick] [--csv FILE] [--reps N] [--warmup N]\n"
    "  --queries N    queries per timed batch (default 200000)\n";

// Torus with a bumpy tube (radius varies around both circles), nu * nv * 2 triangles.
TriangleMesh bumpy_torus(int nu, int nv) {
    TriangleMesh m;
    const double R = 0.65, r = 0.25;
    for (int i = 0; i < nu; ++i)
        for (int j = 0; j < nv; ++j) {
            const double u = 2 * M_PI * i / nu, v = 2 * M_PI * j / nv;
            const double rr = r * (1.0 + 0.15 * std::sin(5 * u) * std::cos(3 * v));
            m.vertices.emplace_back((R + rr * std::cos(v)) * std::cos(u),
                                    (R + rr * std::cos(v)) * std::sin(u), rr * std::sin(v));
        }
    const auto id = [&](int i, int j) { return (i % nu) * nv + (j % nv); };
    for (int i = 0; i < nu; ++i)
        for (int j = 0; j < nv; ++j) {
            m.faces.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
            m.faces.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
        }
    return m;
}

// A non-pathological peer: an icosphere(6) (81920 triangles) with a few random low-frequency
// radial bumps, so no point is nearly equidistant to a whole ring of triangles.
TriangleMesh bumpy_sphere() {
    TriangleMesh m = geom::icosphere(6, 0.8);
    std::mt19937 rng(7);
    std::normal_distribution<double> g(0.0, 1.0);
    std::vector<Vector3d> centres(5);
    for (Vector3d& c : centres)
        c = Vector3d(g(rng), g(rng), g(rng)).normalized();
    for (Vector3d& v : m.vertices) {
        double s = 1.0;
        for (const Vector3d& c : centres)
            s += 0.08 * std::exp(-4.0 * (v.normalized() - c).squaredNorm());
        v *= s;
    }
    return m;
}

// Uniform in the mesh's bounding box grown by 10%.
std::vector<Vector3d> uniform_points(const TriangleMesh& m, std::size_t n, unsigned seed) {
    Vector3d lo = m.vertices[0], hi = m.vertices[0];
    for (const Vector3d& v : m.vertices) {
        lo = lo.cwiseMin(v);
        hi = hi.cwiseMax(v);
    }
    const Vector3d pad = 0.1 * (hi - lo);
    lo -= pad;
    hi += pad;
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> t(0.0, 1.0);
    std::vector<Vector3d> p(n);
    for (Vector3d& x : p)
        x = lo + Vector3d(t(rng), t(rng), t(rng)).cwiseProduct(hi - lo);
    return p;
}

// Random vertices displaced by N(0, 0.01): the samples an SDF loss near the surface uses.
std::vector<Vector3d> near_points(const TriangleMesh& m, std::size_t n, unsigned seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> g(0.0, 0.01);
    std::vector<Vector3d> p(n);
    for (Vector3d& x : p)
        x = m.vertices[rng() % m.vertices.size()] + Vector3d(g(rng), g(rng), g(rng));
    return p;
}

#if defined(GCRAY_HAVE_CGAL)
// CGAL's AABB tree over the mesh's triangles, with its distance-query acceleration.
class CgalDistance {
  public:
    explicit CgalDistance(const TriangleMesh& m) {
        for (const Eigen::Vector3i& f : m.faces)
            triangles_.emplace_back(point(m.vertices[f[0]]), point(m.vertices[f[1]]),
                                    point(m.vertices[f[2]]));
        tree_.insert(triangles_.begin(), triangles_.end());
        tree_.build();
        tree_.accelerate_distance_queries();
    }
    double squared_distance(const Vector3d& p) const { return tree_.squared_distance(point(p)); }

  private:
    using Kernel = CGAL::Simple_cartesian<double>;
    using Triangle = Kernel::Triangle_3;
    using Primitive = CGAL::AABB_triangle_primitive<Kernel, std::vector<Triangle>::const_iterator>;
    using Tree = CGAL::AABB_tree<CGAL::AABB_traits<Kernel, Primitive>>;
    static Kernel::Point_3 point(const Vector3d& v) { return {v.x(), v.y(), v.z()}; }
    std::vector<Triangle> triangles_;
    Tree tree_;
};
#endif

struct Row {
    std::string mesh, what, points;
    int threads;
    double qps, others;
};

} // namespace

int main(int argc, char** argv) {
    BenchOptions opt = parse_options(argc, argv, kUsage);
    std::size_t queries = opt.quick ? 20000 : 200000;
    for (std::size_t i = 0; i + 1 < opt.rest.size(); ++i)
        if (opt.rest[i] == "--queries")
            queries = std::stoul(opt.rest[i + 1]);
    const int reps = opt.quick ? 2 : opt.reps;
    const int hw = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));

    std::printf("bench_mesh_distance: host only, %d hardware threads\n", hw);
    std::vector<Row> rows;
    for (const auto& [mesh_name, mesh] :
         {std::make_pair(std::string("bumpy torus"), bumpy_torus(250, 200)),
          std::make_pair(std::string("bumpy icosphere"), bumpy_sphere())}) {
        const auto t0 = std::chrono::steady_clock::now();
        const MeshDistance pseudo(mesh, SignMethod::pseudonormal);
        const double build_ms =
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                .count();
        const MeshDistance winding(mesh, SignMethod::winding_number);
        std::printf("mesh: %s, %zu triangles, %zu vertices; BVH %zu nodes, depth %d, "
                    "build + pseudonormals %.0f ms\n",
                    mesh_name.c_str(), mesh.faces.size(), mesh.vertices.size(),
                    pseudo.bvh().nodes().size(), pseudo.bvh().depth(), build_ms);

        const std::vector<Vector3d> uniform = uniform_points(mesh, queries, 1);
        const std::vector<Vector3d> near = near_points(mesh, queries, 2);
        std::vector<double> out(queries);
#if defined(GCRAY_HAVE_CGAL)
        const auto c0 = std::chrono::steady_clock::now();
        const CgalDistance cgal(mesh);
        std::printf("CGAL AABB tree build + distance acceleration %.0f ms\n",
                    std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - c0)
                        .count());
        // The peer agrees with us before anything is timed.
        double worst = 0.0;
        for (const std::vector<Vector3d>* pts : {&uniform, &near}) {
            pseudo.unsigned_distances(pts->data(), pts->size(), out.data(), hw);
            for (std::size_t i = 0; i < pts->size(); i += 97)
                worst =
                    std::max(worst, std::abs(out[i] - std::sqrt(cgal.squared_distance((*pts)[i]))));
        }
        std::printf("%s: largest |ours - CGAL| over %zu checked points: %.2e\n", mesh_name.c_str(),
                    2 * ((queries + 96) / 97), worst);
        if (!(worst < 1e-9)) {
            std::fprintf(stderr, "bench_mesh_distance: our distances disagree with CGAL's\n");
            return 1;
        }
#endif
        const auto measure = [&](const std::string& what, const std::string& points,
                                 const std::vector<Vector3d>& p, int threads,
                                 const std::function<void()>& fn) {
            const CpuSnapshot a = cpu_snapshot();
            const Timing t = time_host(fn, opt.warmup, reps);
            const double others = others_percent(a, cpu_snapshot());
            rows.push_back({mesh_name, what, points, threads,
                            static_cast<double>(p.size()) / (t.median_ms * 1e-3), others});
        };
        for (const auto& [name, pts] : {std::make_pair(std::string("uniform"), &uniform),
                                        std::make_pair(std::string("near"), &near)}) {
            const std::vector<Vector3d>& p = *pts;
            for (const int th : {1, hw}) {
                measure("bvh signed (pseudonormal)", name, p, th,
                        [&] { pseudo.signed_distances(p.data(), p.size(), out.data(), th); });
                if (th == hw && hw == 1)
                    break;
            }
            // One call per point in the given (random) order: no Morton sort, no threads.
            measure("bvh unsigned, single calls", name, p, 1, [&] {
                for (std::size_t i = 0; i < p.size(); ++i)
                    out[i] = pseudo.unsigned_distance(p[i]);
            });
            const std::size_t wn = std::min<std::size_t>(p.size(), 20000);
            const std::vector<Vector3d> pw(p.begin(), p.begin() + static_cast<long>(wn));
            measure("bvh signed (winding number)", name, pw, hw,
                    [&] { winding.signed_distances(pw.data(), pw.size(), out.data(), hw); });
#if defined(GCRAY_HAVE_CGAL)
            measure("cgal aabb squared distance", name, p, 1, [&] {
                for (std::size_t i = 0; i < p.size(); ++i)
                    out[i] = cgal.squared_distance(p[i]);
            });
#endif
            // The brute-force peer: every triangle for every query, on a small subset.
            const std::size_t bn = opt.quick ? 20 : 200;
            const std::vector<Vector3d> pb(p.begin(), p.begin() + static_cast<long>(bn));
            measure("brute force unsigned", name, pb, 1, [&] {
                for (std::size_t i = 0; i < pb.size(); ++i)
                    out[i] = std::sqrt(geom::closest_point_brute_force(mesh, pb[i]).distance_sq);
            });
        }
        // Accuracy of the winding-number sign path against the exact pseudonormal one.
        std::size_t disagree = 0;
        const std::size_t check = std::min<std::size_t>(queries, 20000);
        for (std::size_t i = 0; i < check; ++i)
            disagree +=
                (pseudo.signed_distance(near[i]) < 0) != (winding.signed_distance(near[i]) < 0);
        std::printf(
            "%s: sign disagreements pseudonormal vs winding number on %zu near points: %zu\n",
            mesh_name.c_str(), check, disagree);
    }

    Csv csv(opt.csv, "mesh,what,points,threads,queries_per_s,others_cpu_percent");
    std::printf("%-16s %-30s %-8s %7s %14s %8s\n", "mesh", "method", "points", "threads",
                "queries/s", "others%");
    for (const Row& r : rows) {
        std::printf("%-16s %-30s %-8s %7d %14.0f %8.0f\n", r.mesh.c_str(), r.what.c_str(),
                    r.points.c_str(), r.threads, r.qps, r.others);
        csv.row(
            {r.mesh, r.what, r.points, std::to_string(r.threads), fmt(r.qps, 0), fmt(r.others, 0)});
    }

    return 0;
}
