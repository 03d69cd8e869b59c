// safetensors: round trips of every dtype gcray uses (0-d and empty tensors included), F16
// storage, the exact bytes of a tiny file worked out from the format's definition, an error
// naming the file, the tensor and the problem for each way a file can be damaged, the model-side
// check of a file's tensors, and the C++ half of the PyTorch interop test
// (tests/reference/safetensors_io.py, CTest io.safetensors_pytorch).
#include "io/safetensors.hpp"

#include "io_test_support.hpp"

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <random>

using gcray::io::ExpectedTensor;
using gcray::io::f16_to_f32;
using gcray::io::f32_to_f16;
using gcray::io::parse_safetensors;
using gcray::io::read_safetensors;
using gcray::io::require_tensors;
using gcray::io::SafeTensorOut;
using gcray::io::safetensors_bytes;
using gcray::io::SafeTensorsFile;
using gcray::io::write_safetensors;
using gcray::io::testing::expect_invalid;
using gcray::io::testing::read_text;
using gcray::io::testing::ScratchDir;
using gcray::io::testing::write_text;

namespace {

std::string u64_le(std::uint64_t v) {
    std::string s;
    for (int i = 0; i < 8; ++i)
        s += static_cast<char>((v >> (8 * i)) & 0xff);
    return s;
}

// A file with the given header text (unpadded) and data bytes.
std::string file_with(const std::string& header, const std::string& data = "") {
    return u64_le(header.size()) + header + data;
}

std::uint32_t bits_of(float f) {
    std::uint32_t b;
    std::memcpy(&b, &f, 4);
    return b;
}

float float_of(std::uint32_t b) {
    float f;
    std::memcpy(&f, &b, 4);
    return f;
}

template <class T>
std::vector<T> values_of(const SafeTensorsFile& f, const std::string& name) {
    const auto& t = f.at(name);
    std::vector<T> v(t.numel());
    if (!v.empty())
        std::memcpy(v.data(), f.raw(t), v.size() * sizeof(T));
    return v;
}

// The parse of `bytes` fails naming the file and every part.
void expect_bad(const std::string& bytes, std::vector<std::string> parts) {
    parts.insert(parts.begin(), "bad.safetensors: ");
    expect_invalid([&] { parse_safetensors(bytes, "bad.safetensors"); }, parts);
}

} // namespace

