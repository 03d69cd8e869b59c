// The network config: defaults, a file setting every key, an error naming the file, the key and
// the problem for each kind of mistake (syntax, unknown table or key, wrong type, unsupported
// value), the exact JSON round trip of checkpoints, and the shipped configs/*.toml.
#include "model/net/config.hpp"

#include "runtime/error.hpp"

#include "tests/model/tiny_config.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

using gcray::net::config_from_json;
using gcray::net::config_to_json;
using gcray::net::load_config_toml;
using gcray::net::ModelConfig;
using gcray::net::parse_config_toml;
using gcray::net::validate;

namespace {

// Every field equal, floats bit for bit.
void expect_same(const ModelConfig& a, const ModelConfig& b) {
    const auto same_float = [](float x, float y) { return std::memcmp(&x, &y, sizeof x) == 0; };
    EXPECT_EQ(a.name, b.name);
    EXPECT_EQ(a.image_size, b.image_size);
    EXPECT_EQ(a.patch, b.patch);
    EXPECT_EQ(a.max_views, b.max_views);
    EXPECT_EQ(a.encoder.width, b.encoder.width);
    EXPECT_EQ(a.encoder.depth, b.encoder.depth);
    EXPECT_EQ(a.encoder.mlp_ratio, b.encoder.mlp_ratio);
    EXPECT_EQ(a.encoder.conv_stem, b.encoder.conv_stem);
    EXPECT_EQ(a.triplane.width, b.triplane.width);
    EXPECT_EQ(a.triplane.query_res, b.triplane.query_res);
    EXPECT_EQ(a.triplane.cross_blocks, b.triplane.cross_blocks);
    EXPECT_EQ(a.triplane.self_blocks, b.triplane.self_blocks);
    EXPECT_EQ(a.triplane.mlp_ratio, b.triplane.mlp_ratio);
    EXPECT_EQ(a.triplane.channels, b.triplane.channels);
    EXPECT_EQ(a.triplane.resolution, b.triplane.resolution);
    EXPECT_TRUE(same_float(a.triplane.bound, b.triplane.bound)) << a.triplane.bound;
    EXPECT_EQ(a.sdf.hidden, b.sdf.hidden);
    EXPECT_EQ(a.sdf.layers, b.sdf.layers);
    EXPECT_TRUE(same_float(a.sdf.beta, b.sdf.beta)) << a.sdf.beta;
    EXPECT_EQ(a.sdf.reduce, b.sdf.reduce);
    EXPECT_EQ(a.denoiser.width, b.denoiser.width);
    EXPECT_EQ(a.denoiser.depth, b.denoiser.depth);
    EXPECT_EQ(a.denoiser.mlp_ratio, b.denoiser.mlp_ratio);
    EXPECT_EQ(a.denoiser.prediction, b.denoiser.prediction);
    EXPECT_EQ(a.denoiser.sdf_condition, b.denoiser.sdf_condition);
    EXPECT_EQ(a.denoiser.detach_condition, b.denoiser.detach_condition);
    EXPECT_EQ(a.diffusion.steps, b.diffusion.steps);
    EXPECT_TRUE(same_float(a.diffusion.beta_start, b.diffusion.beta_start));
    EXPECT_TRUE(same_float(a.diffusion.beta_end, b.diffusion.beta_end));
    EXPECT_TRUE(same_float(a.loss.lambda_sdf, b.loss.lambda_sdf));
    EXPECT_TRUE(same_float(a.loss.lambda_eik, b.loss.lambda_eik));
    EXPECT_TRUE(same_float(a.loss.lambda_surf, b.loss.lambda_surf));
    EXPECT_TRUE(same_float(a.loss.eik_step, b.loss.eik_step));
}

// Runs f, expects InvalidArgument whose message contains every part.
template <class F>
void expect_invalid(F&& f, const std::vector<std::string>& parts) {
    try {
        f();
        ADD_FAILURE() << "expected gcray::InvalidArgument, nothing was thrown";
    } catch (const gcray::InvalidArgument& e) {
        const std::string msg = e.what();
        for (const std::string& part : parts)
            EXPECT_NE(msg.find(part), std::string::npos)
                << "message \"" << msg << "\" lacks \"" << part << "\"";
    }
}

void expect_toml_error(const std::string& text, const std::string& message) {
    SCOPED_TRACE(text);
    expect_invalid([&] { parse_config_toml(text, "configs/x.toml"); },
                   {"configs/x.toml: " + message});
}

const std::string kFullFile = R"(# every key, none at its default
[model]
name = "full"
image_size = 96
patch = 16
max_views = 4

[encoder]
width = 64
depth = 3
mlp_ratio = 2
conv_stem = 8

[triplane]
width = 96
query_res = 4
cross_blocks = 2
self_blocks = 0
mlp_ratio = 3
channels = 12
resolution = 24
bound = 1.25

[sdf]
hidden = 32
layers = 3
beta = 50
reduce = "concat"

[denoiser]
width = 160
depth = 6
mlp_ratio = 2
prediction = "eps"
sdf_condition = false
detach_condition = true

[diffusion]
steps = 50
beta_start = 2e-4
beta_end = 0.05

[loss]
lambda_sdf = 0.5
lambda_eik = 0
lambda_surf = 0.3
eik_step = 0.005
)";

