// Training checkpoints (io/train_checkpoint.hpp): the state of a run comes back bit for bit and the
// run continues exactly; retention and temporary files; the newest usable checkpoint is found
// past a damaged one; and every kind of bad file is refused with the file and the problem named.
#include "io/checkpoint.hpp"
#include "io/train_checkpoint.hpp"
#include "model/net/batch.hpp"
#include "tests/io/io_test_support.hpp"
#include "tests/model/tiny_config.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <optional>
#include <sstream>

namespace gcray::test {
namespace {

namespace fs = std::filesystem;
using io::testing::expect_invalid;
using io::testing::ScratchDir;

const net::Limits kLimits{1, 4, 4};
const net::BatchSize kBatch{1, 2, 4, 4};
const char* const kTrainJson = R"({"seed":7,"rng":"0123456789","data_position":42})";

// A network and an EMA arena laid out as its parameters.
struct Trainee {
    net::GCRayNet net;
    Tensor ema;
    Trainee(Context& ctx, const net::ModelConfig& c, std::uint64_t seed)
        : net(ctx, c, kLimits),
          ema(upload(ctx, std::vector<float>(net.store().params_flat().numel(), 0.f))) {
        net.initialize(seed);
    }
    // Steps [from, to] on one fixed batch: moments, weights and an EMA that all differ.
    void train(Context& ctx, int from, int to) {
        const net::HostBatch batch = net::synthetic_batch(net.config(), kBatch, 11);
        for (int step = from; step <= to; ++step) {
            net::upload_batch(ctx, net.inputs(kBatch), batch);
            net.train_step(ctx, kBatch, nn::AdamWSettings{1e-3f}, step);
        }
        std::vector<float> ema_host = ctx.read<float>(net.store().params_flat());
        for (float& x : ema_host)
            x *= 0.75f; // padding stays 0, as in the parameter arena
        ctx.write(ema, ema_host);
    }
    fs::path save(Context& ctx, std::int64_t step, const fs::path& dir, int keep_last = 3) {
        return io::save_train_checkpoint(ctx, net, ema, {step, kTrainJson}, dir, keep_last);
    }
};

std::vector<std::string> names_in(const fs::path& dir) {
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(dir))
        names.push_back(e.path().filename().string());
    std::sort(names.begin(), names.end());
    return names;
}

// The path latest_train_checkpoint picks, "" for none.
std::string latest(const fs::path& run_dir, std::ostream& warnings) {
    const std::optional<fs::path> p = io::latest_train_checkpoint(run_dir, warnings);
    return p ? p->string() : "";
}

std::string file_name(std::int64_t step) {
    return io::train_checkpoint_path("", step).filename().string();
}

void rewrite(const fs::path& path, const std::string& bytes) {
    io::testing::write_text(path.string(), bytes);
}

// A run `a` that writes checkpoints into `dir`, and a network `b` of the same config, initialised
// otherwise, that loads them.
class TrainCheckpoint : public ::testing::Test {
  protected:
    Context& ctx = context();
    ScratchDir dir;
    Trainee a{ctx, tiny_config(), 1}, b{ctx, tiny_config(), 2};
};

TEST_F(TrainCheckpoint, RoundTripRestoresTheStateAndTheRunContinuesExactly) {
    a.train(ctx, 1, 2);
    const fs::path path = a.save(ctx, 2, dir.str());
    EXPECT_EQ(path.string(), dir.file("checkpoints/step_00000002.safetensors"));

    const io::TrainCheckpoint state = io::load_train_checkpoint(ctx, b.net, b.ema, path);
    EXPECT_EQ(state.step, 2);
    EXPECT_EQ(state.train_json, kTrainJson);
    const nn::Store &sa = a.net.store(), &sb = b.net.store();
    EXPECT_TRUE(bit_identical(download(ctx, sa.params_flat()), download(ctx, sb.params_flat())));
    EXPECT_TRUE(bit_identical(download(ctx, a.ema), download(ctx, b.ema)));
    EXPECT_TRUE(bit_identical(download(ctx, sa.adam_m_flat()), download(ctx, sb.adam_m_flat())));
    EXPECT_TRUE(bit_identical(download(ctx, sa.adam_v_flat()), download(ctx, sb.adam_v_flat())));

    // The step after the checkpoint, once in the original run and once in the resumed one.
    a.train(ctx, 3, 3);
    b.train(ctx, 3, 3);
    EXPECT_TRUE(bit_identical(download(ctx, sa.params_flat()), download(ctx, sb.params_flat())));
    EXPECT_TRUE(bit_identical(download(ctx, sa.adam_v_flat()), download(ctx, sb.adam_v_flat())));
}

TEST_F(TrainCheckpoint, SaveLeavesNoTemporaryFiles) {
    a.save(ctx, 7, dir.str());
    EXPECT_EQ(names_in(dir.str()), std::vector<std::string>{"checkpoints"});
    EXPECT_EQ(names_in(io::train_checkpoint_dir(dir.str())),
              std::vector<std::string>{"step_00000007.safetensors"});
}

TEST_F(TrainCheckpoint, KeepLastDeletesOlderOnesAndStaleTemporaryFiles) {
    const fs::path ckpts = io::train_checkpoint_dir(dir.str());
    for (int step = 1; step <= 4; ++step)
        a.save(ctx, step * 100, dir.str(), 2);
    // What a save killed before its rename leaves, and files that are not checkpoints.
    rewrite(ckpts / ".step_00000500.safetensors.tmp-999999999-0", "half");
    rewrite(ckpts / "notes.txt", "mine");
    a.save(ctx, 500, dir.str(), 2);
    EXPECT_EQ(names_in(ckpts),
              (std::vector<std::string>{"notes.txt", file_name(400), file_name(500)}));
    // A save at an earlier step (a run resumed from an older checkpoint) keeps the later ones.
    a.save(ctx, 300, dir.str(), 1);
    EXPECT_EQ(names_in(ckpts), (std::vector<std::string>{"notes.txt", file_name(300),
                                                         file_name(400), file_name(500)}));
    expect_invalid([&] { a.save(ctx, 600, dir.str(), 0); }, {"keep_last"});
}

TEST_F(TrainCheckpoint, LatestPicksTheNewestValid) {
    std::ostringstream warnings;
    EXPECT_EQ(latest(dir.file("absent"), warnings), "");
    // Numeric order, not the names': step_123456789 outgrows the 8 digits of the padding.
    for (const std::int64_t step : {5, 99999999, 123456789})
        a.save(ctx, step, dir.str(), 5);
    rewrite(io::train_checkpoint_dir(dir.str()) / "step_x.safetensors", "not ours");
    fs::copy_file(io::train_checkpoint_path(dir.str(), 5),
                  io::train_checkpoint_path(dir.str(), 200000000)); // a step it does not hold
    EXPECT_EQ(latest(dir.str(), warnings),
              io::train_checkpoint_path(dir.str(), 123456789).string());
    EXPECT_NE(warnings.str().find("step_200000000.safetensors: named for step 200000000 but "
                                  "holds step 5"),
              std::string::npos)
        << warnings.str();
}

TEST_F(TrainCheckpoint, TruncatedFileIsRefusedAndLatestFallsBack) {
    a.save(ctx, 1, dir.str());
    const fs::path newest = a.save(ctx, 2, dir.str());
    const std::string bytes = io::testing::read_text(newest.string());
    rewrite(newest, bytes.substr(0, bytes.size() - 100));
    expect_invalid([&] { io::load_train_checkpoint(ctx, b.net, b.ema, newest); },
                   {newest.string()});

    std::ostringstream warnings;
    EXPECT_EQ(latest(dir.str(), warnings), io::train_checkpoint_path(dir.str(), 1).string());
    EXPECT_NE(warnings.str().find("warning: skipping"), std::string::npos) << warnings.str();
    EXPECT_NE(warnings.str().find(newest.string()), std::string::npos) << warnings.str();

    // Nothing usable left: an error, not a fresh start over the damaged run.
    const fs::path oldest = io::train_checkpoint_path(dir.str(), 1);
    rewrite(oldest, "");
    expect_invalid([&] { io::latest_train_checkpoint(dir.str(), warnings); },
                   {"none of the 2 training checkpoints is usable", newest.string()});
}

// One byte of the file changed at the first occurrence of `what` (+ offset).
void flip(const fs::path& path, const std::string& bytes, const std::string& what,
          std::size_t offset, char to) {
    std::string edited = bytes;
    const std::size_t at = edited.find(what);
    ASSERT_NE(at, std::string::npos) << what;
    ASSERT_NE(edited[at + offset], to);
    edited[at + offset] = to;
    rewrite(path, edited);
}

TEST_F(TrainCheckpoint, FlippedBytesAreRefused) {
    const fs::path path = a.save(ctx, 1, dir.str());
    const std::string bytes = io::testing::read_text(path.string());
    const auto refused = [&](const std::vector<std::string>& parts) {
        expect_invalid([&] { io::load_train_checkpoint(ctx, b.net, b.ema, path); }, parts);
        std::ostringstream warnings;
        expect_invalid([&] { io::latest_train_checkpoint(dir.str(), warnings); }, parts);
    };
    // In the header: a digit of the trainer's RNG state (still valid JSON), a tensor's name, the
    // JSON's structure; then in the data section, the last byte of the last moment.
    flip(path, bytes, "0123456789", 3, '7');
    refused({path.string(), "damaged", "checksum"});
    flip(path, bytes, "\"ema.encoder", 1, 'f');
    refused({path.string(), "damaged"});
    flip(path, bytes, "\"dtype\"", 0, '[');
    refused({path.string()});
    std::string data = bytes;
    data.back() = static_cast<char>(data.back() ^ 0x01);
    rewrite(path, data);
    refused({path.string(), "damaged"});
    rewrite(path, bytes);
    EXPECT_NO_THROW(io::load_train_checkpoint(ctx, b.net, b.ema, path));
}

TEST_F(TrainCheckpoint, ConfigMismatchNamesTheKeys) {
    const fs::path path = a.save(ctx, 1, dir.str());
    net::ModelConfig wider = tiny_config();
    wider.denoiser.width = 64;
    wider.loss.lambda_surf = 0.25f;
    Trainee other(ctx, wider, 2);
    expect_invalid([&] { io::load_train_checkpoint(ctx, other.net, other.ema, path); },
                   {path.string() + ": config mismatch: denoiser.width is 32 in the checkpoint, "
                                    "64 in this run; loss.lambda_surf is 0.1 in the checkpoint, "
                                    "0.25 in this run"});
}

TEST_F(TrainCheckpoint, WeightsFileIsNotATrainingCheckpoint) {
    const std::string weights = dir.file("w.safetensors");
    io::save_weights(ctx, a.net, weights);
    expect_invalid([&] { io::load_train_checkpoint(ctx, a.net, a.ema, weights); },
                   {weights + ": not a training checkpoint", "gcray-weights-1",
                    "no EMA weights or optimizer state"});
    std::ostringstream warnings;
    EXPECT_EQ(latest(dir.str(), warnings), ""); // not in checkpoints/
}

// The file's tensors as records, to write edited copies of it.
std::vector<io::SafeTensorOut> records_of(const io::SafeTensorsFile& f) {
    std::vector<io::SafeTensorOut> records;
    for (const io::SafeTensorInfo& t : f.tensors())
        records.push_back({t.name, t.dtype, t.shape, f.raw(t)});
    return records;
}

TEST_F(TrainCheckpoint, BadMetadataAndTensorsAreNamed) {
    const fs::path path = a.save(ctx, 1, dir.str());
    const io::SafeTensorsFile f = io::read_safetensors(path.string());
    const std::string edited = dir.file("edited.safetensors");
    const auto refused = [&](const std::vector<io::SafeTensorOut>& records,
                             std::map<std::string, std::string> metadata,
                             const std::vector<std::string>& parts) {
        metadata["checksum"] = io::train_checkpoint_checksum(metadata, records);
        io::write_safetensors(edited, records, metadata);
        expect_invalid([&] { io::load_train_checkpoint(ctx, b.net, b.ema, edited); }, parts);
    };
    for (const char* key : {"format", "version", "step", "train", "config"}) {
        std::map<std::string, std::string> metadata = f.metadata();
        metadata.erase(key);
        refused(records_of(f), metadata, {edited, std::string("\"") + key + "\""});
    }
    std::map<std::string, std::string> metadata = f.metadata();
    metadata["version"] = "2";
    refused(records_of(f), metadata, {edited, "version \"2\"; this build reads version 1"});
    metadata = f.metadata();
    metadata["train"] = "{\"rng\": ";
    refused(records_of(f), metadata, {edited, "\"train\" metadata is not JSON"});

    // A missing moment, an extra tensor, a misshapen EMA tensor, a half-precision one.
    std::vector<io::SafeTensorOut> records;
    std::vector<std::uint16_t> halves(f.at("optimizer.m.sdf.out.bias").numel());
    for (io::SafeTensorOut r : records_of(f)) {
        if (r.name == "optimizer.v.denoiser.final.linear.bias")
            continue;
        if (r.name == "ema.sdf.layers.0.bias")
            r.shape = {1, r.shape[0]};
        if (r.name == "optimizer.m.sdf.out.bias")
            r = {r.name, "F16", r.shape, halves.data()};
        records.push_back(r);
    }
    const float extra = 1.f;
    records.push_back({"optimizer.step", "F32", {1}, &extra});
    refused(records, f.metadata(),
            {edited, "4 problems", "optimizer.v.denoiser.final.linear.bias: missing",
             "ema.sdf.layers.0.bias: shape [1, 8] in the file",
             "optimizer.m.sdf.out.bias: dtype F16", "optimizer.step: in the file"});
    // Another writer's checksum (or none) is damage too.
    metadata = f.metadata();
    metadata.erase("checksum");
    io::write_safetensors(edited, records_of(f), metadata);
    expect_invalid([&] { io::load_train_checkpoint(ctx, b.net, b.ema, edited); },
                   {edited, "\"checksum\""});
}

TEST_F(TrainCheckpoint, LoadWeightsReadsItsWeightsOrEma) {
    a.train(ctx, 1, 1);
    const fs::path path = a.save(ctx, 1, dir.str());
    io::load_weights(ctx, b.net, path.string());
    EXPECT_TRUE(bit_identical(download(ctx, a.net.store().params_flat()),
                              download(ctx, b.net.store().params_flat())));
    io::load_weights(ctx, b.net, path.string(), "ema.");
    EXPECT_TRUE(bit_identical(download(ctx, a.ema), download(ctx, b.net.store().params_flat())));
    EXPECT_EQ(net::config_to_json(io::checkpoint_config(path.string())),
              net::config_to_json(tiny_config()));
}

} // namespace
} // namespace gcray::test
