// Network checkpoints (io/checkpoint.hpp): weights written and read back bit for bit (the SDF
// decoder's transposed layout included), the config in the metadata, f16 storage, and loading
// errors that name the file and the tensor.
#include "io/checkpoint.hpp"
#include "io/safetensors.hpp"
#include "runtime/error.hpp"
#include "tests/model/tiny_config.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

namespace gcray::test {
namespace {

namespace fs = std::filesystem;

// One scratch folder per test process (CTest runs each test as its own process), removed when
// the process exits so runs leave nothing in the temp directory.
struct ScratchDir {
    fs::path path = fs::temp_directory_path() / ("gcray-ckpt-" + std::to_string(::getpid()));
    ScratchDir() { fs::create_directories(path); }
    ~ScratchDir() {
        std::error_code ec;
        fs::remove_all(path, ec);
    }
};

std::string temp_dir() {
    static const ScratchDir dir;
    return dir.path.string();
}

std::string error_of(const std::function<void()>& f) {
    try {
        f();
    } catch (const std::exception& e) {
        return e.what();
    }
    return "";
}

TEST(Checkpoint, WeightsRoundTripExactly) {
    Context& ctx = context();
    const net::ModelConfig c = tiny_config();
    net::GCRayNet a(ctx, c, net::Limits{1, 1, 1}), b(ctx, c, net::Limits{1, 1, 1});
    a.initialize(1);
    b.initialize(2);
    const std::string path = temp_dir() + "/w.safetensors";
    io::save_weights(ctx, a, path);
    EXPECT_EQ(net::config_to_json(io::checkpoint_config(path)), net::config_to_json(c));
    io::load_weights(ctx, b, path);
    EXPECT_TRUE(bit_identical(ctx.read<float>(a.store().params_flat()),
                              ctx.read<float>(b.store().params_flat())));
    // PyTorch's layout: the SDF decoder's first weight is [H, Cf], the transpose of the kernel's.
    const io::SafeTensorsFile f = io::read_safetensors(path);
    const io::SafeTensorInfo& w = f.at("sdf.layers.0.weight");
    EXPECT_EQ(w.shape, (std::vector<std::int64_t>{c.sdf.hidden, a.sdf().feature_width()}));
    const std::vector<float> file = f.read_f32("sdf.layers.0.weight");
    const std::vector<float> dev = ctx.read<float>(a.sdf().params());
    const int cf = a.sdf().feature_width();
    EXPECT_EQ(file[1 * cf + 2], dev[2 * c.sdf.hidden + 1]); // file [h = 1][f = 2] = kernel [2][1]
    EXPECT_EQ(f.at("encoder.blocks.0.attn.qkv.weight").shape,
              (std::vector<std::int64_t>{3 * c.encoder.width, c.encoder.width}));
}

TEST(Checkpoint, HalfPrecisionLoadsWithinHalfRounding) {
    Context& ctx = context();
    const net::ModelConfig c = tiny_config();
    net::GCRayNet a(ctx, c, net::Limits{1, 1, 1}), b(ctx, c, net::Limits{1, 1, 1});
    a.initialize(3);
    b.initialize(5);
    const std::string path = temp_dir() + "/h.safetensors";
    io::save_weights(ctx, a, path, /*f16=*/true);
    io::load_weights(ctx, b, path);
    const auto x = io::checkpoint_tensors(ctx, a.store(), a.store().params_flat());
    const auto y = io::checkpoint_tensors(ctx, b.store(), b.store().params_flat());
    ASSERT_EQ(x.size(), y.size());
    for (std::size_t t = 0; t < x.size(); ++t)
        for (std::size_t i = 0; i < x[t].values.size(); ++i) // f16: 11 significant bits
            ASSERT_NEAR(y[t].values[i], x[t].values[i], std::abs(x[t].values[i]) * 1e-3 + 1e-7)
                << x[t].name << "[" << i << "]";
}

TEST(Checkpoint, LoadingErrorsNameTheFileAndTensor) {
    Context& ctx = context();
    const net::ModelConfig c = tiny_config();
    net::GCRayNet net(ctx, c, net::Limits{1, 1, 1});
    net.initialize(4);
    const std::string dir = temp_dir(), good = dir + "/good.safetensors";
    io::save_weights(ctx, net, good);
    const io::SafeTensorsFile f = io::read_safetensors(good);

    // Another architecture: a wider encoder.
    net::ModelConfig wide = c;
    wide.encoder.width = 64;
    net::GCRayNet other(ctx, wide, net::Limits{1, 1, 1});
    std::string e = error_of([&] { io::load_weights(ctx, other, good); });
    EXPECT_NE(e.find("good.safetensors"), std::string::npos) << e;
    EXPECT_NE(e.find("encoder.patch_embed.proj.weight: shape [32, 192] in the file"),
              std::string::npos)
        << e;

    // A missing tensor and an extra one.
    std::vector<io::SafeTensorOut> records;
    for (const io::SafeTensorInfo& t : f.tensors())
        if (t.name != "denoiser.final.linear.bias")
            records.push_back({t.name, t.dtype, t.shape, f.raw(t)});
    const float extra = 1.f;
    records.push_back({"denoiser.extra", "F32", {1}, &extra});
    const std::string edited = dir + "/edited.safetensors";
    io::write_safetensors(edited, records, f.metadata());
    e = error_of([&] { io::load_weights(ctx, net, edited); });
    EXPECT_NE(e.find("denoiser.final.linear.bias"), std::string::npos) << e;
    EXPECT_NE(e.find("denoiser.extra"), std::string::npos) << e;

    // A truncated file.
    const std::string bytes = io::safetensors_bytes(
        [&] {
            std::vector<io::SafeTensorOut> all;
            for (const io::SafeTensorInfo& t : f.tensors())
                all.push_back({t.name, t.dtype, t.shape, f.raw(t)});
            return all;
        }(),
        f.metadata());
    const std::string cut = dir + "/cut.safetensors";
    std::ofstream(cut, std::ios::binary)
        .write(bytes.data(), static_cast<std::streamsize>(bytes.size() - 40));
    e = error_of([&] { io::load_weights(ctx, net, cut); });
    EXPECT_NE(e.find("cut.safetensors"), std::string::npos) << e;

    // No config in the metadata.
    const std::string bare = dir + "/bare.safetensors";
    std::vector<io::SafeTensorOut> all;
    for (const io::SafeTensorInfo& t : f.tensors())
        all.push_back({t.name, t.dtype, t.shape, f.raw(t)});
    io::write_safetensors(bare, all, {});
    e = error_of([&] { io::load_weights(ctx, net, bare); });
    EXPECT_NE(e.find("config"), std::string::npos) << e;
    fs::remove_all(dir);
}

} // namespace
} // namespace gcray::test