TEST(SafeTensors, EveryDtypeAndShapeRoundTrips) {
    ScratchDir dir;
    const std::vector<float> f32 = {1.5f, -0.f, 3.25e-41f, std::numeric_limits<float>::max(),
                                    -7.f, 0.1f};
    const std::vector<std::uint16_t> f16 = {0x3c00, 0xc000, 0x0001, 0x7bff};
    const std::vector<double> f64 = {0.1, -1e30, 5e-324};
    const std::vector<std::int32_t> i32 = {std::numeric_limits<std::int32_t>::min(), -1, 0, 7};
    const std::vector<std::int64_t> i64 = {-3, 1LL << 40, 5};
    const std::vector<std::uint8_t> u8 = {0, 1, 128, 255, 9};
    const float scalar = 42.5f;
    const std::map<std::string, std::string> metadata = {{"config", "{\"name\": \"tiny\"}"},
                                                         {"format", "pt"},
                                                         {"unicode", "gr\xc3\xb6\xc3\x9f"
                                                                     "e"}};
    write_safetensors(dir.file("w.safetensors"),
                      {{"encoder.f32", "F32", {2, 3}, f32.data()},
                       {"f16", "F16", {4}, f16.data()},
                       {"f64", "F64", {3, 1}, f64.data()},
                       {"i32", "I32", {2, 2}, i32.data()},
                       {"i64", "I64", {3}, i64.data()},
                       {"u8", "U8", {5}, u8.data()},
                       {"scalar", "F32", {}, &scalar},
                       {"empty", "F32", {0, 4}, nullptr}},
                      metadata);
    EXPECT_EQ(dir.entries(), std::vector<std::string>{"w.safetensors"});

    const SafeTensorsFile f = read_safetensors(dir.file("w.safetensors"));
    EXPECT_EQ(f.source(), dir.file("w.safetensors"));
    EXPECT_EQ(f.metadata(), metadata);
    // The header keeps the writer's order.
    std::vector<std::string> names;
    for (const auto& t : f.tensors())
        names.push_back(t.name);
    EXPECT_EQ(names, (std::vector<std::string>{"encoder.f32", "f16", "f64", "i32", "i64", "u8",
                                               "scalar", "empty"}));
    EXPECT_EQ(f.at("f64").shape, (std::vector<std::int64_t>{3, 1}));
    EXPECT_EQ(f.at("scalar").shape, std::vector<std::int64_t>{});
    EXPECT_EQ(f.at("scalar").numel(), 1u);
    EXPECT_EQ(f.at("empty").numel(), 0u);
    EXPECT_EQ(f.at("empty").begin, f.at("empty").end);
    EXPECT_EQ(f.at("u8").dtype, "U8");
    EXPECT_EQ(f.find("nope"), nullptr);

    // Bit for bit, as written.
    const auto back = f.read_f32("encoder.f32");
    ASSERT_EQ(back.size(), f32.size());
    for (size_t i = 0; i < f32.size(); ++i)
        EXPECT_EQ(bits_of(back[i]), bits_of(f32[i])) << i;
    EXPECT_EQ(values_of<std::uint16_t>(f, "f16"), f16);
    EXPECT_EQ(values_of<double>(f, "f64"), f64);
    EXPECT_EQ(f.read_i32("i32"), i32);
    EXPECT_EQ(values_of<std::int64_t>(f, "i64"), i64);
    EXPECT_EQ(values_of<std::uint8_t>(f, "u8"), u8);
    EXPECT_EQ(f.read_f32("scalar"), std::vector<float>{42.5f});
    EXPECT_TRUE(f.read_f32("empty").empty());

    // Conversions: F16 exactly, F64 rounded to nearest, integers widened or range-checked.
    EXPECT_EQ(f.read_f32("f16"), (std::vector<float>{1.f, -2.f, 0x1p-24f, 65504.f}));
    EXPECT_EQ(f.read_f32("f64"), (std::vector<float>{0.1f, static_cast<float>(-1e30), 0.f}));
}

TEST(SafeTensors, ConversionsRefuseWhatDoesNotFit) {
    const double big = 1e300;
    const std::int64_t wide = 1LL << 40;
    const float x = 1.f;
    const std::string bytes = safetensors_bytes(
        {{"big", "F64", {1}, &big}, {"wide", "I64", {1}, &wide}, {"x", "F32", {}, &x}}, {});
    const SafeTensorsFile f = parse_safetensors(bytes, "c.safetensors");
    expect_invalid(
        [&] { f.read_f32("big"); },
        {"c.safetensors: tensor \"big\": F64 element 0 (1e+300) is beyond the f32 range"});
    expect_invalid([&] { f.read_i32("wide"); },
                   {"c.safetensors: tensor \"wide\"", "element 0", "does not fit int32"});
    expect_invalid([&] { f.read_f32("wide"); }, {"tensor \"wide\"", "I64 is an integer type"});
    expect_invalid([&] { f.read_i32("x"); }, {"tensor \"x\"", "F32 is a float type"});
    expect_invalid([&] { f.read_f32("missing"); }, {"c.safetensors: no tensor \"missing\""});
}

