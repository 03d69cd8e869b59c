// COLMAP text model: write -> read round trips of random cameras (R within 1e-12 through the
// quaternion), the hand-computed quaternion of a 90-degree turn, the camera models COLMAP's
// mapper writes (distortion dropped with a warning), points3D.txt, and errors naming the file and
// line for malformed input.
#include "io/colmap_text.hpp"

#include "io_test_support.hpp"

#include <cmath>
#include <random>

using gcray::geom::Camera;
using gcray::io::ColmapPoint;
using gcray::io::read_colmap_text;
using gcray::io::write_colmap_text;
using gcray::io::testing::expect_invalid;
using gcray::io::testing::expect_same_views;
using gcray::io::testing::random_views;
using gcray::io::testing::read_text;
using gcray::io::testing::ScratchDir;
using gcray::io::testing::write_text;

namespace {

Camera square_camera() {
    Camera c;
    c.width = 64;
    c.height = 48;
    c.K << 100, 0, 32, 0, 90, 24, 0, 0, 1;
    return c;
}

// The data line (first line not starting with '#') of a file.
std::string first_data_line(const std::string& text) {
    size_t pos = 0;
    while (pos < text.size()) {
        const size_t end = text.find('\n', pos);
        const std::string line = text.substr(pos, end - pos);
        if (!line.empty() && line[0] != '#')
            return line;
        pos = end + 1;
    }
    return "";
}

void write_model(const ScratchDir& dir, const std::string& cameras, const std::string& images,
                 const std::string& points = "") {
    write_text(dir.file("cameras.txt"), cameras);
    write_text(dir.file("images.txt"), images);
    write_text(dir.file("points3D.txt"), points);
}

} // namespace

TEST(ColmapText, RandomCamerasRoundTrip) {
    ScratchDir dir;
    std::mt19937_64 rng(21);
    const auto views = random_views(rng, 8);
    write_colmap_text(dir.str(), views);
    const auto model = read_colmap_text(dir.str());
    EXPECT_TRUE(model.cameras.warnings.empty());
    EXPECT_EQ(model.image_ids, (std::vector<int>{1, 2, 3, 4, 5, 6, 7, 8}));
    expect_same_views(views, model.cameras.views, 1e-12);
    EXPECT_EQ(dir.entries(),
              (std::vector<std::string>{"cameras.txt", "images.txt", "points3D.txt"}));
}

TEST(ColmapText, IdentityCameraLines) {
    ScratchDir dir;
    Camera c = square_camera();
    c.t = {0.5, -0.25, 2};
    write_colmap_text(dir.str(), {{"000.png", c}});
    EXPECT_EQ(first_data_line(read_text(dir.file("cameras.txt"))), "1 PINHOLE 64 48 100 90 32 24");
    EXPECT_EQ(first_data_line(read_text(dir.file("images.txt"))),
              "1 1 0 0 0 0.5 -0.25 2 1 000.png");
    // Each image line is followed by its (empty) POINTS2D line.
    EXPECT_NE(read_text(dir.file("images.txt")).find("000.png\n\n"), std::string::npos);
}

