// cameras.json: exact write -> read round trips of random cameras, the layout a person reads, and
// an error naming the file, the camera and the field for each kind of malformed input.
#include "io/cameras_json.hpp"

#include "io_test_support.hpp"

#include <cmath>
#include <random>

using gcray::geom::Camera;
using gcray::io::read_cameras_json;
using gcray::io::ViewCamera;
using gcray::io::write_cameras_json;
using gcray::io::testing::expect_invalid;
using gcray::io::testing::expect_same_views;
using gcray::io::testing::random_views;
using gcray::io::testing::read_text;
using gcray::io::testing::ScratchDir;
using gcray::io::testing::write_text;

namespace {

// One valid camera entry with one field's text replaced (or removed when value is empty).
std::string camera_file(const std::string& key = "", const std::string& value = "") {
    std::vector<std::pair<std::string, std::string>> fields = {
        {"image", "\"images/000.png\""},
        {"width", "64"},
        {"height", "48"},
        {"K", "[[100, 0, 32], [0, 100, 24], [0, 0, 1]]"},
        {"R", "[[1, 0, 0], [0, 1, 0], [0, 0, 1]]"},
        {"t", "[0, 0, 1]"}};
    std::string entry;
    for (const auto& [k, v] : fields) {
        const std::string text = k == key ? value : v;
        if (text.empty())
            continue;
        entry += (entry.empty() ? "" : ", ") + ("\"" + k + "\": " + text);
    }
    // Camera 0 is always valid, so errors must name camera 1.
    return "{\"version\": 1, \"cameras\": [{\"image\": \"a.png\", \"width\": 8, \"height\": 8, "
           "\"K\": [[1,0,4],[0,1,4],[0,0,1]], \"R\": [[1,0,0],[0,1,0],[0,0,1]], \"t\": [0,0,1]}, "
           "{" +
           entry + "}]}";
}

} // namespace

TEST(CamerasJson, RandomCamerasRoundTripExactly) {
    ScratchDir dir;
    std::mt19937_64 rng(11);
    auto views = random_views(rng, 8);
    views[3].camera.K(0, 1) = 0.25; // our format keeps skew
    write_cameras_json(dir.file("cameras.json"), views);
    const auto back = read_cameras_json(dir.file("cameras.json"));
    EXPECT_TRUE(back.warnings.empty());
    // Shortest round-trip decimals: every double comes back bit for bit.
    expect_same_views(views, back.views, 0.0);
    EXPECT_EQ(dir.entries(), std::vector<std::string>{"cameras.json"});
}

TEST(CamerasJson, LayoutHasVersionAndReadableFields) {
    ScratchDir dir;
    Camera c;
    c.width = 64;
    c.height = 48;
    c.K << 100, 0, 32, 0, 100, 24, 0, 0, 1;
    c.t = {0, 0, 1};
    write_cameras_json(dir.file("c.json"), {{"images/000.png", c}});
    const std::string text = read_text(dir.file("c.json"));
    for (const char* part : {"\"version\": 1", "\"format\": \"gcray.cameras\"",
                             "\"image\": \"images/000.png\"", "\"width\": 64", "\"height\": 48"})
        EXPECT_NE(text.find(part), std::string::npos) << part << " not in\n" << text;
    // Fields in the documented order, not alphabetical.
    EXPECT_LT(text.find("\"image\""), text.find("\"K\""));
    EXPECT_LT(text.find("\"K\""), text.find("\"t\""));
}

TEST(CamerasJson, HandWrittenFileReads) {
    ScratchDir dir;
    write_text(dir.file("c.json"), camera_file());
    const auto set = read_cameras_json(dir.file("c.json"));
    ASSERT_EQ(set.views.size(), 2u);
    const Camera& c = set.views[1].camera;
    EXPECT_EQ(set.views[1].image, "images/000.png");
    EXPECT_EQ(c.width, 64);
    EXPECT_EQ(c.height, 48);
    EXPECT_EQ(c.K(0, 0), 100.0);
    EXPECT_EQ(c.K(1, 2), 24.0);
    EXPECT_EQ(c.R, Eigen::Matrix3d::Identity());
    EXPECT_EQ(c.t, Eigen::Vector3d(0, 0, 1));
}