TEST(SafeTensors, F16StorageKeepsHalfPrecision) {
    ScratchDir dir;
    std::mt19937_64 rng(3);
    std::uniform_real_distribution<float> unit(-1.f, 1.f);
    std::vector<float> x(1000);
    for (float& v : x)
        v = unit(rng) * std::pow(10.f, 4.f * unit(rng)); // magnitudes 1e-4 .. 1e4
    x[0] = 0.f;
    x[1] = 65504.f;
    x[2] = 1e-7f; // an f16 subnormal
    const std::vector<std::int32_t> ids = {1, 2, 3};
    write_safetensors(dir.file("h.safetensors"),
                      {{"w", "F32", {10, 100}, x.data()}, {"ids", "I32", {3}, ids.data()}}, {},
                      /*f16=*/true);
    const SafeTensorsFile f = read_safetensors(dir.file("h.safetensors"));
    EXPECT_EQ(f.at("w").dtype, "F16");
    EXPECT_EQ(f.at("w").end - f.at("w").begin, 2000u);
    EXPECT_EQ(f.at("ids").dtype, "I32") << "only F32 tensors are narrowed";
    EXPECT_EQ(f.read_i32("ids"), ids);
    const auto back = f.read_f32("w");
    for (size_t i = 0; i < x.size(); ++i) // half an ulp of f16, or of its subnormals
        EXPECT_LE(std::abs(back[i] - x[i]), std::max(std::abs(x[i]) * 0x1p-11f, 0x1p-25f))
            << i << ": " << x[i];
    EXPECT_EQ(back[1], 65504.f);

    const float too_big = 70000.f;
    expect_invalid(
        [&] {
            write_safetensors(dir.file("o.safetensors"), {{"big", "F32", {1}, &too_big}}, {}, true);
        },
        {dir.file("o.safetensors"), "tensor \"big\"", "element 0 (70000) is beyond the f16 range"});
}

TEST(SafeTensors, HalfConversionRoundsToNearestEven) {
    EXPECT_EQ(f32_to_f16(1.f), 0x3c00);
    EXPECT_EQ(f32_to_f16(1.f + 0x1p-11f), 0x3c00);     // a tie: down to the even 1.0
    EXPECT_EQ(f32_to_f16(1.f + 3 * 0x1p-11f), 0x3c02); // a tie: up to the even neighbour
    EXPECT_EQ(f32_to_f16(65519.f), 0x7bff);
    EXPECT_EQ(f32_to_f16(65520.f), 0x7c00); // rounds to infinity
    EXPECT_EQ(f32_to_f16(0x1p-24f), 0x0001);
    EXPECT_EQ(f32_to_f16(0x1p-25f), 0x0000);        // a tie between 0 and the smallest subnormal
    EXPECT_EQ(f32_to_f16(1.5f * 0x1p-24f), 0x0002); // a tie: up to the even 2 units
    EXPECT_EQ(f32_to_f16(0x1p-14f - 0x1p-26f), 0x0400); // carries into the smallest normal
    EXPECT_EQ(f32_to_f16(-0.f), 0x8000);
    EXPECT_EQ(f32_to_f16(-std::numeric_limits<float>::infinity()), 0xfc00);
    EXPECT_TRUE(std::isnan(f16_to_f32(f32_to_f16(std::numeric_limits<float>::quiet_NaN()))));
    EXPECT_TRUE(std::isnan(f16_to_f32(f32_to_f16(float_of(0x7f800001))))) << "a signalling NaN";
    EXPECT_EQ(f16_to_f32(0xfc00), -std::numeric_limits<float>::infinity());

    // Exhaustively: every finite half converts exactly and back, and between neighbours a and b
    // (same sign) the midpoint goes to the even one, anything off it to the nearer one.
    for (std::uint32_t h = 0; h < 0x10000; ++h) {
        const auto a = static_cast<std::uint16_t>(h);
        if ((a & 0x7c00) == 0x7c00)
            continue;
        const float fa = f16_to_f32(a);
        ASSERT_EQ(f32_to_f16(fa), a) << std::hex << h;
        if ((a & 0x7fff) == 0x7bff)
            continue;
        const auto b = static_cast<std::uint16_t>(a + 1);
        const float fb = f16_to_f32(b);
        ASSERT_EQ(std::abs(fb) > std::abs(fa), true) << std::hex << h;
        const float mid = (fa + fb) / 2; // exact: two neighbours differ in their last bit
        ASSERT_EQ(f32_to_f16(mid), (a & 1) ? b : a) << std::hex << h;
        ASSERT_EQ(f32_to_f16(std::nextafter(mid, fa)), a) << std::hex << h;
        ASSERT_EQ(f32_to_f16(std::nextafter(mid, fb)), b) << std::hex << h;
    }
}

