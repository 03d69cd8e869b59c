// nerfstudio transforms.json: write -> read round trips (shared and per-frame intrinsics), the
// hand-computed camera-to-world matrix of an identity camera and of a 90-degree turn (OpenGL axes:
// y and z flipped), files as nerfstudio writes them, and errors naming file, frame and field.
#include "io/transforms_json.hpp"

#include "io_test_support.hpp"

#include <nlohmann/json.hpp>

#include <random>

using gcray::geom::Camera;
using gcray::io::read_transforms_json;
using gcray::io::write_transforms_json;
using gcray::io::testing::expect_invalid;
using gcray::io::testing::expect_same_views;
using gcray::io::testing::random_views;
using gcray::io::testing::read_text;
using gcray::io::testing::ScratchDir;
using gcray::io::testing::write_text;
using json = nlohmann::json;

namespace {

Camera square_camera() {
    Camera c;
    c.width = 64;
    c.height = 48;
    c.K << 100, 0, 32, 0, 90, 24, 0, 0, 1;
    return c;
}

Eigen::Matrix4d matrix_of(const json& m) {
    Eigen::Matrix4d M;
    for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c)
            M(r, c) = m.at(static_cast<size_t>(r)).at(static_cast<size_t>(c)).get<double>();
    return M;
}

const char* kFrame = R"({"file_path": "images/000.png",
    "transform_matrix": [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 2], [0, 0, 0, 1]]})";

std::string file_with(const std::string& top, const std::string& frame = kFrame) {
    return "{" + top + (top.empty() ? "" : ", ") + "\"frames\": [" + kFrame + ", " + frame + "]}";
}

const std::string kIntrinsics = R"("fl_x": 100, "fl_y": 90, "cx": 32, "cy": 24, "w": 64, "h": 48)";

} // namespace

TEST(TransformsJson, SharedIntrinsicsRoundTrip) {
    ScratchDir dir;
    std::mt19937_64 rng(31);
    auto views = random_views(rng, 6);
    for (auto& v : views) { // one physical camera: K and size shared
        v.camera.K = views[0].camera.K;
        v.camera.width = views[0].camera.width;
        v.camera.height = views[0].camera.height;
    }
    write_transforms_json(dir.file("transforms.json"), views);
    const json root = json::parse(read_text(dir.file("transforms.json")));
    EXPECT_EQ(root.at("fl_x").get<double>(), views[0].camera.K(0, 0)); // at the top level
    EXPECT_FALSE(root.at("frames").at(0).contains("fl_x"));
    const auto back = read_transforms_json(dir.file("transforms.json"));
    EXPECT_TRUE(back.warnings.empty());
    expect_same_views(views, back.views, 1e-12);
}

TEST(TransformsJson, PerFrameIntrinsicsRoundTrip) {
    ScratchDir dir;
    std::mt19937_64 rng(32);
    const auto views = random_views(rng, 8);
    write_transforms_json(dir.file("transforms.json"), views);
    const json root = json::parse(read_text(dir.file("transforms.json")));
    EXPECT_FALSE(root.contains("fl_x"));
    EXPECT_TRUE(root.at("frames").at(3).contains("fl_x"));
    expect_same_views(views, read_transforms_json(dir.file("transforms.json")).views, 1e-12);
}

