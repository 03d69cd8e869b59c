// The on-disk scene layout: write -> load round trip of a rendered procedural scene, atomic
// placement (no half-written folder, no silent overwrite), the dataset index, and the loader's
// rejection of malformed scenes with errors naming the offending file.
#include "io/cameras_json.hpp"
#include "io/dataset.hpp"
#include "model/render/renderer.hpp"
#include "model/scenes/camera_sampling.hpp"
#include "tests/io/io_test_support.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <limits>

namespace {

namespace fs = std::filesystem;
using gcray::io::Scene;
using gcray::io::testing::expect_invalid;
using gcray::io::testing::ScratchDir;

// A rendered procedural scene of 3 views, 32 x 32, with masks, object and scene.json.
Scene rendered_scene(std::uint64_t seed = 5) {
    Scene s;
    const auto object = gcray::scenes::ProceduralObject::generate(seed);
    const auto cameras = gcray::scenes::sample_cameras(seed + 100, 3, 32, 32);
    gcray::render::Renderer renderer(gcray::test::context());
    const gcray::render::Views views = renderer.render(object, cameras);
    s.images = gcray::io::rgb_images(views);
    s.masks = gcray::io::mask_images(views);
    for (int i = 0; i < 3; ++i)
        s.cameras.push_back({gcray::io::image_name(i), cameras[static_cast<std::size_t>(i)]});
    s.object = object;
    s.object_seed = seed;
    gcray::io::SceneInfo info;
    info.source = "procedural";
    info.seed = seed;
    info.camera_seed = seed + 100;
    info.views = 3;
    info.width = info.height = 32;
    info.generator = "test_dataset";
    info.gt_surface = "object.json";
    s.info = info;
    return s;
}

TEST(Dataset, RoundTripOfARenderedScene) {
    ScratchDir dir;
    const Scene s = rendered_scene();
    const fs::path folder = dir.file("scene");
    gcray::io::write_scene(folder, s);
    EXPECT_EQ(dir.entries(), std::vector<std::string>{"scene"}); // no temporary left
    const gcray::io::LoadedScene loaded = gcray::io::load_scene(folder);
    ASSERT_EQ(loaded.scene.images.size(), 3u);
    ASSERT_TRUE(loaded.has_masks);
    EXPECT_FALSE(loaded.has_mesh);
    for (std::size_t i = 0; i < 3; ++i) {
        EXPECT_EQ(loaded.scene.images[i].data, s.images[i].data) << "image " << i;
        EXPECT_EQ(loaded.scene.masks[i].data, s.masks[i].data) << "mask " << i;
    }
    gcray::io::testing::expect_same_views(s.cameras, loaded.scene.cameras, 1e-12);
    ASSERT_TRUE(loaded.scene.object.has_value());
    EXPECT_EQ(loaded.scene.object_seed, 5u);
    // The object's flat layout is float; written as exact decimals it reads back bit for bit.
    EXPECT_TRUE(gcray::test::bit_identical(loaded.scene.object->to_flat_floats(),
                                           s.object->to_flat_floats()));
    ASSERT_TRUE(loaded.scene.info.has_value());
    EXPECT_EQ(loaded.scene.info->source, "procedural");
    EXPECT_EQ(loaded.scene.info->camera_seed, 105u);
    // Some pixels are foreground: the object is in view.
    int fg = 0;
    for (auto b : loaded.scene.masks[0].data)
        fg += b > 0;
    EXPECT_GT(fg, 10);
}

TEST(Dataset, ExistingSceneIsNotOverwrittenUnlessAsked) {
    ScratchDir dir;
    const fs::path folder = dir.file("scene");
    Scene s = rendered_scene();
    gcray::io::write_scene(folder, s);
    const std::string before = gcray::io::testing::read_text((folder / "cameras.json").string());
    Scene other = rendered_scene(6);
    expect_invalid([&] { gcray::io::write_scene(folder, other); },
                   {folder.string(), "already exists"});
    EXPECT_EQ(gcray::io::testing::read_text((folder / "cameras.json").string()), before);
    gcray::io::write_scene(folder, other, true);
    EXPECT_EQ(gcray::io::load_scene(folder).scene.object_seed, 6u);
    EXPECT_EQ(dir.entries(), std::vector<std::string>{"scene"});
}

TEST(Dataset, FailedWriteLeavesNothing) {
    ScratchDir dir;
    Scene s = rendered_scene();
    s.images.pop_back(); // 2 images for 3 cameras
    expect_invalid([&] { gcray::io::write_scene(dir.file("scene"), s); }, {"2 images for 3"});
    EXPECT_TRUE(dir.entries().empty());
}

TEST(Dataset, Index) {
    ScratchDir dir;
    gcray::io::write_scene(dir.file("b"), rendered_scene());
    gcray::io::write_scene(dir.file("a"), rendered_scene());
    gcray::io::write_dataset_index(dir.str(), {"b", "a", "b"});
    const auto scenes = gcray::io::read_dataset_index(dir.str());
    ASSERT_EQ(scenes.size(), 2u);
    EXPECT_EQ(scenes[0].filename(), "a");
    EXPECT_EQ(scenes[1].filename(), "b");
    gcray::io::write_dataset_index(dir.str(), {"a", "missing"});
    expect_invalid([&] { gcray::io::read_dataset_index(dir.str()); }, {"dataset.json", "missing"});
    expect_invalid([&] { gcray::io::read_dataset_index(dir.file("nothing")); }, {"dataset.json"});
}

// Each malformed variant of a good scene is rejected with an error naming the file.
class MalformedScene : public ::testing::Test {
  protected:
    void SetUp() override {
        folder_ = dir_.file("scene");
        gcray::io::write_scene(folder_, rendered_scene());
    }
    std::string path(const std::string& rel) const { return (folder_ / rel).string(); }
    void expect_rejected(const std::vector<std::string>& parts) {
        expect_invalid([&] { gcray::io::load_scene(folder_); }, parts);
    }
    ScratchDir dir_;
    fs::path folder_;
};

TEST_F(MalformedScene, MissingCameras) {
    fs::remove(path("cameras.json"));
    expect_rejected({path("cameras.json"), "missing"});
}

TEST_F(MalformedScene, MissingImage) {
    fs::remove(path("images/001.png"));
    expect_rejected({path("images/001.png")});
}

TEST_F(MalformedScene, ExtraImage) {
    fs::copy_file(path("images/000.png"), path("images/003.png"));
    expect_rejected({path("images/003.png"), "not named by cameras.json"});
}

TEST_F(MalformedScene, MissingMask) {
    fs::remove(path("masks/002.png"));
    expect_rejected({path("masks/002.png"), "missing"});
}

TEST_F(MalformedScene, ExtraMask) {
    fs::copy_file(path("masks/000.png"), path("masks/007.png"));
    expect_rejected({path("masks/007.png")});
}

TEST_F(MalformedScene, NanCamera) {
    std::string text = gcray::io::testing::read_text(path("cameras.json"));
    // JSON has no NaN (nlohmann writes one as null), so the first t entry of camera 1 becomes
    // null: the reader must name the file and the camera.
    const std::string key = "\"t\": [";
    const std::size_t first = text.find(key);
    const std::size_t second = text.find(key, first + 1);
    ASSERT_NE(second, std::string::npos);
    const std::size_t start = second + key.size();
    const std::size_t end = text.find_first_of(",", start);
    text.replace(start, end - start, "null");
    gcray::io::testing::write_text(path("cameras.json"), text);
    expect_rejected({path("cameras.json"), "camera 1"});
}

TEST_F(MalformedScene, UnreadableImage) {
    gcray::io::testing::write_text(path("images/000.png"), "not a png");
    expect_rejected({path("images/000.png")});
}

TEST_F(MalformedScene, ImageSizeDiffersFromCamera) {
    gcray::io::write_png(path("images/001.png"), gcray::io::Image(16, 32, 3));
    expect_rejected({path("images/001.png"), "16x32", "32x32"});
}

TEST_F(MalformedScene, MaskSizeDiffersFromCamera) {
    gcray::io::write_png(path("masks/001.png"), gcray::io::Image(32, 8, 1));
    expect_rejected({path("masks/001.png"), "32x8"});
}

TEST_F(MalformedScene, SceneJsonCountMismatch) {
    std::string text = gcray::io::testing::read_text(path("scene.json"));
    const std::size_t at = text.find("\"views\": 3");
    ASSERT_NE(at, std::string::npos);
    text.replace(at, 10, "\"views\": 4");
    gcray::io::testing::write_text(path("scene.json"), text);
    expect_rejected({path("scene.json"), "4 views", "3 cameras"});
}

TEST_F(MalformedScene, MalformedObject) {
    gcray::io::testing::write_text(path("object.json"),
                                   "{\"version\": 1, \"seed\": 1, \"flat\": [1, 2]}");
    expect_rejected({path("object.json")});
}

TEST_F(MalformedScene, NotAFolder) {
    expect_invalid([&] { gcray::io::load_scene(dir_.file("nope")); }, {dir_.file("nope")});
}

} // namespace