std::string configs_dir() {
    return std::string(GCRAY_SOURCE_DIR) + "/configs";
}

} // namespace

TEST(NetConfig, DefaultsAreValidAndAnEmptyFileGivesThem) {
    const ModelConfig d;
    EXPECT_NO_THROW(validate(d));
    EXPECT_EQ(d.name, "default");
    EXPECT_EQ(d.encoder.width, 64);
    EXPECT_EQ(d.sdf.reduce, "sum");
    expect_same(parse_config_toml("", "empty.toml"), d);
    // Empty tables are fine too.
    expect_same(parse_config_toml("[model]\n[loss]\n", "empty.toml"), d);
}

TEST(NetConfig, FullFileSetsEveryKey) {
    const ModelConfig c = parse_config_toml(kFullFile, "full.toml");
    EXPECT_EQ(c.name, "full");
    EXPECT_EQ(c.image_size, 96);
    EXPECT_EQ(c.patch, 16);
    EXPECT_EQ(c.max_views, 4);
    EXPECT_EQ(c.encoder.width, 64);
    EXPECT_EQ(c.encoder.depth, 3);
    EXPECT_EQ(c.encoder.mlp_ratio, 2);
    EXPECT_EQ(c.encoder.conv_stem, 8);
    EXPECT_EQ(c.triplane.width, 96);
    EXPECT_EQ(c.triplane.query_res, 4);
    EXPECT_EQ(c.triplane.cross_blocks, 2);
    EXPECT_EQ(c.triplane.self_blocks, 0);
    EXPECT_EQ(c.triplane.mlp_ratio, 3);
    EXPECT_EQ(c.triplane.channels, 12);
    EXPECT_EQ(c.triplane.resolution, 24);
    EXPECT_EQ(c.triplane.bound, 1.25f);
    EXPECT_EQ(c.sdf.hidden, 32);
    EXPECT_EQ(c.sdf.layers, 3);
    EXPECT_EQ(c.sdf.beta, 50.f) << "an integer is taken for a float";
    EXPECT_EQ(c.sdf.reduce, "concat");
    EXPECT_EQ(c.denoiser.width, 160);
    EXPECT_EQ(c.denoiser.depth, 6);
    EXPECT_EQ(c.denoiser.mlp_ratio, 2);
    EXPECT_EQ(c.denoiser.prediction, "eps");
    EXPECT_FALSE(c.denoiser.sdf_condition);
    EXPECT_TRUE(c.denoiser.detach_condition);
    EXPECT_EQ(c.diffusion.steps, 50);
    EXPECT_EQ(c.diffusion.beta_start, 2e-4f);
    EXPECT_EQ(c.diffusion.beta_end, 0.05f);
    EXPECT_EQ(c.loss.lambda_sdf, 0.5f);
    EXPECT_EQ(c.loss.lambda_eik, 0.f);
    EXPECT_EQ(c.loss.lambda_surf, 0.3f);
    EXPECT_EQ(c.loss.eik_step, 0.005f);
}