// Worked out by hand from the format: the header is compact JSON, "__metadata__" first, entries
// in the given order with dtype, shape, data_offsets; its 132 bytes are padded with 4 spaces to
// 136 = 0x88, the length prefix; then 1.0f, -2.0f and int32 7, little-endian.
TEST(SafeTensors, WriterProducesTheFormatByteForByte) {
    const std::string header =
        R"({"__metadata__":{"k":"v"},"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},)"
        R"("b":{"dtype":"I32","shape":[],"data_offsets":[8,12]}}    )";
    const std::string expected = std::string("\x88\0\0\0\0\0\0\0", 8) + header +
                                 std::string("\0\0\x80\x3f\0\0\0\xc0\x07\0\0\0", 12);
    ASSERT_EQ(expected.size(), 8u + 136u + 12u);
    const float a[] = {1.f, -2.f};
    const std::int32_t b = 7;
    EXPECT_EQ(safetensors_bytes({{"a", "F32", {2}, a}, {"b", "I32", {}, &b}}, {{"k", "v"}}),
              expected);

    // And the reader takes it, padding included.
    const SafeTensorsFile f = parse_safetensors(expected, "hand.safetensors");
    EXPECT_EQ(f.read_f32("a"), (std::vector<float>{1.f, -2.f}));
    EXPECT_EQ(f.read_i32("b"), std::vector<std::int32_t>{7});
    EXPECT_EQ(f.metadata().at("k"), "v");

    // Without metadata there is no "__metadata__" entry; {} pads to 8 bytes.
    EXPECT_EQ(safetensors_bytes({}, {}), std::string("\x08\0\0\0\0\0\0\0{}      ", 16));
}

TEST(SafeTensors, MalformedFramingIsReported) {
    expect_bad("abc", {"3 bytes, shorter than the 8-byte header length"});
    expect_bad(u64_le(1000) + "{}",
               {"header length 1000 goes beyond the end of the file (10 bytes)"});
    expect_bad(file_with("{\"w\": "), {"the header is not JSON"});
    expect_bad(file_with("[1, 2]"), {"the header is a JSON array, not an object"});
    expect_bad(file_with("{\"__metadata__\": {\"k\": 1}}"),
               {"__metadata__ value \"k\" is a number, not a string"});
    expect_bad(file_with("{\"__metadata__\": [\"k\"]}"), {"__metadata__ is a JSON array"});
}

TEST(SafeTensors, MalformedEntriesNameTheTensor) {
    const std::string data(8, '\0');
    const auto entry = [&](const std::string& fields) {
        return file_with("{\"ok\": {\"dtype\": \"F32\", \"shape\": [1], \"data_offsets\": [0, 4]}, "
                         "\"w\": {" +
                             fields + "}}",
                         data);
    };
    const std::string dtype = "\"dtype\": \"F32\"";
    const std::string shape = "\"shape\": [1]";
    const std::string offsets = "\"data_offsets\": [4, 8]";
    EXPECT_NO_THROW(parse_safetensors(entry(dtype + ", " + shape + ", " + offsets), "good"));

    expect_bad(entry(shape + ", " + offsets), {"tensor \"w\": no dtype"});
    expect_bad(entry(dtype + ", " + offsets), {"tensor \"w\": no shape"});
    expect_bad(entry(dtype + ", " + shape), {"tensor \"w\": no data_offsets"});
    expect_bad(file_with("{\"w\": 3}"),
               {"tensor \"w\": the entry is a JSON number, not an object"});
    expect_bad(entry("\"dtype\": \"BF16\", " + shape + ", " + offsets),
               {"tensor \"w\": unsupported dtype \"BF16\""});
    expect_bad(entry("\"dtype\": 4, " + shape + ", " + offsets),
               {"tensor \"w\": dtype is a number, not a string"});
    expect_bad(entry(dtype + ", \"shape\": [-1], " + offsets),
               {"tensor \"w\": dimension 0 -1 is negative"});
    expect_bad(entry(dtype + ", \"shape\": [1, 2.5], " + offsets),
               {"tensor \"w\": dimension 1 2.5 is not an integer"});
    expect_bad(entry(dtype + ", \"shape\": 1, " + offsets),
               {"tensor \"w\": shape is a number, not an array"});
    expect_bad(entry(dtype + ", " + shape + ", \"data_offsets\": [4]"),
               {"tensor \"w\": data_offsets [4] is not an array [begin, end]"});
    expect_bad(entry(dtype + ", " + shape + ", \"data_offsets\": [8, 4]"),
               {"tensor \"w\": data_offsets [8, 4] end before they begin"});
    expect_bad(entry(dtype + ", " + shape + ", \"data_offsets\": [4, \"8\"]"),
               {"tensor \"w\": data_offsets end is a string, not an integer"});
    expect_bad(entry(dtype + ", \"shape\": [2], " + offsets),
               {"tensor \"w\": data_offsets [4, 8] hold 4 bytes, F32 [2] needs 8"});
    expect_bad(entry("\"dtype\": \"F16\", \"shape\": [1], " + offsets),
               {"tensor \"w\": data_offsets [4, 8] hold 4 bytes, F16 [1] needs 2"});
    expect_bad(entry(dtype + ", \"shape\": [4294967296, 4294967296], " + offsets),
               {"tensor \"w\": shape [4294967296, 4294967296] is too large"});
    expect_bad(file_with("{\"w\": {" + dtype + ", " + shape +
                             ", \"data_offsets\": [0, 4]}, "
                             "\"w\": {" +
                             dtype + ", " + shape + ", " + offsets + "}}",
                         data),
               {"the header lists tensor \"w\" twice"});
}