TEST(TransformsJson, HandComputedTransformMatrices) {
    ScratchDir dir;
    // Identity camera at t = (0, 0, 2): centre (0, 0, -2), OpenGL axes = OpenCV axes with y, z
    // negated, so the rotation part is diag(1, -1, -1).
    Camera a = square_camera();
    a.t = {0, 0, 2};
    // R = +90 degrees about y, t = (0, 0, 2): centre c = -R^T t = (2, 0, 0). The columns of R^T
    // (camera axes in the world) are x = (0, 0, 1), y = (0, 1, 0), z = (-1, 0, 0); flipping y, z:
    //   [[0, 0, 1, 2], [0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1]].
    Camera b = square_camera();
    b.R << 0, 0, 1, 0, 1, 0, -1, 0, 0;
    b.t = {0, 0, 2};
    write_transforms_json(dir.file("t.json"), {{"a.png", a}, {"b.png", b}});
    const json root = json::parse(read_text(dir.file("t.json")));
    Eigen::Matrix4d expect_a, expect_b;
    expect_a << 1, 0, 0, 0, 0, -1, 0, 0, 0, 0, -1, -2, 0, 0, 0, 1;
    expect_b << 0, 0, 1, 2, 0, -1, 0, 0, 1, 0, 0, 0, 0, 0, 0, 1;
    EXPECT_LE((matrix_of(root["frames"][0]["transform_matrix"]) - expect_a).cwiseAbs().maxCoeff(),
              1e-15);
    EXPECT_LE((matrix_of(root["frames"][1]["transform_matrix"]) - expect_b).cwiseAbs().maxCoeff(),
              1e-15);
    EXPECT_EQ(root["frames"][1]["file_path"], "b.png");
    EXPECT_EQ(root["camera_model"], "OPENCV");
    // Both describe one viewing direction: OpenCV's +z (R^T e_z = (-1, 0, 0), towards the
    // origin) is OpenGL's -z, the negated third column.
    const Eigen::Vector3d gl_forward = -expect_b.block<3, 1>(0, 2);
    EXPECT_EQ(gl_forward, Eigen::Vector3d(b.R.transpose() * Eigen::Vector3d::UnitZ()));
}

TEST(TransformsJson, ReadsNerfstudioStyleFiles) {
    ScratchDir dir;
    const std::string p = dir.file("transforms.json");
    // Top-level intrinsics with distortion, sizes as floats, a 3x4 matrix, one frame overriding
    // fl_x, and keys we do not use.
    write_text(p, R"({"camera_model": "OPENCV", "fl_x": 100, "fl_y": 90, "cx": 32, "cy": 24,
        "w": 64.0, "h": 48, "k1": 0.01, "k2": 0, "p1": 0, "p2": 0,
        "applied_transform": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]],
        "frames": [
          {"file_path": "images/frame_00001.png", "colmap_im_id": 1,
           "transform_matrix": [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, -2]]},
          {"file_path": "images/frame_00002.png", "fl_x": 120,
           "transform_matrix": [[0, 0, 1, 2], [0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1]]}]})");
    const auto set = read_transforms_json(p);
    ASSERT_EQ(set.views.size(), 2u);
    const Camera& a = set.views[0].camera;
    EXPECT_EQ(a.width, 64);
    EXPECT_EQ(a.K(0, 0), 100.0);
    EXPECT_EQ(a.K(1, 1), 90.0);
    EXPECT_LE((a.R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-15);
    EXPECT_LE((a.t - Eigen::Vector3d(0, 0, 2)).cwiseAbs().maxCoeff(), 1e-15);
    const Camera& b = set.views[1].camera;
    EXPECT_EQ(b.K(0, 0), 120.0);
    Eigen::Matrix3d Ry;
    Ry << 0, 0, 1, 0, 1, 0, -1, 0, 0;
    EXPECT_LE((b.R - Ry).cwiseAbs().maxCoeff(), 1e-15);
    EXPECT_LE((b.t - Eigen::Vector3d(0, 0, 2)).cwiseAbs().maxCoeff(), 1e-15);
    // k1 = 0.01 is dropped, once per frame, with a warning naming the frame.
    ASSERT_EQ(set.warnings.size(), 2u);
    EXPECT_NE(set.warnings[0].find("frame 0"), std::string::npos);
    EXPECT_NE(set.warnings[0].find("k1=0.01"), std::string::npos);
}