TEST(NetConfig, SyntaxErrorsNameTheFileAndLine) {
    expect_invalid([] { parse_config_toml("[encoder]\nwidth = = 3\n", "configs/x.toml"); },
                   {"configs/x.toml:2:", "invalid TOML"});
    expect_invalid([] { parse_config_toml("[sdf]\nhidden = 8\nhidden = 9\n", "configs/x.toml"); },
                   {"configs/x.toml:3:", "invalid TOML"});
}

TEST(NetConfig, UnknownTablesAndKeysAreErrors) {
    expect_toml_error("[encoders]\nwidth = 64\n", "unknown table [encoders] (the tables are "
                                                  "[model], [encoder], [triplane], [sdf], "
                                                  "[denoiser], [diffusion], [loss])");
    expect_toml_error("[unused]\n", "unknown table [unused]");
    expect_toml_error("[encoder]\nwidht = 64\n",
                      "[encoder] widht: unknown key (the keys of [encoder] are width, depth, "
                      "mlp_ratio, conv_stem)");
    expect_toml_error("name = \"x\"\n", "key \"name\" outside the tables");
    expect_toml_error("[encoder.inner]\nwidth = 64\n", "[encoder] inner: unknown key");
    expect_toml_error("[encoder]\ninner.width = 64\n", "[encoder] inner: unknown key");
}

TEST(NetConfig, WrongTypesAreErrors) {
    expect_toml_error("[sdf]\nreduce = 3\n", "[sdf] reduce: expected a string, got the integer 3");
    expect_toml_error("[encoder]\nwidth = 128.0\n",
                      "[encoder] width: expected an integer, got the float 128.0");
    expect_toml_error("[encoder]\nwidth = 12.8\n",
                      "[encoder] width: expected an integer, got the float 12.8");
    expect_toml_error("[encoder]\nwidth = \"128\"\n",
                      "[encoder] width: expected an integer, got the string \"128\"");
    expect_toml_error("[loss]\nlambda_sdf = \"1\"\n",
                      "[loss] lambda_sdf: expected a number, got the string \"1\"");
    expect_toml_error("[denoiser]\nsdf_condition = 1\n",
                      "[denoiser] sdf_condition: expected true or false, got the integer 1");
    expect_toml_error("[model]\nname = [\"a\"]\n", "[model] name: expected a string, got an array");
    expect_toml_error("[model]\nimage_size = 1979-05-27\n",
                      "[model] image_size: expected an integer, got a date or time");
    expect_toml_error("[model]\nimage_size = 4294967360\n",
                      "[model] image_size = 4294967360: out of range");
    expect_toml_error("[loss]\nlambda_sdf = 1e39\n", "[loss] lambda_sdf: the float 1e+39 is beyond "
                                                     "the range of a float");
}