TEST(SafeTensors, DataLayoutErrorsNameTheTensor) {
    const auto two = [](const std::string& a, const std::string& b, size_t data) {
        return file_with(
            "{\"a\": {\"dtype\": \"F32\", \"shape\": [2], \"data_offsets\": " + a +
                "}, \"w\": {\"dtype\": \"F32\", \"shape\": [2], \"data_offsets\": " + b + "}}",
            std::string(data, '\0'));
    };
    EXPECT_NO_THROW(parse_safetensors(two("[0, 8]", "[8, 16]", 16), "good"));
    EXPECT_NO_THROW(parse_safetensors(two("[8, 16]", "[0, 8]", 16), "good")) << "any order";
    expect_bad(two("[0, 8]", "[4, 12]", 12),
               {"tensor \"w\": data_offsets [4, 12] overlap those of tensor \"a\""});
    expect_bad(two("[0, 8]", "[12, 20]", 20),
               {"tensor \"w\": data_offsets [12, 20] leave bytes [8, 12)", "to no tensor"});
    expect_bad(
        two("[0, 8]", "[8, 16]", 12),
        {"tensor \"w\": data_offsets [8, 16] go beyond the data section (12 bytes)", "truncated"});
    expect_bad(two("[0, 8]", "[8, 16]", 19),
               {"3 bytes after the last tensor (the data section has 19, the tensors use 16)"});
    expect_bad(file_with("{}", "xx"), {"2 bytes after the last tensor"});
}

TEST(SafeTensors, TruncatedFileIsReported) {
    ScratchDir dir;
    const std::vector<float> x(64, 1.f);
    write_safetensors(dir.file("t.safetensors"),
                      {{"a", "F32", {8}, x.data()}, {"b", "F32", {8, 7}, x.data()}}, {});
    const std::string whole = read_text(dir.file("t.safetensors"));
    write_text(dir.file("t.safetensors"), whole.substr(0, whole.size() - 5));
    expect_invalid([&] { read_safetensors(dir.file("t.safetensors")); },
                   {dir.file("t.safetensors") + ": tensor \"b\"", "truncated"});
    write_text(dir.file("t.safetensors"), whole.substr(0, 40));
    expect_invalid([&] { read_safetensors(dir.file("t.safetensors")); },
                   {dir.file("t.safetensors") + ": the header length", "goes beyond the end"});
    expect_invalid([&] { read_safetensors(dir.file("absent.safetensors")); },
                   {dir.file("absent.safetensors"), "no such file"});
}

