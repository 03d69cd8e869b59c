// `gcray reconstruct` as a library (io/reconstruction.hpp, io/reconstruction_files.hpp): photos of
// mixed sizes and mask origins cut by the one input path; a random tiny network run end to end,
// with known intrinsics coming back exactly in each photo's pixels; counts and options refused;
// the output folder's files readable by gcray's own readers, written all or nothing, an existing
// folder kept unless overwriting.
#include "io/reconstruction.hpp"
#include "io/reconstruction_files.hpp"

#include "io/cameras_json.hpp"
#include "io/colmap_text.hpp"
#include "io/image_io.hpp"
#include "io/mesh_io.hpp"
#include "io/transforms_json.hpp"
#include "io_test_support.hpp"
#include "model/geometry/mesh_primitives.hpp"
#include "model/geometry/rotation.hpp"
#include "tests/model/tiny_config.hpp"
#include "tests/model/tiny_net.hpp"
#include "tests/support/test_context.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <filesystem>
#include <random>
#include <string>
#include <vector>

namespace gcray::test {
namespace {

namespace fs = std::filesystem;
using io::testing::expect_invalid;
using io::testing::ScratchDir;

// A photo on a plain backdrop with a textured rectangle at `object` (BGR file).
void write_photo(const std::string& path, int w, int h, cv::Rect object, unsigned seed) {
    cv::Mat m(h, w, CV_8UC3, cv::Scalar(30, 30, 30));
    cv::Mat noise(object.height, object.width, CV_8UC3);
    cv::theRNG().state = seed;
    cv::randu(noise, cv::Scalar(100, 100, 100), cv::Scalar(255, 255, 255));
    noise.copyTo(m(object));
    ASSERT_TRUE(cv::imwrite(path, m));
}

struct Photos {
    ScratchDir dir;
    std::vector<io::PhotoInput> inputs;
    Photos() {
        write_photo(dir.file("a.png"), 40, 30, {10, 5, 16, 14}, 1);
        write_photo(dir.file("b.jpg"), 57, 61, {20, 20, 20, 25}, 2);
        // c: RGBA, the alpha channel marks the object.
        cv::Mat bgra(33, 47, CV_8UC4, cv::Scalar(200, 200, 200, 0));
        bgra(cv::Rect(5, 6, 30, 20)).setTo(cv::Scalar(10, 80, 160, 255));
        EXPECT_TRUE(cv::imwrite(dir.file("c.png"), bgra));
        inputs = {{dir.file("a.png"), ""}, {dir.file("b.jpg"), ""}, {dir.file("c.png"), ""}};
    }
};

struct RandomTinyNet {
    net::ModelConfig c = tiny_config();
    net::GCRayNet net;
    explicit RandomTinyNet(Context& ctx) : net(ctx, c, net::Limits{1, 1, 1}) {
        net.initialize(3);
        perturb_parameters(ctx, net, 4);
    }
};

data::CropSettings tiny_crop() {
    data::CropSettings crop;
    crop.out_size = tiny_config().image_size;
    return crop;
}

TEST(Reconstruct, PhotosAreCutAroundTheirMasks) {
    Photos p;
    const auto photos = io::prepare_photos(p.inputs, tiny_crop());
    ASSERT_EQ(photos.size(), 3u);
    EXPECT_EQ(photos[0].mask_origin, io::MaskOrigin::background);
    EXPECT_EQ(photos[2].mask_origin, io::MaskOrigin::alpha);
    // a: object box 16 x 14 at (10, 5): a square of side 1.15 * 16 around its centre (18, 12).
    EXPECT_NEAR(photos[0].view.box.side, 1.15 * 16, 1e-9);
    EXPECT_NEAR(photos[0].view.box.x0 + 0.5 * photos[0].view.box.side, 18.0, 1e-9);
    EXPECT_NEAR(photos[0].view.box.y0 + 0.5 * photos[0].view.box.side, 12.0, 1e-9);
    EXPECT_EQ(photos[1].view.source_width, 57);
    EXPECT_EQ(photos[2].view.source_height, 33);
    for (const auto& ph : photos)
        EXPECT_EQ(ph.view.rgb.size(), 16u * 16u * 3u);

    // A mask file that is empty, and a photo that does not exist, are named.
    io::write_png(p.dir.file("empty_mask.png"), io::Image(40, 30, 1));
    expect_invalid(
        [&] {
            io::prepare_photos({{p.dir.file("a.png"), p.dir.file("empty_mask.png")}}, tiny_crop());
        },
        {p.dir.file("empty_mask.png"), "no foreground"});
    expect_invalid(
        [&] {
            io::prepare_photos({{p.dir.file("zz.png"), ""}}, tiny_crop());
        },
        {p.dir.file("zz.png")});
}

TEST(Reconstruct, RunsATinyNetworkWithKnownIntrinsicsInPhotoPixels) {
    Context& ctx = context();
    RandomTinyNet t(ctx);
    Photos p;
    const auto photos = io::prepare_photos(p.inputs, tiny_crop());
    io::ReconstructOptions o;
    o.sampler = {diffusion::SamplerKind::ddim, 3, 5};
    o.mesh_resolution = 11;
    for (const auto& ph : photos) {
        Eigen::Matrix3d K;
        K << 70.0 + ph.view.source_width, 0, 0.4 * ph.view.source_width, 0,
            70.0 + ph.view.source_width, 0.6 * ph.view.source_height, 0, 0, 1;
        o.intrinsics.push_back(K);
    }
    std::vector<std::string> stages;
    const io::Reconstruction r =
        io::reconstruct(ctx, t.net, photos, o, [&](const std::string& s) { stages.push_back(s); });
    EXPECT_EQ(stages,
              (std::vector<std::string>{"sample", "cameras", "sdf_grid", "marching_cubes"}));
    ASSERT_EQ(r.stages.size(), 4u);
    ASSERT_EQ(r.cameras.size(), 3u);
    EXPECT_EQ(r.rays.size(), 3u * 4u * 7u);
    EXPECT_EQ(r.mesh_resolution, 11);
    EXPECT_DOUBLE_EQ(r.mesh_bound, 1.5); // the tiny config's triplane bound
    int recovered = 0;
    for (std::size_t i = 0; i < r.cameras.size(); ++i) {
        if (!r.cameras[i]) {
            EXPECT_FALSE(r.reasons[i].empty());
            continue;
        }
        ++recovered;
        const geom::Camera& c = *r.cameras[i];
        EXPECT_EQ(c.width, photos[i].view.source_width);
        EXPECT_EQ(c.height, photos[i].view.source_height);
        EXPECT_LE((c.K - o.intrinsics[i]).cwiseAbs().maxCoeff(), 1e-9 * c.K.norm()) << i;
        EXPECT_LE((c.R * c.R.transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-9);
        // Exactly a pinhole K, as the camera files require.
        EXPECT_EQ(c.K(2, 0), 0.0);
        EXPECT_EQ(c.K(2, 1), 0.0);
        EXPECT_EQ(c.K(2, 2), 1.0);
        EXPECT_EQ(c.K(1, 0), 0.0);
    }
    std::printf("%d of 3 cameras from the random network; mesh %zu faces\n", recovered,
                r.mesh.faces.size());
    // The same seed gives the same rays.
    const io::Reconstruction again = io::reconstruct(ctx, t.net, photos, o);
    EXPECT_EQ(again.rays, r.rays);
}

TEST(Reconstruct, CountsAndOptionsAreChecked) {
    Context& ctx = context();
    RandomTinyNet t(ctx);
    Photos p;
    auto photos = io::prepare_photos(p.inputs, tiny_crop());
    io::ReconstructOptions o;
    o.sampler = {diffusion::SamplerKind::ddim, 2, 0};
    o.mesh_resolution = 5;
    expect_invalid([&] { io::reconstruct(ctx, t.net, {photos[0]}, o); }, {"1 photos", "2 to 3"});
    auto four = photos;
    four.push_back(photos[0]);
    expect_invalid([&] { io::reconstruct(ctx, t.net, four, o); }, {"4 photos", "2 to 3"});
    io::ReconstructOptions k = o;
    k.intrinsics = {Eigen::Matrix3d::Identity()};
    expect_invalid([&] { io::reconstruct(ctx, t.net, photos, k); }, {"1 intrinsics", "3 photos"});
    io::ReconstructOptions g = o;
    g.mesh_resolution = 1;
    EXPECT_THROW(io::reconstruct(ctx, t.net, photos, g), InvalidArgument);
}

// A reconstruction made by hand: a sphere and three cameras around it, one missing.
io::Reconstruction known_reconstruction(const std::vector<io::PreparedPhoto>& photos) {
    io::Reconstruction r;
    for (std::size_t i = 0; i < photos.size(); ++i) {
        const double a = 1.0 + static_cast<double>(i);
        geom::Camera c =
            geom::Camera::look_at(2.0 * Eigen::Vector3d(std::cos(a), std::sin(a), 0.3).normalized(),
                                  Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ(), 0.7,
                                  photos[i].view.source_width, photos[i].view.source_height);
        r.cameras.push_back(c);
        r.reasons.push_back("");
    }
    r.cameras[1].reset();
    r.reasons[1] = "degenerate rays";
    r.mesh = geom::icosphere(2, 0.3);
    r.mesh_resolution = 64;
    r.mesh_bound = 0.5;
    r.stages = {{"sample", 0.25}};
    return r;
}

TEST(ReconstructFiles, EveryFileReadsBack) {
    Context& ctx = context();
    Photos p;
    const auto photos = io::prepare_photos(p.inputs, tiny_crop());
    const io::Reconstruction r = known_reconstruction(photos);
    const fs::path out = p.dir.file("out");
    io::ReconstructionRecord record;
    record.settings = {{"weights", "w.safetensors"}};
    io::write_reconstruction(ctx, out, false, photos, r, record);

    const auto own = io::read_cameras_json((out / "cameras.json").string());
    ASSERT_EQ(own.views.size(), 2u); // the missing camera is left out
    EXPECT_EQ(own.views[0].image, "../a.png");
    EXPECT_EQ(own.views[1].image, "../c.png");
    EXPECT_LE((own.views[1].camera.R - r.cameras[2]->R).norm(), 1e-12);
    const auto colmap = io::read_colmap_text((out / "colmap").string());
    ASSERT_EQ(colmap.cameras.views.size(), 2u);
    EXPECT_EQ(colmap.cameras.views[1].image, "c.png");
    EXPECT_LE((colmap.cameras.views[1].camera.t - r.cameras[2]->t).norm(), 1e-9);
    const auto nerf = io::read_transforms_json((out / "transforms.json").string());
    ASSERT_EQ(nerf.views.size(), 2u);
    EXPECT_LE((nerf.views[0].camera.centre() - r.cameras[0]->centre()).norm(), 1e-9);
    const geom::TriangleMesh mesh = io::read_mesh(out / "mesh.ply");
    EXPECT_EQ(mesh.faces.size(), r.mesh.faces.size());
    const io::Image preview = io::read_rgb((out / "preview.png").string());
    EXPECT_EQ(preview.width, 640);
    EXPECT_GT(preview.height, 480);
    const std::string summary = io::testing::read_text((out / "reconstruction.json").string());
    for (const char* want : {"\"gcray.reconstruction\"", "\"degenerate rays\"", "\"alpha\"",
                             "\"background\"", "\"w.safetensors\"", "\"sample\": 0.25"})
        EXPECT_NE(summary.find(want), std::string::npos) << want << " in " << summary;
    // Nothing but the folder itself was left beside it.
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(p.dir.str()))
        names.push_back(e.path().filename().string());
    std::sort(names.begin(), names.end());
    EXPECT_EQ(names, (std::vector<std::string>{"a.png", "b.jpg", "c.png", "out"}));
}

TEST(ReconstructFiles, AFailedWriteLeavesNothingAndAnOldFolderIsKept) {
    Context& ctx = context();
    Photos p;
    const auto photos = io::prepare_photos(p.inputs, tiny_crop());
    io::Reconstruction bad = known_reconstruction(photos);
    bad.cameras[0]->K(0, 1) = 3.0; // skew: COLMAP's PINHOLE cannot hold it
    const fs::path out = p.dir.file("out");
    EXPECT_THROW(io::write_reconstruction(ctx, out, false, photos, bad, {}), InvalidArgument);
    EXPECT_FALSE(fs::exists(out));
    EXPECT_EQ(p.dir.entries(), (std::vector<std::string>{"a.png", "b.jpg", "c.png"}));

    const io::Reconstruction good = known_reconstruction(photos);
    io::write_reconstruction(ctx, out, false, photos, good, {});
    io::testing::write_text((out / "mine.txt").string(), "user file");
    expect_invalid([&] { io::write_reconstruction(ctx, out, false, photos, good, {}); },
                   {out.string(), "exists"});
    EXPECT_THROW(io::write_reconstruction(ctx, out, true, photos, bad, {}), InvalidArgument);
    EXPECT_TRUE(fs::exists(out / "mine.txt")); // a failed overwrite keeps the old folder
    io::write_reconstruction(ctx, out, true, photos, good, {});
    EXPECT_FALSE(fs::exists(out / "mine.txt"));
    EXPECT_TRUE(fs::exists(out / "preview.png"));
}

TEST(ReconstructFiles, NoSurfaceWritesNoMeshAndSaysSo) {
    Context& ctx = context();
    Photos p;
    const auto photos = io::prepare_photos(p.inputs, tiny_crop());
    io::Reconstruction r = known_reconstruction(photos);
    r.mesh = {};
    const fs::path out = p.dir.file("out");
    io::write_reconstruction(ctx, out, false, photos, r, {});
    EXPECT_FALSE(fs::exists(out / "mesh.ply"));
    EXPECT_TRUE(fs::exists(out / "preview.png"));
    const std::string summary = io::testing::read_text((out / "reconstruction.json").string());
    EXPECT_NE(summary.find("\"file\": null"), std::string::npos) << summary;
}

} // namespace
} // namespace gcray::test
