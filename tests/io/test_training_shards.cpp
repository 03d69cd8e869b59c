// Training shards (io/training_shards.hpp): a shard round trip is exact, preparation is
// resumable and refuses a folder made with other options, loading reads the split in seed order,
// and damaged or foreign files are refused with the file named.
#include "io/atomic_file.hpp"
#include "io/safetensors.hpp"
#include "io/training_shards.hpp"
#include "tests/io/io_test_support.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

namespace {

using gcray::io::testing::ScratchDir;

gcray::data::SceneSourceOptions small_source() {
    gcray::data::SceneSourceOptions o;
    o.render_size = 64;
    o.near_samples = 50;
    return o;
}

void expect_same(const gcray::data::TrainingScene& a, const gcray::data::TrainingScene& b) {
    EXPECT_EQ(a.seed, b.seed);
    EXPECT_EQ(a.views, b.views);
    EXPECT_EQ(a.rgb, b.rgb);
    EXPECT_EQ(a.mask, b.mask);
    EXPECT_TRUE(gcray::test::bit_identical(a.hits, b.hits));
    EXPECT_TRUE(gcray::test::bit_identical(a.near_points, b.near_points));
    EXPECT_TRUE(gcray::test::bit_identical(a.near_distances, b.near_distances));
    ASSERT_EQ(a.cameras.size(), b.cameras.size());
    for (std::size_t v = 0; v < a.cameras.size(); ++v) {
        EXPECT_EQ(a.cameras[v].R, b.cameras[v].R);
        EXPECT_EQ(a.cameras[v].t, b.cameras[v].t);
        EXPECT_EQ(a.cameras[v].K, b.cameras[v].K);
        EXPECT_EQ(a.boxes[v].side, b.boxes[v].side);
    }
    EXPECT_EQ(a.object.to_flat_floats(), b.object.to_flat_floats());
}

TEST(TrainingShards, RoundTripIsExact) {
    ScratchDir dir;
    gcray::data::SceneSource source(gcray::test::context(), small_source());
    const std::vector<gcray::data::TrainingScene> scenes = {source.generate(3, 4),
                                                            source.generate(8, 4)};
    const std::string path = dir.file("s.safetensors");
    gcray::io::write_training_shard(path, scenes, small_source());
    const auto back = gcray::io::read_training_shard(path);
    ASSERT_EQ(back.size(), 2u);
    expect_same(scenes[0], back[0]);
    expect_same(scenes[1], back[1]);
}

TEST(TrainingShards, PrepareResumesAndRefusesOtherOptions) {
    ScratchDir dir;
    gcray::io::PrepareOptions p;
    p.first_seed = 100;
    p.scenes = 3;
    p.shard_size = 2;
    p.views = 3;
    p.source = small_source();
    int calls = 0;
    p.progress = [&](int, int, double) { ++calls; };
    const std::filesystem::path folder = std::filesystem::path(dir.file("train"));
    gcray::io::prepare_training_data(gcray::test::context(), folder, p);
    EXPECT_EQ(calls, 2);
    const auto data = gcray::io::load_training_data(folder);
    ASSERT_EQ(data.scenes.size(), 3u);
    EXPECT_EQ(data.first_seed, 100u);
    for (std::size_t i = 0; i < 3; ++i)
        EXPECT_EQ(data.scenes[i].seed, 100 + i);
    gcray::data::SceneSource source(gcray::test::context(), small_source());
    expect_same(data.scenes[2], source.generate(102, 3));

    // A removed shard is rendered again, the other is kept (same bytes).
    const std::string kept =
        gcray::io::read_file_bytes((folder / "shard_000000.safetensors").string());
    std::filesystem::remove(folder / "shard_000001.safetensors");
    gcray::io::prepare_training_data(gcray::test::context(), folder, p);
    EXPECT_EQ(gcray::io::read_file_bytes((folder / "shard_000000.safetensors").string()), kept);
    EXPECT_EQ(gcray::io::load_training_data(folder).scenes.size(), 3u);

    // A smaller request is served by the prefix; whole shards grow to a larger one.
    p.scenes = 2;
    gcray::io::prepare_training_data(gcray::test::context(), folder, p);
    EXPECT_EQ(gcray::io::load_training_data(folder, 2).scenes.size(), 2u);
    EXPECT_EQ(gcray::io::load_training_data(folder).scenes.size(), 3u);
    gcray::io::testing::expect_invalid([&] { gcray::io::load_training_data(folder, 4); },
                                       {"holds 3 scenes"});
    p.scenes = 5; // 3 is not whole shards of 2
    gcray::io::testing::expect_invalid(
        [&] { gcray::io::prepare_training_data(gcray::test::context(), folder, p); },
        {"not whole shards"});
    const std::filesystem::path grow = std::filesystem::path(dir.file("grow"));
    p.scenes = 2;
    gcray::io::prepare_training_data(gcray::test::context(), grow, p);
    p.scenes = 4;
    gcray::io::prepare_training_data(gcray::test::context(), grow, p);
    const auto grown = gcray::io::load_training_data(grow);
    ASSERT_EQ(grown.scenes.size(), 4u);
    EXPECT_EQ(grown.scenes[3].seed, 103u);

    p.scenes = 3;
    p.source.near_samples = 51;
    gcray::io::testing::expect_invalid(
        [&] { gcray::io::prepare_training_data(gcray::test::context(), folder, p); },
        {"manifest.json", "options", "delete the folder"});
}

TEST(TrainingShards, RefusesDamagedAndForeignFiles) {
    ScratchDir dir;
    gcray::data::SceneSource source(gcray::test::context(), small_source());
    const std::string path = dir.file("s.safetensors");
    gcray::io::write_training_shard(path, {source.generate(1, 2)}, small_source());
    std::string bytes = gcray::io::read_file_bytes(path);
    gcray::io::write_file_atomic(dir.file("cut.safetensors"), bytes.substr(0, bytes.size() / 2));
    gcray::io::testing::expect_invalid(
        [&] { gcray::io::read_training_shard(dir.file("cut.safetensors")); }, {"cut.safetensors"});
    const float one = 1.f;
    gcray::io::write_safetensors(dir.file("other.safetensors"), {{"x", "F32", {1}, &one}}, {});
    gcray::io::testing::expect_invalid(
        [&] { gcray::io::read_training_shard(dir.file("other.safetensors")); },
        {"other.safetensors", "not a gcray training shard"});
    gcray::io::testing::expect_invalid(
        [&] { gcray::io::load_training_data(std::filesystem::path(dir.file("missing"))); },
        {"manifest.json"});
}

} // namespace