TEST(NetConfig, UnsupportedValuesNameTheKeyAndTheRule) {
    const std::vector<std::pair<std::string, std::string>> cases = {
        {"[model]\nname = \"\"", "[model] name = \"\": must not be empty"},
        {"[model]\npatch = 0", "[model] patch = 0: must be at least 1"},
        {"[model]\nimage_size = 60", "[model] image_size = 60: must be a multiple of patch (8)"},
        {"[model]\nimage_size = 4", "[model] image_size = 4: must be at least 8"},
        {"[model]\nmax_views = 9", "[model] max_views = 9: must be 1 .. 8"},
        {"[model]\nmax_views = 0", "[model] max_views = 0: must be 1 .. 8"},
        {"[encoder]\nwidth = 100", "[encoder] width = 100: must be a multiple of 32"},
        {"[encoder]\nwidth = 0", "[encoder] width = 0: must be at least 1"},
        {"[encoder]\nwidth = -32", "[encoder] width = -32: must be at least 1"},
        {"[encoder]\ndepth = 0", "[encoder] depth = 0: must be at least 1"},
        {"[encoder]\nmlp_ratio = 0", "[encoder] mlp_ratio = 0: must be at least 1"},
        {"[encoder]\nconv_stem = -1", "[encoder] conv_stem = -1: must be at least 0"},
        {"[triplane]\nwidth = 48", "[triplane] width = 48: must be a multiple of 32"},
        {"[triplane]\nquery_res = 1", "[triplane] query_res = 1: must be at least 2"},
        {"[triplane]\nresolution = 4", "[triplane] resolution = 4: must be >= query_res (12)"},
        {"[triplane]\ncross_blocks = 0", "[triplane] cross_blocks = 0: must be at least 1"},
        {"[triplane]\nself_blocks = -1", "[triplane] self_blocks = -1: must be at least 0"},
        {"[triplane]\nchannels = 0", "[triplane] channels = 0: must be at least 1"},
        {"[triplane]\nbound = 0.0", "[triplane] bound = 0: must be a finite number > 0"},
        {"[triplane]\nbound = inf", "[triplane] bound = inf: must be a finite number > 0"},
        {"[sdf]\nhidden = 0", "[sdf] hidden = 0: must be 1 .. 256"},
        {"[sdf]\nhidden = 257", "[sdf] hidden = 257: must be 1 .. 256"},
        {"[sdf]\nlayers = 5", "[sdf] layers = 5: must be 1 .. 4"},
        {"[sdf]\nlayers = 0", "[sdf] layers = 0: must be 1 .. 4"},
        {"[sdf]\nbeta = nan", "[sdf] beta = nan: must be a finite number > 0"},
        {"[sdf]\nreduce = \"mean\"", "[sdf] reduce = \"mean\": must be \"sum\" or \"concat\""},
        {"[denoiser]\nwidth = 130", "[denoiser] width = 130: must be a multiple of 32"},
        {"[denoiser]\ndepth = 0", "[denoiser] depth = 0: must be at least 1"},
        {"[denoiser]\nprediction = \"v\"",
         "[denoiser] prediction = \"v\": must be \"x0\" or \"eps\""},
        {"[diffusion]\nsteps = 1", "[diffusion] steps = 1: must be at least 2"},
        {"[diffusion]\nbeta_start = 0.0", "[diffusion] beta_start = 0: must be in (0, 1)"},
        {"[diffusion]\nbeta_start = 0.3",
         "[diffusion] beta_end = 0.2: must be greater than beta_start (0.3) and less than 1"},
        {"[diffusion]\nbeta_end = 1.0",
         "[diffusion] beta_end = 1: must be greater than beta_start (1e-04) and less than 1"},
        {"[loss]\nlambda_sdf = -0.5", "[loss] lambda_sdf = -0.5: must be a finite number >= 0"},
        {"[loss]\nlambda_eik = -1", "[loss] lambda_eik = -1: must be a finite number >= 0"},
        {"[loss]\nlambda_surf = nan", "[loss] lambda_surf = nan: must be a finite number >= 0"},
        {"[loss]\neik_step = 0", "[loss] eik_step = 0: must be a finite number > 0"},
    };
    for (const auto& [text, message] : cases)
        expect_toml_error(text + "\n", message);
    // validate() alone says the same without a file name.
    ModelConfig c;
    c.encoder.width = 100;
    expect_invalid([&] { validate(c); }, {"[encoder] width = 100: must be a multiple of 32"});
}

TEST(NetConfig, MissingFileIsNamed) {
    expect_invalid([] { load_config_toml("/nonexistent/x.toml"); },
                   {"/nonexistent/x.toml: cannot open"});
}