TEST(CamerasJson, MissingAndMalformedFiles) {
    ScratchDir dir;
    const std::string p = dir.file("cameras.json");
    expect_invalid([&] { read_cameras_json(p); }, {p, "no such file"});
    write_text(p, "{\"version\": 1, \"cameras\": [");
    expect_invalid([&] { read_cameras_json(p); }, {p, "malformed JSON"});
    write_text(p, "[1, 2]");
    expect_invalid([&] { read_cameras_json(p); }, {p, "JSON object"});
    write_text(p, "{\"version\": 2, \"cameras\": []}");
    expect_invalid([&] { read_cameras_json(p); }, {p, "version", "unsupported"});
    write_text(p, "{\"cameras\": []}");
    expect_invalid([&] { read_cameras_json(p); }, {p, "\"version\"", "missing"});
    write_text(p, "{\"version\": 1, \"format\": \"other\", \"cameras\": []}");
    expect_invalid([&] { read_cameras_json(p); }, {p, "format"});
    write_text(p, "{\"version\": 1, \"cameras\": {}}");
    expect_invalid([&] { read_cameras_json(p); }, {p, "\"cameras\"", "array"});
}

TEST(CamerasJson, BadFieldsNameFileCameraAndField) {
    ScratchDir dir;
    const std::string p = dir.file("cameras.json");
    struct Case {
        std::string key, value;
        std::vector<std::string> parts;
    };
    const std::vector<Case> cases = {
        {"t", "", {"camera 1", "\"t\"", "missing"}},
        {"K", "", {"camera 1", "\"K\"", "missing"}},
        {"image", "\"\"", {"camera 1", "\"image\"", "empty"}},
        {"image", "3", {"camera 1", "\"image\"", "string"}},
        {"width", "\"64\"", {"camera 1", "\"width\"", "integer"}},
        {"width", "64.5", {"camera 1", "\"width\"", "integer"}},
        {"height", "0", {"camera 1", "\"height\"", "positive"}},
        {"t", "[0, 0]", {"camera 1", "\"t\"", "3 numbers"}},
        {"t", "[0, null, 1]", {"camera 1", "\"t\"[1]", "number"}},
        {"R", "[[1, 0, 0], [0, 1, 0]]", {"camera 1", "\"R\"", "3x3"}},
        {"R", "[[2, 0, 0], [0, 1, 0], [0, 0, 1]]", {"camera 1", "not a rotation"}},
        {"R", "[[1, 0, 0], [0, 1, 0], [0, 0, -1]]", {"camera 1", "det"}},
        {"R", "[[1, 1e-4, 0], [0, 1, 0], [0, 0, 1]]", {"camera 1", "not a rotation"}},
        {"K", "[[-100, 0, 32], [0, 100, 24], [0, 0, 1]]", {"camera 1", "focal"}},
        {"K", "[[100, 0, 32], [0, 0, 24], [0, 0, 1]]", {"camera 1", "focal"}},
        {"K", "[[100, 0, 32], [0, 100, 24], [0, 0, 2]]", {"camera 1", "pinhole"}},
    };
    for (const Case& c : cases) {
        SCOPED_TRACE(c.key + " = " + c.value);
        write_text(p, camera_file(c.key, c.value));
        std::vector<std::string> parts = c.parts;
        parts.push_back(p);
        expect_invalid([&] { read_cameras_json(p); }, parts);
    }
    // A number beyond double range is a parse error, not an inf that slips through.
    write_text(p, camera_file("t", "[0, 0, 1e999]"));
    expect_invalid([&] { read_cameras_json(p); }, {p, "malformed JSON", "overflow"});
    // JSON has no NaN; a file that writes it anyway (Python's json.dump does) is malformed.
    write_text(p, camera_file("t", "[0, NaN, 1]"));
    expect_invalid([&] { read_cameras_json(p); }, {p, "malformed JSON"});
}

TEST(CamerasJson, WriterRejectsBadCamerasAndWritesNothing) {
    ScratchDir dir;
    std::mt19937_64 rng(12);
    auto views = random_views(rng, 3);
    views[2].camera.t.y() = std::nan("");
    const std::string p = dir.file("cameras.json");
    expect_invalid([&] { write_cameras_json(p, views); }, {p, "camera 2", "t", "non-finite"});
    views[2].camera.t.y() = 0.0;
    views[1].camera.R(0, 0) = 3.0;
    expect_invalid([&] { write_cameras_json(p, views); }, {p, "camera 1", "rotation"});
    views[1].camera.R(0, 0) = views[0].camera.R(0, 0);
    views[1].camera.R = views[0].camera.R;
    views[0].image.clear();
    expect_invalid([&] { write_cameras_json(p, views); }, {p, "camera 0", "image"});
    EXPECT_TRUE(dir.entries().empty());
}