TEST(SafeTensors, WriterRefusesBadTensors) {
    ScratchDir dir;
    const float x[2] = {1.f, 2.f};
    const std::string path = dir.file("w.safetensors");
    const auto refuses = [&](const std::vector<SafeTensorOut>& ts,
                             const std::vector<std::string>& parts) {
        std::vector<std::string> all = {path};
        all.insert(all.end(), parts.begin(), parts.end());
        expect_invalid([&] { write_safetensors(path, ts, {}); }, all);
    };
    refuses({{"w", "BF16", {2}, x}}, {"tensor \"w\": unsupported dtype \"BF16\""});
    refuses({{"w", "F32", {-2}, x}}, {"tensor \"w\": shape [-2] has a negative dimension"});
    refuses({{"w", "F32", {2}, nullptr}}, {"tensor \"w\": no data for 8 bytes"});
    refuses({{"w", "F32", {2}, x}, {"w", "F32", {1}, x}}, {"tensor \"w\": given twice"});
    refuses({{"__metadata__", "F32", {2}, x}}, {"not a usable tensor name"});
    refuses({{"", "F32", {2}, x}}, {"not a usable tensor name"});
    EXPECT_EQ(dir.entries(), std::vector<std::string>{}) << "nothing written on failure";
}

TEST(SafeTensors, AtomicWriteLeavesNoTemporaryAndNamesAnUnwritablePath) {
    ScratchDir dir;
    const float x[2] = {1.f, 2.f};
    write_safetensors(dir.file("w.safetensors"), {{"a", "F32", {2}, x}}, {{"step", "1"}});
    write_safetensors(dir.file("w.safetensors"), {{"a", "F32", {1}, x}}, {{"step", "2"}});
    EXPECT_EQ(dir.entries(), std::vector<std::string>{"w.safetensors"});
    EXPECT_EQ(read_safetensors(dir.file("w.safetensors")).metadata().at("step"), "2");

    const std::string missing = dir.file("no-such-folder/w.safetensors");
    expect_invalid(
        [&] {
            write_safetensors(missing, {{"a", "F32", {2}, x}}, {});
        },
        {missing, "does not exist"});
    expect_invalid(
        [&] {
            write_safetensors(dir.str(), {{"a", "F32", {2}, x}}, {});
        },
        {dir.str(), "is a folder"});
    EXPECT_EQ(dir.entries(), std::vector<std::string>{"w.safetensors"});
}

namespace {

// A file with a few tensors, and the model's view of it.
SafeTensorsFile model_file() {
    static const std::vector<float> zeros(384 * 128, 0.f);
    return parse_safetensors(
        safetensors_bytes({{"encoder.blocks.0.attn.qkv.weight", "F32", {384, 128}, zeros.data()},
                           {"encoder.blocks.0.attn.qkv.bias", "F32", {384}, zeros.data()},
                           {"step", "I64", {}, zeros.data()},
                           {"sdf.out.weight", "F16", {1, 64}, zeros.data()}},
                          {}),
        "ckpt.safetensors");
}

std::vector<ExpectedTensor> model_expects() {
    return {{"encoder.blocks.0.attn.qkv.weight", {384, 128}, {"F32", "F16"}},
            {"encoder.blocks.0.attn.qkv.bias", {384}, {"F32", "F16"}},
            {"step", {}, {"I64"}},
            {"sdf.out.weight", {1, 64}, {}}};
}

} // namespace

TEST(SafeTensors, RequireTensorsAcceptsAMatchingFile) {
    EXPECT_NO_THROW(require_tensors(model_file(), model_expects()));
    auto fewer = model_expects();
    fewer.pop_back();
    EXPECT_NO_THROW(require_tensors(model_file(), fewer, /*allow_extra=*/true));
}

