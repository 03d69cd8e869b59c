// run_colmap against a fake `colmap` (a shell script this test writes) that crashes, hangs, finds
// nothing, writes garbage, or writes a valid text model with 2 of 3 views registered; checks the
// outcomes, the arguments each step got, and that the work dir is removed. If Debian's colmap is
// installed, one real run on three rendered views of a textured box must end with a definite
// status (it may or may not register them; the test asserts only that it does not crash).
#include "io/colmap_runner.hpp"

#include "io/image_io.hpp"
#include "io/subprocess.hpp"
#include "io_test_support.hpp"
#include "runtime/error.hpp"

#include <gtest/gtest.h>

#include <sys/stat.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <random>

namespace gcray::io {
namespace {

namespace fs = std::filesystem;
using testing::read_text;
using testing::ScratchDir;
using testing::write_text;

// A fake colmap: records each call's arguments in <dir>/calls.txt, then does what `behaviour`
// says for its subcommand. The variables out / in hold --output_path / --input_path.
std::string fake_colmap(const ScratchDir& dir, const std::string& behaviour) {
    const std::string path = dir.file("colmap");
    write_text(path, "#!/bin/sh\n"
                     "echo \"$@\" >> '" +
                         dir.file("calls.txt") +
                         "'\n"
                         "cmd=$1; shift; out=''; in=''\n"
                         "while [ $# -gt 0 ]; do\n"
                         "  case \"$1\" in --output_path) out=$2; shift;; --input_path) in=$2; "
                         "shift;; esac\n"
                         "  shift\n"
                         "done\n"
                         "echo \"fake colmap $cmd\"\n" +
                         behaviour + "\nexit 0\n");
    ::chmod(path.c_str(), 0755);
    return path;
}

// The text model of a mapper that registered views 4 and 9 of {4, 7, 9}.
const char* kTwoOfThree = R"(case $cmd in
mapper) mkdir -p "$out/0" ;;
model_converter)
  printf '# Camera list\n1 SIMPLE_PINHOLE 64 48 100 32 24\n' > "$out/cameras.txt"
  printf '1 1 0 0 0 0 0 0 1 004.png\n\n2 0.7071067811865476 0 0 0.7071067811865476 1 2 3 1 009.png\n\n' > "$out/images.txt"
  printf '1 0 0 5 128 128 128 0.5 1 0 2 0\n' > "$out/points3D.txt" ;;
esac)";

struct Scene {
    ScratchDir dir;
    std::string images;
    Scene() : images(dir.file("images")) {
        fs::create_directories(images);
        for (const char* name : {"004.png", "007.png", "009.png"})
            write_text(images + "/" + name, "not really a png; the fake colmap does not look");
    }
    ColmapOptions options(const std::string& behaviour) const {
        ColmapOptions o;
        o.executable = fake_colmap(dir, behaviour);
        o.work_root = dir.str();
        o.step_timeout_s = 5.0;
        return o;
    }
    // The test's own files only: no gcray-colmap-* work dir was left behind.
    void expect_no_work_dir() const {
        for (const auto& e : fs::directory_iterator(dir.str()))
            EXPECT_EQ(e.path().filename().string().rfind("gcray-colmap-", 0), std::string::npos)
                << "left behind: " << e.path();
    }
};

void expect_all_unregistered(const ColmapResult& r) {
    ASSERT_EQ(r.cameras.size(), 3u);
    EXPECT_EQ(r.registered(), 0);
    for (const auto& c : r.cameras)
        EXPECT_FALSE(c.has_value());
}

