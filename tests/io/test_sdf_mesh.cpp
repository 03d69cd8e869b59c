// SDF meshes for inference and evaluation (io/sdf_mesh): a procedural object's GT mesh is closed,
// outward and scores perfectly against itself in a subset's frame; the analytic SDF sampled in
// that frame (a perfect network's grid) scores near-perfectly against it; an SDF that does not
// cross zero scores as a miss; and the network's mesh of one scene is marching cubes of its grid.
#include "io/sdf_mesh.hpp"

#include "io/marching_cubes.hpp"
#include "model/geometry/mesh_primitives.hpp"
#include "model/infer/procedural_truth.hpp"
#include "model/net/batch.hpp"
#include "runtime/error.hpp"
#include "tests/model/tiny_config.hpp"
#include "tests/model/tiny_net.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

namespace gcray::test {
namespace {

// A subset's frame as normalisation makes one: the object (unit sphere) shrunk to ~0.45, turned
// and moved a little off the origin.
geom::SimilarityTransform subset_frame() {
    geom::SimilarityTransform T;
    T.scale = 0.45;
    T.rotation =
        Eigen::AngleAxisd(2.1, Eigen::Vector3d(-1, 0.5, 2).normalized()).toRotationMatrix();
    T.translation = Eigen::Vector3d(0.04, -0.08, 0.03);
    return T;
}

TEST(SdfMesh, ProceduralGroundTruthAgainstItselfAndAPerfectGrid) {
    const scenes::ProceduralObject object = scenes::ProceduralObject::generate(5);
    const geom::TriangleMesh gt = io::procedural_mesh(object, 96);
    ASSERT_FALSE(gt.empty());
    EXPECT_GT(geom::signed_volume(gt), 0.0); // closed with outward faces
    const geom::SimilarityTransform T = subset_frame();

    infer::SurfaceScoreOptions o; // the protocol's 100k samples
    const metrics::SurfaceScores self = infer::score_surface(geom::transform_mesh(gt, T), gt, T, o);
    std::printf("GT against itself: CD %.5f, F@0.05 %.4f, F@0.01 %.4f\n", self.chamfer_l1,
                self.f_scores[0].f, self.f_scores[1].f);
    EXPECT_EQ(self.f_scores[0].f, 1.0);
    EXPECT_GT(self.f_scores[1].f, 0.999);
    EXPECT_LT(self.chamfer_l1, 0.003);

    // What a perfect network would give: the analytic SDF on a lattice of the frame.
    const int G = 96;
    const double bound = 0.6;
    const std::vector<double> truth = infer::procedural_sdf_grid(object, T, G, bound);
    const std::vector<float> grid(truth.begin(), truth.end());
    const metrics::SurfaceScores perfect = io::score_sdf_grid(grid, G, bound, gt, T, o);
    std::printf("analytic grid in the frame: CD %.5f, F@0.05 %.4f, F@0.01 %.4f\n",
                perfect.chamfer_l1, perfect.f_scores[0].f, perfect.f_scores[1].f);
    EXPECT_GT(perfect.f_scores[0].f, 0.999);
    EXPECT_GT(perfect.f_scores[1].f, 0.995);
    EXPECT_LT(perfect.chamfer_l1, 0.004);

    // No zero crossing: a miss, not an error.
    const metrics::SurfaceScores none =
        io::score_sdf_grid(std::vector<float>(grid.size(), 1.f), G, bound, gt, T, o);
    EXPECT_EQ(none.f_scores[0].f, 0.0);
    EXPECT_TRUE(std::isinf(none.chamfer_l1));
}

// The network's surface of scene 1 of a batch: its output bias moved to the median of its grid,
// so the random tiny network's SDF crosses zero inside the lattice.
TEST(SdfMesh, NetworkMeshIsMarchingCubesOfItsGrid) {
    Context& ctx = context();
    const net::ModelConfig c = tiny_config();
    net::GCRayNet net(ctx, c, net::Limits{2, 1, 1});
    net.initialize(3);
    perturb_parameters(ctx, net, 4);
    const net::BatchSize s{2, 2, 1, 1};
    net::upload_batch(ctx, net.inputs(s), net::synthetic_batch(c, s, 5));
    net.encode(ctx, s);

    infer::SdfGridEvaluator grid(ctx, 24, 1.0);
    std::vector<float> values = grid.evaluate(ctx, net, s, 1);
    std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
    const Tensor params = net.sdf().params();
    std::vector<float> decoder = ctx.read<float>(params);
    decoder.back() -= values[values.size() / 2]; // bout, the last parameter (runtime/ops/sdf.hpp)
    ctx.write(params, decoder);

    const geom::TriangleMesh mesh = io::sdf_mesh(ctx, grid, net, s, 1);
    EXPECT_FALSE(mesh.empty());
    const geom::TriangleMesh direct =
        io::marching_cubes(grid.evaluate(ctx, net, s, 1), grid.resolution(), grid.bound());
    EXPECT_EQ(mesh.vertices, direct.vertices);
    EXPECT_EQ(mesh.faces, direct.faces);
    std::printf("network mesh: %zu vertices, %zu faces\n", mesh.vertices.size(), mesh.faces.size());
    for (const Eigen::Vector3d& v : mesh.vertices)
        EXPECT_LE(v.cwiseAbs().maxCoeff(), 1.0 + 1e-9);
}

} // namespace
} // namespace gcray::test