TEST(SafeTensors, RequireTensorsListsTheProblems) {
    const SafeTensorsFile f = model_file();
    auto e = model_expects();
    e[0].shape = {384, 64};
    e[2].dtypes = {"I32"};
    e.push_back({"sdf.out.bias", {1}, {"F32"}});
    e.erase(e.begin() + 3); // sdf.out.weight is now extra
    expect_invalid(
        [&] { require_tensors(f, e); },
        {"ckpt.safetensors: 4 problems with the tensors the model expects:",
         "\n  encoder.blocks.0.attn.qkv.weight: shape [384, 128] in the file, the model expects "
         "[384, 64]",
         "\n  step: dtype I64 in the file, the model expects I32",
         "\n  sdf.out.bias: missing (the model expects F32 [1])",
         "\n  sdf.out.weight: in the file (F16 [1, 64]) but not in the model"});

    // Many problems: the count of all, the first five of them.
    std::vector<ExpectedTensor> many;
    for (int i = 0; i < 9; ++i)
        many.push_back({"t" + std::to_string(i), {2}, {"F32", "F16", "F64"}});
    try {
        require_tensors(f, many);
        ADD_FAILURE() << "no error";
    } catch (const gcray::InvalidArgument& err) {
        const std::string msg = err.what();
        EXPECT_NE(msg.find("ckpt.safetensors: 13 problems with the tensors the model expects "
                           "(the first 5):"),
                  std::string::npos)
            << msg;
        EXPECT_NE(msg.find("t4: missing (the model expects F32, F16 or F64 [2])"),
                  std::string::npos)
            << msg;
        EXPECT_EQ(msg.find("t5:"), std::string::npos) << msg;
    }
}

// The C++ half of CTest io.safetensors_pytorch: tests/reference/safetensors_io.py sets
// GCRAY_SAFETENSORS_INTEROP to a folder, runs WriteForPython, checks the files with numpy and
// torch, writes python.safetensors there and runs ReadFromPython. Skipped when run alone.
namespace {

const char* interop_dir() {
    return std::getenv("GCRAY_SAFETENSORS_INTEROP");
}

// The values both sides agree on (safetensors_io.py computes the same).
std::vector<float> interop_f32() {
    std::vector<float> v(24);
    for (size_t i = 0; i < v.size(); ++i)
        v[i] = (static_cast<float>(i) - 11.f) * 0.375f;
    const std::uint32_t specials[] = {0x80000000u, 0x00000001u, 0x7f7fffffu, 0x7f800000u,
                                      0x7fc00001u};
    for (size_t i = 0; i < 5; ++i)
        v[i] = float_of(specials[i]);
    return v;
}

// f32 values to store as F16: scattered bit patterns within the f16 range, and the midpoint of
// every pair of neighbouring positive halves (the ties of round-to-nearest-even).
std::vector<float> interop_halved() {
    std::vector<float> v;
    for (std::uint64_t i = 0; i < 20000; ++i) {
        const float x = float_of(static_cast<std::uint32_t>((i * 0x9E3779B1ull) % (1ull << 32)));
        if (std::isfinite(x) && std::abs(x) < 65504.f)
            v.push_back(x);
    }
    for (std::uint16_t h = 0; h < 0x7bff; ++h)
        v.push_back((f16_to_f32(h) + f16_to_f32(static_cast<std::uint16_t>(h + 1))) / 2);
    return v;
}

} // namespace

TEST(SafeTensorsInterop, WriteForPython) {
    if (interop_dir() == nullptr)
        GTEST_SKIP() << "run by CTest io.safetensors_pytorch (GCRAY_SAFETENSORS_INTEROP unset)";
    const std::string dir = interop_dir();
    const auto f32 = interop_f32();
    const double f64[] = {0.1, -1e300, 5e-324, 3.141592653589793, -0.0};
    const std::int32_t i32[] = {std::numeric_limits<std::int32_t>::min(), -1, 0, 1, 123456789,
                                std::numeric_limits<std::int32_t>::max()};
    const std::int64_t i64[] = {std::numeric_limits<std::int64_t>::min(), -1, (1LL << 40) + 3,
                                std::numeric_limits<std::int64_t>::max()};
    std::vector<std::uint8_t> u8(256);
    for (size_t i = 0; i < u8.size(); ++i)
        u8[i] = static_cast<std::uint8_t>(i);
    const float scalar = 42.5f;
    const std::map<std::string, std::string> metadata = {{"config", "{\"a\": 1}"},
                                                         {"unicode", "gr\xc3\xb6\xc3\x9f"
                                                                     "e \xe2\x9c\x93"}};
    write_safetensors(dir + "/cpp.safetensors",
                      {{"f32", "F32", {2, 3, 4}, f32.data()},
                       {"f64", "F64", {5}, f64},
                       {"i32", "I32", {3, 2}, i32},
                       {"i64", "I64", {4}, i64},
                       {"u8", "U8", {16, 16}, u8.data()},
                       {"scalar", "F32", {}, &scalar},
                       {"empty", "F32", {0, 3}, nullptr}},
                      metadata);
    const auto halved = interop_halved();
    write_safetensors(dir + "/cpp_f16.safetensors",
                      {{"halved", "F32", {static_cast<std::int64_t>(halved.size())}, halved.data()},
                       {"i32", "I32", {3, 2}, i32}},
                      {}, /*f16=*/true);
    // Python checks the values; here, that both files are what was asked for.
    const SafeTensorsFile back = read_safetensors(dir + "/cpp.safetensors");
    EXPECT_EQ(back.tensors().size(), 7u);
    EXPECT_EQ(back.metadata(), metadata);
    EXPECT_EQ(back.read_f32("scalar"), std::vector<float>{42.5f});
    EXPECT_EQ(read_safetensors(dir + "/cpp_f16.safetensors").at("halved").dtype, "F16");
}