TEST(NetConfig, JsonRoundTripIsExact) {
    ModelConfig c = parse_config_toml(kFullFile, "full.toml");
    expect_same(config_from_json(config_to_json(c), "ckpt"), c);
    expect_same(config_from_json(config_to_json(ModelConfig{}), "ckpt"), ModelConfig{});

    // Floats whose shortest decimals need all 9 digits, and random ones, come back bit for bit.
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> unit(0.f, 1.f);
    for (int i = 0; i < 200; ++i) {
        c.triplane.bound = 0.5f + 4.f * unit(rng);
        c.sdf.beta = std::nextafter(100.f, 200.f) + 50.f * unit(rng);
        c.diffusion.beta_start = 1e-5f + 1e-3f * unit(rng);
        c.diffusion.beta_end = 0.1f + 0.5f * unit(rng);
        c.loss.lambda_sdf = unit(rng);
        c.loss.lambda_eik = i == 0 ? std::nextafter(0.1f, 1.f) : unit(rng);
        c.loss.lambda_surf = std::ldexp(unit(rng), -20);
        c.loss.eik_step = 1e-3f * unit(rng) + 1e-6f;
        expect_same(config_from_json(config_to_json(c), "ckpt"), c);
    }
}

TEST(NetConfig, JsonIsReadableAndKeepsTheTables) {
    const std::string j = config_to_json(ModelConfig{});
    for (const char* part :
         {"\"model\":{\"name\":\"default\",\"image_size\":64,\"patch\":8,\"max_views\":8}",
          "\"encoder\":{\"width\":64,", "\"lambda_eik\":0.1,", "\"beta_start\":0.0001,",
          "\"sdf_condition\":true", "\"reduce\":\"sum\""})
        EXPECT_NE(j.find(part), std::string::npos) << part << " not in " << j;
}

TEST(NetConfig, JsonErrorsNameTheSourceAndKey) {
    expect_invalid([] { config_from_json("{\"model\": ", "ckpt.safetensors"); },
                   {"ckpt.safetensors: the config is not JSON"});
    expect_invalid([] { config_from_json("[1]", "ckpt.safetensors"); },
                   {"ckpt.safetensors: the config is a JSON array, not an object"});
    expect_invalid([] { config_from_json("{\"model\": 3}", "ckpt.safetensors"); },
                   {"ckpt.safetensors: key \"model\" is a JSON number, not a table"});
    expect_invalid([] { config_from_json("{\"modle\": {}}", "ckpt.safetensors"); },
                   {"ckpt.safetensors: unknown table [modle]"});
    expect_invalid([] { config_from_json("{\"sdf\": {\"hiden\": 8}}", "ckpt.safetensors"); },
                   {"ckpt.safetensors: [sdf] hiden: unknown key"});
    expect_invalid([] { config_from_json("{\"sdf\": {\"hidden\": 8.5}}", "ckpt.safetensors"); },
                   {"ckpt.safetensors: [sdf] hidden: expected an integer, got the float 8.5"});
    expect_invalid([] { config_from_json("{\"sdf\": {\"reduce\": null}}", "ckpt.safetensors"); },
                   {"ckpt.safetensors: [sdf] reduce: expected a string, got null"});
    expect_invalid([] { config_from_json("{\"sdf\": {\"hidden\": [8]}}", "ckpt"); },
                   {"ckpt: [sdf] hidden: expected an integer, got an array"});
    expect_invalid(
        [] { config_from_json("{\"sdf\": {\"hidden\": 18446744073709551615}}", "ckpt"); },
        {"ckpt: [sdf] hidden: expected an integer, got the integer 18446744073709551615"});
    expect_invalid([] { config_from_json("{\"sdf\": {\"hidden\": 300}}", "ckpt.safetensors"); },
                   {"ckpt.safetensors: [sdf] hidden = 300: must be 1 .. 256"});
}