TEST(TransformsJson, Float32RotationIsAcceptedAndProjected) {
    ScratchDir dir;
    const std::string p = dir.file("t.json");
    // Entries rounded to float precision (~3e-8), as Blender writes them.
    write_text(p, "{" + kIntrinsics + R"(, "frames": [{"file_path": "r_0",
        "transform_matrix": [[0.9999021887779236, 0.004192245192825794, -0.013345719315111637, 0],
                             [-0.013988681137561798, 0.2996590733528137, -0.95394366979599, 3.8],
                             [-4.656612873077393e-10, 0.9540371894836426, 0.29968830943107605, 1.2],
                             [0, 0, 0, 1]]}]})");
    const auto set = read_transforms_json(p);
    EXPECT_TRUE(gcray::geom::is_rotation(set.views[0].camera.R, 1e-14));
}

TEST(TransformsJson, BadInputNamesFileFrameAndField) {
    ScratchDir dir;
    const std::string p = dir.file("transforms.json");
    expect_invalid([&] { read_transforms_json(p); }, {p, "no such file"});
    write_text(p, "{\"frames\": [}");
    expect_invalid([&] { read_transforms_json(p); }, {p, "malformed JSON"});
    write_text(p, "{" + kIntrinsics + "}");
    expect_invalid([&] { read_transforms_json(p); }, {p, "\"frames\"", "missing"});

    struct Case {
        std::string top, frame;
        std::vector<std::string> parts;
    };
    const std::string m = R"("transform_matrix": [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 2]])";
    const std::vector<Case> cases = {
        {R"("fl_y": 90, "cx": 32, "cy": 24, "w": 64, "h": 48)",
         R"({"file_path": "b.png", )" + m + "}",
         {"frame 0", "\"fl_x\"", "missing"}},
        {kIntrinsics, "{" + m + "}", {"frame 1", "\"file_path\"", "missing"}},
        {kIntrinsics, R"({"file_path": "b.png"})", {"frame 1", "\"transform_matrix\"", "missing"}},
        {kIntrinsics, R"({"file_path": "b.png", "fl_x": -5, )" + m + "}", {"frame 1", "focal"}},
        {kIntrinsics,
         R"({"file_path": "b.png", "w": 64.5, )" + m + "}",
         {"frame 1", "\"w\"", "integer"}},
        {kIntrinsics,
         R"({"file_path": "b.png", "cx": "32", )" + m + "}",
         {"frame 1", "\"cx\"", "number"}},
        {kIntrinsics,
         R"({"file_path": "b.png", "transform_matrix": [[2, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 2]]})",
         {"frame 1", "transform_matrix", "not a rotation"}},
        {kIntrinsics,
         R"({"file_path": "b.png", "transform_matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, -1, 2]]})",
         {"frame 1", "transform_matrix", "det"}},
        {kIntrinsics,
         R"({"file_path": "b.png", "transform_matrix": [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 2], [0, 0, 1, 1]]})",
         {"frame 1", "last row"}},
        {kIntrinsics,
         R"({"file_path": "b.png", "transform_matrix": [[1, 0, 0], [0, -1, 0]]})",
         {"frame 1", "transform_matrix", "4x4"}},
        {kIntrinsics + R"(, "camera_model": "OPENCV_FISHEYE")",
         R"({"file_path": "b.png", )" + m + "}",
         {"frame 0", "camera_model", "perspective"}},
    };
    for (const Case& c : cases) {
        SCOPED_TRACE(c.frame);
        write_text(p, file_with(c.top, c.frame));
        std::vector<std::string> parts = c.parts;
        parts.push_back(p);
        expect_invalid([&] { read_transforms_json(p); }, parts);
    }
}

TEST(TransformsJson, WriterRejectsSkewAndBadCameras) {
    ScratchDir dir;
    const std::string p = dir.file("t.json");
    Camera c = square_camera();
    c.K(0, 1) = 1.0;
    expect_invalid([&] { write_transforms_json(p, {{"a.png", c}}); }, {p, "camera 0", "skew"});
    c.K(0, 1) = 0.0;
    c.t.x() = std::numeric_limits<double>::infinity();
    expect_invalid([&] { write_transforms_json(p, {{"a.png", c}}); }, {p, "camera 0", "t"});
    EXPECT_TRUE(dir.entries().empty());
}