TEST(SafeTensorsInterop, ReadFromPython) {
    if (interop_dir() == nullptr)
        GTEST_SKIP() << "run by CTest io.safetensors_pytorch (GCRAY_SAFETENSORS_INTEROP unset)";
    const SafeTensorsFile f = read_safetensors(std::string(interop_dir()) + "/python.safetensors");
    EXPECT_EQ(f.metadata().at("written_by"), "safetensors_io.py");

    // Every half bit pattern against torch's own conversion of it to float.
    const auto& all = f.at("f16_all");
    EXPECT_EQ(all.dtype, "F16");
    EXPECT_EQ(all.shape, std::vector<std::int64_t>{65536});
    const auto halves = f.read_f32("f16_all");
    const auto torch_halves = f.read_f32("f16_all_as_f32");
    ASSERT_EQ(halves.size(), 65536u);
    ASSERT_EQ(torch_halves.size(), 65536u);
    for (size_t i = 0; i < halves.size(); ++i) {
        if (std::isnan(torch_halves[i]))
            EXPECT_TRUE(std::isnan(halves[i])) << i;
        else
            ASSERT_EQ(bits_of(halves[i]), bits_of(torch_halves[i])) << std::hex << i;
    }
    // F64 rounded to f32 the way torch's .float() does.
    const auto doubles = f.read_f32("f64_random");
    const auto torch_doubles = f.read_f32("f64_random_as_f32");
    ASSERT_EQ(doubles.size(), torch_doubles.size());
    for (size_t i = 0; i < doubles.size(); ++i)
        ASSERT_EQ(bits_of(doubles[i]), bits_of(torch_doubles[i])) << i;

    std::vector<std::int32_t> expect_i64(10), expect_i32(6), expect_u8(256);
    for (int i = 0; i < 10; ++i)
        expect_i64[static_cast<size_t>(i)] = i - 5;
    for (int i = 0; i < 6; ++i)
        expect_i32[static_cast<size_t>(i)] = i * 1000 - 2500;
    for (int i = 0; i < 256; ++i)
        expect_u8[static_cast<size_t>(i)] = i;
    EXPECT_EQ(f.read_i32("i64"), expect_i64);
    EXPECT_EQ(f.at("i32").shape, (std::vector<std::int64_t>{2, 3}));
    EXPECT_EQ(f.read_i32("i32"), expect_i32);
    EXPECT_EQ(f.read_i32("u8"), expect_u8);
    EXPECT_EQ(f.read_f32("scalar"), std::vector<float>{3.25f});
    EXPECT_EQ(f.at("scalar").shape, std::vector<std::int64_t>{});
    EXPECT_EQ(f.at("empty").shape, (std::vector<std::int64_t>{2, 0}));
    EXPECT_EQ(f.at("empty").dtype, "F16");
    const auto weights = f.read_f32("weight");
    ASSERT_EQ(weights.size(), 12u);
    for (size_t i = 0; i < weights.size(); ++i)
        EXPECT_EQ(weights[i], static_cast<float>(i) * 0.5f - 1.f);
}