TEST(NetConfig, ShippedConfigsLoadAndValidate) {
    const ModelConfig d = load_config_toml(configs_dir() + "/default.toml");
    expect_same(d, ModelConfig{}); // default.toml spells out the code's defaults

    const ModelConfig t = load_config_toml(configs_dir() + "/tiny.toml");
    EXPECT_EQ(t.name, "tiny");
    EXPECT_EQ(t.image_size, 16);
    EXPECT_EQ(t.patch, 8);
    EXPECT_EQ(t.max_views, 3);
    EXPECT_EQ(t.encoder.width, 32);
    EXPECT_EQ(t.encoder.depth, 1);
    EXPECT_EQ(t.encoder.mlp_ratio, 2);
    EXPECT_EQ(t.triplane.width, 32);
    EXPECT_EQ(t.triplane.query_res, 2);
    EXPECT_EQ(t.triplane.cross_blocks, 1);
    EXPECT_EQ(t.triplane.self_blocks, 1);
    EXPECT_EQ(t.triplane.mlp_ratio, 2);
    EXPECT_EQ(t.triplane.channels, 4);
    EXPECT_EQ(t.triplane.resolution, 5);
    EXPECT_EQ(t.triplane.bound, 1.5f);
    EXPECT_EQ(t.sdf.hidden, 8);
    EXPECT_EQ(t.sdf.layers, 2);
    EXPECT_EQ(t.sdf.beta, 10.f);
    EXPECT_EQ(t.sdf.reduce, "concat");
    EXPECT_EQ(t.denoiser.width, 32);
    EXPECT_EQ(t.denoiser.depth, 2);
    EXPECT_EQ(t.denoiser.mlp_ratio, 2);
    expect_same(config_from_json(config_to_json(t), "tiny"), t);

    // Every file in configs/ is a valid config.
    int n = 0;
    for (const auto& e : std::filesystem::directory_iterator(configs_dir()))
        if (e.path().extension() == ".toml") {
            SCOPED_TRACE(e.path().string());
            EXPECT_NO_THROW(load_config_toml(e.path().string()));
            ++n;
        }
    EXPECT_GE(n, 2);
}

TEST(NetConfig, DifferencesAreEmptyForEqualConfigs) {
    EXPECT_TRUE(gcray::net::config_differences(ModelConfig{}, ModelConfig{}).empty());
    const ModelConfig c = parse_config_toml(kFullFile, "full.toml");
    EXPECT_TRUE(
        gcray::net::config_differences(c, config_from_json(config_to_json(c), "j")).empty());
}

TEST(NetConfig, DifferencesNameNestedKeysInOrder) {
    ModelConfig a, b;
    b.denoiser.width = 128;
    b.sdf.reduce = "concat";
    b.loss.lambda_surf = std::nextafter(a.loss.lambda_surf, 1.f); // one ulp is a difference
    EXPECT_EQ(gcray::net::config_differences(a, b),
              (std::vector<std::string>{"sdf.reduce", "denoiser.width", "loss.lambda_surf"}));
    EXPECT_EQ(gcray::net::config_value(a, "denoiser.width"), "64");
    EXPECT_EQ(gcray::net::config_value(b, "denoiser.width"), "128");
    EXPECT_EQ(gcray::net::config_value(b, "sdf.reduce"), "\"concat\"");
    EXPECT_EQ(gcray::net::config_value(a, "denoiser.sdf_condition"), "true");
    expect_invalid([&] { gcray::net::config_value(a, "denoiser.height"); }, {"denoiser.height"});
}

namespace gcray::test {
namespace {

TEST(NetConfig, TinyFileIsTheTestsTinyConfig) {
    const net::ModelConfig file =
        net::load_config_toml(std::string(GCRAY_SOURCE_DIR) + "/configs/tiny.toml");
    EXPECT_EQ(net::config_to_json(file), net::config_to_json(tiny_config()));
}

} // namespace
} // namespace gcray::test