TEST(ColmapText, QuarterTurnAboutYHasTheHandComputedQuaternion) {
    // R = rotation by +90 degrees about y: x -> -z, z -> x. Hamilton q = (cos 45, 0, sin 45, 0).
    ScratchDir dir;
    Camera c = square_camera();
    c.R << 0, 0, 1, 0, 1, 0, -1, 0, 0;
    c.t = {0, 0, 2};
    write_colmap_text(dir.str(), {{"a.png", c}});
    std::istringstream line(first_data_line(read_text(dir.file("images.txt"))));
    int id = 0;
    double qw, qx, qy, qz, tx, ty, tz;
    line >> id >> qw >> qx >> qy >> qz >> tx >> ty >> tz;
    const double h = std::sqrt(0.5);
    EXPECT_NEAR(qw, h, 1e-15);
    EXPECT_NEAR(qx, 0.0, 1e-15);
    EXPECT_NEAR(qy, h, 1e-15);
    EXPECT_NEAR(qz, 0.0, 1e-15);
    EXPECT_EQ(tz, 2.0);
    // And reading that quaternion gives R back.
    const auto model = read_colmap_text(dir.str());
    EXPECT_LE((model.cameras.views[0].camera.R - c.R).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(ColmapText, ReadsModelsColmapWritesAndWarnsAboutDistortion) {
    ScratchDir dir;
    // The example of COLMAP's format page (6-digit quaternions), plus RADIAL and OPENCV.
    write_model(dir,
                "# Camera list with one line of data per camera:\n"
                "1 SIMPLE_PINHOLE 3072 2304 2559.81 1536 1152\n"
                "2 PINHOLE 3072 2304 2560.56 2560.56 1536 1152\n"
                "3 SIMPLE_RADIAL 3072 2304 2559.69 1536 1152 -0.0218531\n"
                "4 RADIAL 100 80 90 50 40 0 0\n"
                "5 OPENCV 100 80 90 91 50 40 0.1 0 0 0.002\n",
                "# Image list with two lines of data per image:\n"
                "1 0.851773 0.0165051 0.503764 -0.142941 -0.737434 1.02973 3.74354 1 P1.JPG\n"
                "2362.39 248.498 58396 1784.7 268.254 59027 1784.7 268.254 -1\n"
                "2 0.851773 0.0165051 0.503764 -0.142941 -0.737434 1.02973 3.74354 3 P2.JPG\n"
                "1190.83 663.957 23056 1258.77 640.354 59070\n"
                "3 1 0 0 0 0 0 1 4 P3.JPG\n"
                "\n"
                "7 1 0 0 0 0 0 1 5 P4.JPG\n"
                "\n",
                "63390 1.67241 0.292931 0.609726 115 121 122 1.33927 16 6542 15 7345\n");
    const auto model = read_colmap_text(dir.str());
    ASSERT_EQ(model.cameras.views.size(), 4u);
    EXPECT_EQ(model.image_ids, (std::vector<int>{1, 2, 3, 7}));
    const Camera& a = model.cameras.views[0].camera;
    EXPECT_EQ(model.cameras.views[0].image, "P1.JPG");
    EXPECT_EQ(a.width, 3072);
    EXPECT_EQ(a.K(0, 0), 2559.81);
    EXPECT_EQ(a.K(1, 1), 2559.81); // SIMPLE_PINHOLE: one focal length
    EXPECT_EQ(a.K(0, 2), 1536.0);
    EXPECT_TRUE(gcray::geom::is_rotation(a.R, 1e-12)); // 6-digit q normalised before use
    EXPECT_EQ(a.t, Eigen::Vector3d(-0.737434, 1.02973, 3.74354));
    EXPECT_EQ(model.cameras.views[1].camera.K(0, 0), 2559.69);
    const Camera& d = model.cameras.views[3].camera;
    EXPECT_EQ(d.K(0, 0), 90.0);
    EXPECT_EQ(d.K(1, 1), 91.0);
    EXPECT_EQ(d.K(1, 2), 40.0);
    // SIMPLE_RADIAL (k != 0) and OPENCV (k1, p2 != 0) warn; RADIAL with zeros does not.
    ASSERT_EQ(model.cameras.warnings.size(), 2u);
    EXPECT_NE(model.cameras.warnings[0].find("SIMPLE_RADIAL"), std::string::npos);
    EXPECT_NE(model.cameras.warnings[1].find("OPENCV"), std::string::npos);
    EXPECT_NE(model.cameras.warnings[1].find("p2="), std::string::npos);
    ASSERT_EQ(model.points.size(), 1u);
    EXPECT_EQ(model.points[0].xyz, Eigen::Vector3d(1.67241, 0.292931, 0.609726));
    EXPECT_EQ(model.points[0].rgb[2], 122);
}

TEST(ColmapText, PointsRoundTrip) {
    ScratchDir dir;
    std::mt19937_64 rng(22);
    ColmapPoint p;
    p.xyz = {0.1, -2.5, 1.0 / 3.0};
    p.rgb = {{1, 2, 250}};
    p.error = 0.75;
    write_colmap_text(dir.str(), random_views(rng, 2), {p, ColmapPoint{}});
    const auto model = read_colmap_text(dir.str());
    ASSERT_EQ(model.points.size(), 2u);
    EXPECT_EQ(model.points[0].xyz, p.xyz);
    EXPECT_EQ(model.points[0].rgb, p.rgb);
    EXPECT_EQ(model.points[0].error, 0.75);
    EXPECT_EQ(model.points[1].xyz, Eigen::Vector3d::Zero());
}

TEST(ColmapText, MalformedInputNamesFileAndLine) {
    ScratchDir dir;
    const std::string cams = "1 PINHOLE 64 48 100 100 32 24\n";
    const std::string cameras_txt = dir.file("cameras.txt");
    const std::string images_txt = dir.file("images.txt");
    const std::string points_txt = dir.file("points3D.txt");
    expect_invalid([&] { read_colmap_text(dir.str()); }, {cameras_txt, "no such file"});

    write_model(dir, "# c\n1 PINHOLE 64 48 100 100 32\n", "");
    expect_invalid([&] { read_colmap_text(dir.str()); },
                   {cameras_txt + ":2", "too few fields", "PINHOLE needs 4"});
    write_model(dir, "1 PINHOLE 64\n", "");
    expect_invalid([&] { read_colmap_text(dir.str()); }, {cameras_txt + ":1", "too few fields"});
    write_model(dir, "1 FISHEYE 64 48 100 32 24\n", "");
    expect_invalid([&] { read_colmap_text(dir.str()); }, {cameras_txt + ":1", "unsupported"});
    write_model(dir, "1 PINHOLE 64 48 nan 100 32 24\n", "");
    expect_invalid([&] { read_colmap_text(dir.str()); }, {cameras_txt + ":1", "not finite"});
    write_model(dir, "1 PINHOLE 64 48 1x 100 32 24\n", "");
    expect_invalid([&] { read_colmap_text(dir.str()); }, {cameras_txt + ":1", "not a number"});
    write_model(dir, "1 PINHOLE 64 48 -100 100 32 24\n", "1 1 0 0 0 0 0 1 1 a.png\n\n");
    expect_invalid([&] { read_colmap_text(dir.str()); }, {images_txt + ":1", "focal"});
    write_model(dir, cams + cams, "");
    expect_invalid([&] { read_colmap_text(dir.str()); }, {cameras_txt + ":2", "duplicate"});
    write_model(dir, "1 PINHOLE 0 48 100 100 32 24\n", "");
    expect_invalid([&] { read_colmap_text(dir.str()); }, {cameras_txt + ":1", "WIDTH"});

    write_model(dir, cams, "1 1 0 0 0 0 0 1 2 a.png\n\n");
    expect_invalid([&] { read_colmap_text(dir.str()); },
                   {images_txt + ":1", "CAMERA_ID 2 is not in cameras.txt"});
    write_model(dir, cams, "1 1 0 0 0 0 0 1 1\n\n");
    expect_invalid([&] { read_colmap_text(dir.str()); }, {images_txt + ":1", "too few fields"});
    write_model(dir, cams, "1 0 0 0 0 0 0 1 1 a.png\n\n");
    expect_invalid([&] { read_colmap_text(dir.str()); }, {images_txt + ":1", "unit length"});
    write_model(dir, cams, "1 1 0 0 0 0 0 1 1 a.png\n\n1 1 0 0 0 0 0 1 1 b.png\n\n");
    expect_invalid([&] { read_colmap_text(dir.str()); }, {images_txt + ":3", "duplicate"});
    // POINTS2D lines left out: the second image line lands where a POINTS2D line should be.
    write_model(dir, cams, "1 1 0 0 0 0 0 1 1 a.png\n2 1 0 0 0 0 0 1 1 b.png\n");
    expect_invalid([&] { read_colmap_text(dir.str()); }, {images_txt + ":2", "POINTS2D"});
    write_model(dir, cams, "1 1 0 0 0 0 0 1 1 my image.png\n\n");
    expect_invalid([&] { read_colmap_text(dir.str()); }, {images_txt + ":1", "too many"});

    write_model(dir, cams, "1 1 0 0 0 0 0 1 1 a.png\n\n", "1 0 0 0 255 255\n");
    expect_invalid([&] { read_colmap_text(dir.str()); }, {points_txt + ":1", "too few fields"});
    write_model(dir, cams, "1 1 0 0 0 0 0 1 1 a.png\n\n", "1 0 0 0 255 255 256 0\n");
    expect_invalid([&] { read_colmap_text(dir.str()); }, {points_txt + ":1", "colour"});
    std::filesystem::remove(points_txt);
    expect_invalid([&] { read_colmap_text(dir.str()); }, {points_txt, "no such file"});
}

TEST(ColmapText, WriterRejectsWhatColmapCannotHold) {
    ScratchDir dir;
    Camera c = square_camera();
    expect_invalid(
        [&] {
            write_colmap_text(dir.str(), {{"my image.png", c}});
        },
        {"camera 0", "whitespace"});
    c.K(0, 1) = 0.5;
    expect_invalid([&] { write_colmap_text(dir.str(), {{"a.png", c}}); }, {"camera 0", "skew"});
    c.K(0, 1) = 0.0;
    c.R(1, 1) = -1.0;
    expect_invalid([&] { write_colmap_text(dir.str(), {{"a.png", c}}); }, {"camera 0", "rotation"});
    EXPECT_TRUE(dir.entries().empty());
    expect_invalid(
        [&] {
            write_colmap_text(dir.file("missing"), {{"a.png", square_camera()}});
        },
        {"missing", "does not exist"});
}

// COLMAP's own output can register an image with a degenerate camera (its bundle adjustment left
// a focal length negative): strict reading refuses the model, drop_invalid_cameras reads the
// rest and says which image it left out.
TEST(ColmapText, DropInvalidCamerasLeavesOutOnlyThoseImages) {
    ScratchDir dir;
    write_model(dir, "1 SIMPLE_PINHOLE 64 48 100 32 24\n2 SIMPLE_PINHOLE 64 48 -1.2e7 32 24\n",
                "1 1 0 0 0 0 0 1 1 a.png\n\n"
                "2 1 0 0 0 0 0 1 2 b.png\n1 2 -1\n"
                "3 1 0 0 0 0.5 0 1 1 c.png\n\n");
    expect_invalid([&] { read_colmap_text(dir.str()); }, {dir.file("images.txt") + ":3", "focal"});
    gcray::io::ColmapReadOptions options;
    options.drop_invalid_cameras = true;
    const auto model = read_colmap_text(dir.str(), options);
    ASSERT_EQ(model.cameras.views.size(), 2u);
    EXPECT_EQ(model.cameras.views[0].image, "a.png");
    EXPECT_EQ(model.cameras.views[1].image, "c.png");
    EXPECT_EQ(model.cameras.views[1].camera.t.x(), 0.5); // TX of its line
    EXPECT_EQ(model.image_ids, (std::vector<int>{1, 3}));
    ASSERT_EQ(model.cameras.warnings.size(), 1u);
    EXPECT_NE(model.cameras.warnings[0].find("images.txt:3: image 2"), std::string::npos)
        << model.cameras.warnings[0];
    EXPECT_NE(model.cameras.warnings[0].find("left out"), std::string::npos);
}