TEST(ColmapRunner, ReadsAModelWithTwoOfThreeRegistered) {
    Scene scene;
    const ColmapResult r = run_colmap(scene.images, {4, 7, 9}, scene.options(kTwoOfThree));
    ASSERT_EQ(r.status, ColmapStatus::ok) << r.reason << "\n" << r.log_tail;
    EXPECT_TRUE(r.ok());
    EXPECT_EQ(r.views, (std::vector<int>{4, 7, 9}));
    ASSERT_EQ(r.cameras.size(), 3u);
    EXPECT_EQ(r.registered(), 2);
    ASSERT_TRUE(r.cameras[0].has_value());
    EXPECT_FALSE(r.cameras[1].has_value()); // view 7: not in the model
    ASSERT_TRUE(r.cameras[2].has_value());
    EXPECT_EQ(r.reason, "2 of 3 views registered");

    const geom::Camera& a = *r.cameras[0];
    EXPECT_LE((a.R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LE(a.t.norm(), 1e-12);
    EXPECT_EQ(a.width, 64);
    EXPECT_EQ(a.height, 48);
    EXPECT_NEAR(a.K(0, 0), 100.0, 1e-12);
    EXPECT_NEAR(a.K(1, 1), 100.0, 1e-12);
    EXPECT_NEAR(a.K(0, 2), 32.0, 1e-12);
    EXPECT_NEAR(a.K(1, 2), 24.0, 1e-12);

    // 90 degrees about z: x_cam = R x_world + t with R e_x = e_y.
    const geom::Camera& b = *r.cameras[2];
    Eigen::Matrix3d rz;
    rz << 0, -1, 0, 1, 0, 0, 0, 0, 1;
    EXPECT_LE((b.R - rz).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LE((b.t - Eigen::Vector3d(1, 2, 3)).cwiseAbs().maxCoeff(), 1e-12);

    // Each step got the arguments the baseline is defined by (CPU SIFT, 2 threads, one camera).
    const std::string calls = read_text(scene.dir.file("calls.txt"));
    for (const char* part :
         {"feature_extractor --database_path", "--SiftExtraction.use_gpu 0",
          "--SiftExtraction.num_threads 2", "--ImageReader.single_camera 1",
          "--ImageReader.camera_model SIMPLE_PINHOLE", "exhaustive_matcher --database_path",
          "--SiftMatching.use_gpu 0", "--SiftMatching.num_threads 2", "mapper --database_path",
          "--Mapper.num_threads 2", "model_converter --input_path", "--output_type TXT"})
        EXPECT_NE(calls.find(part), std::string::npos) << "missing '" << part << "' in\n" << calls;
    EXPECT_NE(r.log_tail.find("fake colmap mapper"), std::string::npos) << r.log_tail;
    EXPECT_TRUE(r.log_path.empty()); // it was in the work dir, which is gone
    scene.expect_no_work_dir();
}

TEST(ColmapRunner, CrashIsAFailedScene) {
    Scene scene;
    const ColmapResult r =
        run_colmap(scene.images, {4, 7, 9},
                   scene.options("[ \"$cmd\" = exhaustive_matcher ] && kill -SEGV $$"));
    EXPECT_EQ(r.status, ColmapStatus::crashed);
    EXPECT_EQ(r.failed_step, "exhaustive_matcher");
    EXPECT_NE(r.reason.find("signal 11"), std::string::npos) << r.reason;
    expect_all_unregistered(r);
    scene.expect_no_work_dir();
}

TEST(ColmapRunner, HangIsATimeoutAndEndsNearTheLimit) {
    Scene scene;
    ColmapOptions o = scene.options("[ \"$cmd\" = feature_extractor ] && sleep 100");
    o.step_timeout_s = 0.5;
    const auto t0 = std::chrono::steady_clock::now();
    const ColmapResult r = run_colmap(scene.images, {4, 7, 9}, o);
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_EQ(r.status, ColmapStatus::timed_out);
    EXPECT_EQ(r.failed_step, "feature_extractor");
    EXPECT_LT(elapsed, 30.0); // killed at the 0.5 s limit, not after `sleep 100` (loose on purpose)
    expect_all_unregistered(r);
    scene.expect_no_work_dir();
}

TEST(ColmapRunner, NonZeroExitAndNoModel) {
    Scene scene;
    const ColmapResult failed = run_colmap(
        scene.images, {4, 7, 9}, scene.options("[ \"$cmd\" = feature_extractor ] && exit 2"));
    EXPECT_EQ(failed.status, ColmapStatus::exit_code);
    EXPECT_EQ(failed.reason, "feature_extractor: exit code 2");
    expect_all_unregistered(failed);

    // COLMAP 3.8's mapper exits 1 and writes nothing when it cannot initialise.
    const ColmapResult none =
        run_colmap(scene.images, {4, 7, 9}, scene.options("[ \"$cmd\" = mapper ] && exit 1"));
    EXPECT_EQ(none.status, ColmapStatus::no_model);
    EXPECT_EQ(none.failed_step, "mapper");
    expect_all_unregistered(none);
    scene.expect_no_work_dir();
}

TEST(ColmapRunner, UnreadableModelIsBadModel) {
    Scene scene;
    const ColmapResult r = run_colmap(scene.images, {4, 7, 9}, scene.options(R"(case $cmd in
mapper) mkdir -p "$out/0" ;;
model_converter) echo garbage > "$out/cameras.txt"; : > "$out/images.txt"; : > "$out/points3D.txt" ;;
esac)"));
    EXPECT_EQ(r.status, ColmapStatus::bad_model);
    EXPECT_NE(r.reason.find("cameras.txt"), std::string::npos) << r.reason;
    expect_all_unregistered(r);
    scene.expect_no_work_dir();
}

TEST(ColmapRunner, MissingExecutableIsNotStarted) {
    Scene scene;
    ColmapOptions o;
    o.executable = scene.dir.file("no-colmap-here");
    o.work_root = scene.dir.str();
    const ColmapResult r = run_colmap(scene.images, {4, 7, 9}, o);
    EXPECT_EQ(r.status, ColmapStatus::not_started);
    EXPECT_NE(r.reason.find("no-colmap-here"), std::string::npos) << r.reason;
    expect_all_unregistered(r);
    scene.expect_no_work_dir();
}

TEST(ColmapRunner, KeepsWorkDirAndLogWhenAsked) {
    Scene scene;
    ColmapOptions o = scene.options(kTwoOfThree);
    o.keep_work_dir = true;
    o.log_path = scene.dir.file("colmap.log");
    const ColmapResult r = run_colmap(scene.images, {4, 7, 9}, o);
    ASSERT_TRUE(r.ok()) << r.reason;
    EXPECT_EQ(r.log_path, o.log_path);
    EXPECT_NE(read_text(o.log_path).find("[gcray] $ "), std::string::npos);
    ASSERT_FALSE(r.work_dir.empty());
    EXPECT_TRUE(fs::is_regular_file(r.work_dir + "/images/007.png"));
    EXPECT_TRUE(fs::is_regular_file(r.work_dir + "/text/0/images.txt"));
}

TEST(ColmapRunner, BadArgumentsThrow) {
    Scene scene;
    const ColmapOptions o = scene.options(kTwoOfThree);
    testing::expect_invalid([&] { run_colmap(scene.images, {4}, o); }, {"at least 2 views"});
    testing::expect_invalid([&] { run_colmap(scene.images, {4, 4}, o); }, {"4", "twice"});
    testing::expect_invalid([&] { run_colmap(scene.images, {4, -1}, o); }, {"-1"});
    testing::expect_invalid([&] { run_colmap(scene.images, {4, 5}, o); }, {"005.png", "view 5"});
    ColmapOptions bad = o;
    bad.step_timeout_s = 0.0;
    testing::expect_invalid([&] { run_colmap(scene.images, {4, 7}, bad); }, {"step_timeout_s"});
    bad = o;
    bad.camera_model = "OPENCV";
    testing::expect_invalid([&] { run_colmap(scene.images, {4, 7}, bad); }, {"OPENCV"});
    bad = o;
    bad.num_threads = 0;
    testing::expect_invalid([&] { run_colmap(scene.images, {4, 7}, bad); }, {"num_threads"});
    bad = o;
    bad.work_root = scene.dir.file("missing");
    testing::expect_invalid([&] { run_colmap(scene.images, {4, 7}, bad); }, {"missing"});
    EXPECT_FALSE(fs::exists(scene.dir.file("calls.txt"))); // nothing ran
}

// --- A real run -------------------------------------------------------------------------------

// Views of the box [-0.5, 0.5]^3 from azimuths 30, 40, 50, ... degrees, each face a texture of
// random coloured discs of several sizes (blob-like features for SIFT), ray cast per pixel with
// 2x2 supersampling over a plain grey background.
std::vector<geom::Camera> render_box_views(const std::string& folder, int views, int width,
                                           int height) {
    constexpr int kTex = 256;
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    std::vector<std::vector<Eigen::Vector3d>> textures(6);
    for (auto& tex : textures) {
        tex.assign(kTex * kTex, Eigen::Vector3d(0.9, 0.9, 0.9));
        for (int i = 0; i < 400; ++i) {
            const double cu = unit(rng) * kTex, cv = unit(rng) * kTex;
            const double r = kTex * (0.005 + 0.03 * unit(rng) * unit(rng));
            const Eigen::Vector3d colour(unit(rng), unit(rng), unit(rng));
            for (int v = std::max(0, int(cv - r)); v < std::min(kTex, int(cv + r) + 1); ++v)
                for (int u = std::max(0, int(cu - r)); u < std::min(kTex, int(cu + r) + 1); ++u)
                    if ((u + 0.5 - cu) * (u + 0.5 - cu) + (v + 0.5 - cv) * (v + 0.5 - cv) < r * r)
                        tex[static_cast<size_t>(v * kTex + u)] = colour;
        }
    }
    auto shade = [&](const Eigen::Vector3d& origin, const Eigen::Vector3d& dir) -> Eigen::Vector3d {
        double t_near = -1e9, t_far = 1e9;
        int axis = -1;
        for (int k = 0; k < 3; ++k) {
            const double t0 = (-0.5 - origin[k]) / dir[k], t1 = (0.5 - origin[k]) / dir[k];
            const double lo = std::min(t0, t1), hi = std::max(t0, t1);
            if (lo > t_near) {
                t_near = lo;
                axis = k;
            }
            t_far = std::min(t_far, hi);
        }
        if (t_near > t_far || t_near < 0.0)
            return Eigen::Vector3d(0.5, 0.5, 0.5);
        const Eigen::Vector3d p = origin + t_near * dir;
        const size_t face = static_cast<size_t>(2 * axis + (p[axis] > 0.0 ? 1 : 0));
        const int u = std::clamp(int((p[(axis + 1) % 3] + 0.5) * kTex), 0, kTex - 1);
        const int v = std::clamp(int((p[(axis + 2) % 3] + 0.5) * kTex), 0, kTex - 1);
        // Faces differ in brightness, as under a light.
        return textures[face][static_cast<size_t>(v * kTex + u)] * (0.6 + 0.15 * axis);
    };
    std::vector<geom::Camera> cameras;
    const double fov = 40.0 * M_PI / 180.0;
    for (int view = 0; view < views; ++view) {
        const double az = (30.0 + 10.0 * view) * M_PI / 180.0, el = 30.0 * M_PI / 180.0;
        const Eigen::Vector3d eye =
            2.2 *
            Eigen::Vector3d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
        const geom::Camera cam = geom::Camera::look_at(
            eye, Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ(), fov, width, height);
        Image img(width, height, 3);
        for (int y = 0; y < height; ++y)
            for (int x = 0; x < width; ++x) {
                Eigen::Vector3d sum = Eigen::Vector3d::Zero();
                for (int s = 0; s < 4; ++s)
                    sum += shade(cam.centre(),
                                 cam.direction(x + 0.25 + 0.5 * (s % 2), y + 0.25 + 0.5 * (s / 2)));
                for (int c = 0; c < 3; ++c)
                    img.at(x, y, c) = static_cast<std::uint8_t>(
                        std::lround(std::clamp(sum[c] / 4.0, 0.0, 1.0) * 255.0));
            }
        char name[16];
        std::snprintf(name, sizeof name, "%03d.png", view);
        write_png(folder + "/" + name, img);
        cameras.push_back(cam);
    }
    return cameras;
}

TEST(ColmapRunner, RealColmapEndsWithADefiniteStatus) {
    if (find_executable("colmap").empty())
        GTEST_SKIP() << "Debian's colmap is not installed (apt-get install colmap, or "
                        "scripts/install-deps.sh); the real run is skipped";
    ScratchDir dir;
    fs::create_directories(dir.file("images"));
    const std::vector<geom::Camera> truth = render_box_views(dir.file("images"), 3, 320, 240);
    ColmapOptions o;
    o.work_root = dir.str();
    o.step_timeout_s = 120.0;
    const ColmapResult r = run_colmap(dir.file("images"), {0, 1, 2}, o);
    // Registered or failed, both are fine; a crash of COLMAP would still be a status here.
    std::cout << "colmap: " << colmap_status_name(r.status) << " (" << r.reason << ") in "
              << r.wall_s << " s\n";
    EXPECT_TRUE(r.status == ColmapStatus::ok || r.status == ColmapStatus::no_model ||
                r.status == ColmapStatus::crashed || r.status == ColmapStatus::exit_code)
        << colmap_status_name(r.status) << ": " << r.reason << "\n"
        << r.log_tail;
    ASSERT_EQ(r.cameras.size(), 3u);
    for (const auto& c : r.cameras) {
        if (c) {
            EXPECT_EQ(c->width, 320);
        }
    }
    // For information only (not asserted): relative rotation errors against the truth.
    for (size_t i = 0; i < 3; ++i)
        for (size_t j = i + 1; j < 3; ++j)
            if (r.cameras[i] && r.cameras[j]) {
                const Eigen::Matrix3d rel_est = r.cameras[i]->R * r.cameras[j]->R.transpose();
                const Eigen::Matrix3d rel_gt = truth[i].R * truth[j].R.transpose();
                const double c =
                    std::clamp(((rel_est * rel_gt.transpose()).trace() - 1.0) / 2.0, -1.0, 1.0);
                std::cout << "  relative rotation error " << i << "-" << j << ": "
                          << std::acos(c) * 180.0 / M_PI << " deg; focal " << r.cameras[i]->K(0, 0)
                          << " px (truth " << truth[i].K(0, 0) << ")\n";
            }
    for (const auto& e : fs::directory_iterator(dir.str()))
        EXPECT_EQ(e.path().filename().string().rfind("gcray-colmap-", 0), std::string::npos);
}

} // namespace
} // namespace gcray::io
