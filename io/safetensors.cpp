// safetensors reading (with every check the format allows, so a damaged checkpoint fails with a
// message instead of loading garbage) and writing, plus the model-side check of a file's tensors.
#include "io/safetensors.hpp"

#include "io/atomic_file.hpp"
#include "runtime/error.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <numeric>
#include <set>
#include <utility>

// The data section is copied to and from host arrays with memcpy.
static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "safetensors I/O assumes a little-endian "
                                                         "host");

namespace gcray::io {

namespace {

using ojson = nlohmann::ordered_json;

constexpr const char* kMetadataKey = "__metadata__";
constexpr const char* kDtypes = "F32, F16, F64, I32, I64, U8";

std::string in_quotes(const std::string& s) {
    return "\"" + s + "\"";
}

// Enough digits to tell the value apart, without std::to_string's 300 digits for 1e300.
std::string number_text(double x) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.9g", x);
    return buf;
}

std::string shape_text(const std::vector<std::int64_t>& shape) {
    std::string s = "[";
    for (size_t i = 0; i < shape.size(); ++i)
        s += (i ? ", " : "") + std::to_string(shape[i]);
    return s + "]";
}

// numel * elem_size without overflow; false when it does not fit a size_t.
bool byte_count(const std::vector<std::int64_t>& shape, std::size_t elem_size, std::size_t& out) {
    std::size_t n = elem_size;
    for (const std::int64_t d : shape)
        if (d < 0 || __builtin_mul_overflow(n, static_cast<std::size_t>(d), &n))
            return false;
    out = n;
    return true;
}

std::uint64_t read_u64_le(const unsigned char* p) {
    std::uint64_t v = 0;
    for (int i = 7; i >= 0; --i)
        v = (v << 8) | p[i];
    return v;
}

std::string u64_le(std::uint64_t v) {
    std::string s(8, '\0');
    for (int i = 0; i < 8; ++i)
        s[static_cast<size_t>(i)] = static_cast<char>((v >> (8 * i)) & 0xff);
    return s;
}

// nlohmann keeps the last of repeated object keys without a word; a repeated tensor name must be
// an error, so the parse callback tracks the keys of every open object.
ojson parse_header(const std::string& text, const std::string& source) {
    std::vector<std::set<std::string>> open;
    std::string duplicate;
    const ojson::parser_callback_t track = [&](int, ojson::parse_event_t event, ojson& parsed) {
        if (event == ojson::parse_event_t::object_start)
            open.emplace_back();
        else if (event == ojson::parse_event_t::object_end)
            open.pop_back();
        else if (event == ojson::parse_event_t::key && !open.empty() && duplicate.empty() &&
                 !open.back().insert(parsed.get<std::string>()).second)
            duplicate =
                (open.size() == 1 ? "tensor " : "key ") + in_quotes(parsed.get<std::string>());
        return true;
    };
    ojson header;
    try {
        header = ojson::parse(text, track);
    } catch (const ojson::exception& e) { // parse_error, and out_of_range for 1e999
        throw InvalidArgument(source + ": the header is not JSON: " + e.what());
    }
    if (!header.is_object())
        throw InvalidArgument(source + ": the header is a JSON " + header.type_name() +
                              ", not an object");
    if (!duplicate.empty())
        throw InvalidArgument(source + ": the header lists " + duplicate + " twice");
    return header;
}

// A JSON integer >= 0 that fits int64 (shapes) or size_t (offsets); `what` names it in errors.
std::uint64_t non_negative_integer(const ojson& v, const std::string& where,
                                   const std::string& what) {
    if (!v.is_number())
        throw InvalidArgument(where + ": " + what + " is a " + v.type_name() + ", not an integer");
    if (!v.is_number_integer())
        throw InvalidArgument(where + ": " + what + " " + v.dump() + " is not an integer");
    if (!v.is_number_unsigned())
        throw InvalidArgument(where + ": " + what + " " + v.dump() + " is negative");
    const auto x = v.get<std::uint64_t>();
    if (x > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max()))
        throw InvalidArgument(where + ": " + what + " " + v.dump() + " is too large");
    return x;
}

SafeTensorInfo parse_entry(const std::string& name, const ojson& entry, const std::string& where) {
    if (!entry.is_object())
        throw InvalidArgument(where + ": the entry is a JSON " + entry.type_name() +
                              ", not an object with dtype, shape and data_offsets");
    for (const char* key : {"dtype", "shape", "data_offsets"})
        if (!entry.contains(key))
            throw InvalidArgument(where + ": no " + key);

    SafeTensorInfo t;
    t.name = name;
    const ojson& dtype = entry["dtype"];
    if (!dtype.is_string())
        throw InvalidArgument(where + ": dtype is a " + dtype.type_name() + ", not a string");
    t.dtype = dtype.get<std::string>();
    if (safetensors_dtype_size(t.dtype) == 0)
        throw InvalidArgument(where + ": unsupported dtype " + in_quotes(t.dtype) +
                              " (gcray reads " + kDtypes + ")");

    const ojson& shape = entry["shape"];
    if (!shape.is_array())
        throw InvalidArgument(where + ": shape is a " + shape.type_name() + ", not an array");
    for (size_t i = 0; i < shape.size(); ++i)
        t.shape.push_back(static_cast<std::int64_t>(
            non_negative_integer(shape[i], where, "dimension " + std::to_string(i))));

    const ojson& offsets = entry["data_offsets"];
    if (!offsets.is_array() || offsets.size() != 2)
        throw InvalidArgument(where + ": data_offsets " + offsets.dump() +
                              " is not an array [begin, end]");
    t.begin = non_negative_integer(offsets[0], where, "data_offsets begin");
    t.end = non_negative_integer(offsets[1], where, "data_offsets end");
    if (t.begin > t.end)
        throw InvalidArgument(where + ": data_offsets [" + std::to_string(t.begin) + ", " +
                              std::to_string(t.end) + "] end before they begin");

    std::size_t bytes = 0;
    if (!byte_count(t.shape, safetensors_dtype_size(t.dtype), bytes))
        throw InvalidArgument(where + ": shape " + shape_text(t.shape) + " is too large");
    if (bytes != t.end - t.begin)
        throw InvalidArgument(where + ": data_offsets [" + std::to_string(t.begin) + ", " +
                              std::to_string(t.end) + "] hold " + std::to_string(t.end - t.begin) +
                              " bytes, " + t.dtype + " " + shape_text(t.shape) + " needs " +
                              std::to_string(bytes));
    return t;
}

std::map<std::string, std::string> parse_metadata(const ojson& v, const std::string& source) {
    std::map<std::string, std::string> metadata;
    if (v.is_null())
        return metadata;
    if (!v.is_object())
        throw InvalidArgument(source + ": " + kMetadataKey + " is a JSON " + v.type_name() +
                              ", not an object of strings");
    for (const auto& [key, value] : v.items()) {
        if (!value.is_string())
            throw InvalidArgument(source + ": " + kMetadataKey + " value " + in_quotes(key) +
                                  " is a " + value.type_name() + ", not a string");
        metadata[key] = value.get<std::string>();
    }
    return metadata;
}

// The tensors must tile the data section: no overlaps, no gaps, nothing outside it or after it
// (the format's rule; a truncated or padded file breaks it).
void check_layout(const std::vector<SafeTensorInfo>& tensors, std::size_t data_size,
                  const std::string& source) {
    for (const SafeTensorInfo& t : tensors)
        if (t.end > data_size)
            throw InvalidArgument(source + ": tensor " + in_quotes(t.name) + ": data_offsets [" +
                                  std::to_string(t.begin) + ", " + std::to_string(t.end) +
                                  "] go beyond the data section (" + std::to_string(data_size) +
                                  " bytes): the file is truncated");
    std::vector<size_t> order(tensors.size());
    std::iota(order.begin(), order.end(), size_t{0});
    std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
        return std::make_pair(tensors[a].begin, tensors[a].end) <
               std::make_pair(tensors[b].begin, tensors[b].end);
    });
    std::size_t covered = 0;
    const SafeTensorInfo* previous = nullptr;
    for (const size_t i : order) {
        const SafeTensorInfo& t = tensors[i];
        if (t.begin < covered)
            throw InvalidArgument(source + ": tensor " + in_quotes(t.name) + ": data_offsets [" +
                                  std::to_string(t.begin) + ", " + std::to_string(t.end) +
                                  "] overlap those of tensor " + in_quotes(previous->name));
        if (t.begin > covered)
            throw InvalidArgument(source + ": tensor " + in_quotes(t.name) + ": data_offsets [" +
                                  std::to_string(t.begin) + ", " + std::to_string(t.end) +
                                  "] leave bytes [" + std::to_string(covered) + ", " +
                                  std::to_string(t.begin) + ") of the data section to no tensor");
        covered = t.end;
        previous = &t;
    }
    if (covered != data_size)
        throw InvalidArgument(source + ": " + std::to_string(data_size - covered) +
                              " bytes after the last tensor (the data section has " +
                              std::to_string(data_size) + ", the tensors use " +
                              std::to_string(covered) + ")");
}

} // namespace

std::size_t SafeTensorInfo::numel() const {
    std::size_t n = 1;
    for (const std::int64_t d : shape)
        n *= static_cast<std::size_t>(d);
    return n;
}

std::size_t safetensors_dtype_size(const std::string& dtype) {
    if (dtype == "F64" || dtype == "I64")
        return 8;
    if (dtype == "F32" || dtype == "I32")
        return 4;
    if (dtype == "F16")
        return 2;
    if (dtype == "U8")
        return 1;
    return 0;
}

float f16_to_f32(std::uint16_t h) {
    const std::uint32_t sign = static_cast<std::uint32_t>(h & 0x8000u) << 16;
    const std::uint32_t exponent = (h >> 10) & 0x1fu;
    const std::uint32_t mantissa = h & 0x3ffu;
    if (exponent == 0) { // zero or subnormal: mantissa * 2^-24, exact in f32
        const float magnitude = std::ldexp(static_cast<float>(mantissa), -24);
        return sign ? -magnitude : magnitude;
    }
    std::uint32_t bits = sign | (mantissa << 13);
    bits |= exponent == 31 ? 0x7f800000u : (exponent - 15 + 127) << 23;
    float f;
    std::memcpy(&f, &bits, sizeof f);
    return f;
}

std::uint16_t f32_to_f16(float f) {
    std::uint32_t x;
    std::memcpy(&x, &f, sizeof x);
    const auto sign = static_cast<std::uint16_t>((x >> 16) & 0x8000u);
    const std::uint32_t exponent = (x >> 23) & 0xffu;
    std::uint32_t mantissa = x & 0x7fffffu;
    if (exponent == 0xff) // infinity, or a quiet NaN keeping the top of the payload
        return static_cast<std::uint16_t>(sign | 0x7c00u |
                                          (mantissa ? 0x200u | (mantissa >> 13) : 0u));
    const int e = static_cast<int>(exponent) - 127 + 15;
    if (e >= 31)
        return static_cast<std::uint16_t>(sign | 0x7c00u);
    if (e <= 0) { // an f16 subnormal (or zero): units of 2^-24
        if (e < -10)
            return sign;
        mantissa |= 0x800000u;
        const int shift = 14 - e;
        std::uint32_t h = mantissa >> shift;
        const std::uint32_t rest = mantissa & ((1u << shift) - 1);
        const std::uint32_t half = 1u << (shift - 1);
        if (rest > half || (rest == half && (h & 1u)))
            ++h; // may carry into the smallest normal, which is the right answer
        return static_cast<std::uint16_t>(sign | h);
    }
    std::uint32_t h = (static_cast<std::uint32_t>(e) << 10) | (mantissa >> 13);
    const std::uint32_t rest = mantissa & 0x1fffu;
    if (rest > 0x1000u || (rest == 0x1000u && (h & 1u)))
        ++h; // a carry out of the mantissa bumps the exponent, up to infinity
    return static_cast<std::uint16_t>(sign | h);
}

const SafeTensorInfo* SafeTensorsFile::find(const std::string& name) const {
    const auto it = index_.find(name);
    return it == index_.end() ? nullptr : &tensors_[it->second];
}

const SafeTensorInfo& SafeTensorsFile::at(const std::string& name) const {
    if (const SafeTensorInfo* t = find(name))
        return *t;
    throw InvalidArgument(source_ + ": no tensor " + in_quotes(name));
}

const unsigned char* SafeTensorsFile::raw(const SafeTensorInfo& t) const {
    return reinterpret_cast<const unsigned char*>(bytes_.data()) + data_start_ + t.begin;
}

std::vector<float> SafeTensorsFile::read_f32(const std::string& name) const {
    const SafeTensorInfo& t = at(name);
    const unsigned char* p = raw(t);
    std::vector<float> out(t.numel());
    if (t.dtype == "F32") {
        if (!out.empty())
            std::memcpy(out.data(), p, out.size() * sizeof(float));
    } else if (t.dtype == "F16") {
        for (size_t i = 0; i < out.size(); ++i) {
            std::uint16_t h;
            std::memcpy(&h, p + 2 * i, 2);
            out[i] = f16_to_f32(h);
        }
    } else if (t.dtype == "F64") {
        for (size_t i = 0; i < out.size(); ++i) {
            double d;
            std::memcpy(&d, p + 8 * i, 8);
            if (std::isfinite(d) && std::abs(d) > std::numeric_limits<float>::max())
                throw InvalidArgument(source_ + ": tensor " + in_quotes(name) + ": F64 element " +
                                      std::to_string(i) + " (" + number_text(d) +
                                      ") is beyond the f32 range");
            out[i] = static_cast<float>(d); // rounds to nearest
        }
    } else {
        throw InvalidArgument(source_ + ": tensor " + in_quotes(name) + ": dtype " + t.dtype +
                              " is an integer type, a float tensor was expected");
    }
    return out;
}

std::vector<std::int32_t> SafeTensorsFile::read_i32(const std::string& name) const {
    const SafeTensorInfo& t = at(name);
    const unsigned char* p = raw(t);
    std::vector<std::int32_t> out(t.numel());
    if (t.dtype == "I32") {
        if (!out.empty())
            std::memcpy(out.data(), p, out.size() * sizeof(std::int32_t));
    } else if (t.dtype == "U8") {
        std::copy(p, p + out.size(), out.begin());
    } else if (t.dtype == "I64") {
        for (size_t i = 0; i < out.size(); ++i) {
            std::int64_t v;
            std::memcpy(&v, p + 8 * i, 8);
            if (v < std::numeric_limits<std::int32_t>::min() ||
                v > std::numeric_limits<std::int32_t>::max())
                throw InvalidArgument(source_ + ": tensor " + in_quotes(name) + ": I64 element " +
                                      std::to_string(i) + " (" + std::to_string(v) +
                                      ") does not fit int32");
            out[i] = static_cast<std::int32_t>(v);
        }
    } else {
        throw InvalidArgument(source_ + ": tensor " + in_quotes(name) + ": dtype " + t.dtype +
                              " is a float type, an integer tensor was expected");
    }
    return out;
}

SafeTensorsFile parse_safetensors(std::string bytes, const std::string& source_name) {
    SafeTensorsFile file;
    file.source_ = source_name;
    file.bytes_ = std::move(bytes);
    const std::size_t size = file.bytes_.size();
    if (size < 8)
        throw InvalidArgument(source_name + ": " + std::to_string(size) +
                              " bytes, shorter than the 8-byte header length of a safetensors "
                              "file");
    const std::uint64_t header_size =
        read_u64_le(reinterpret_cast<const unsigned char*>(file.bytes_.data()));
    if (header_size > size - 8)
        throw InvalidArgument(source_name + ": the header length " + std::to_string(header_size) +
                              " goes beyond the end of the file (" + std::to_string(size) +
                              " bytes): truncated, or not a safetensors file");
    file.data_start_ = 8 + static_cast<std::size_t>(header_size);

    const ojson header = parse_header(file.bytes_.substr(8, header_size), source_name);
    for (const auto& [name, entry] : header.items()) {
        if (name == kMetadataKey)
            file.metadata_ = parse_metadata(entry, source_name);
        else
            file.tensors_.push_back(
                parse_entry(name, entry, source_name + ": tensor " + in_quotes(name)));
    }
    check_layout(file.tensors_, size - file.data_start_, source_name);
    for (size_t i = 0; i < file.tensors_.size(); ++i)
        file.index_.emplace(file.tensors_[i].name, i);
    return file;
}

SafeTensorsFile read_safetensors(const std::string& path) {
    return parse_safetensors(read_file_bytes(path), path);
}

std::string safetensors_bytes(const std::vector<SafeTensorOut>& tensors,
                              const std::map<std::string, std::string>& metadata, bool f16) {
    ojson header = ojson::object();
    if (!metadata.empty()) {
        ojson m = ojson::object();
        for (const auto& [key, value] : metadata)
            m[key] = value;
        header[kMetadataKey] = std::move(m);
    }
    std::string data;
    std::set<std::string> names;
    for (const SafeTensorOut& t : tensors) {
        const std::string where = "tensor " + in_quotes(t.name);
        if (t.name.empty() || t.name == kMetadataKey)
            throw InvalidArgument(where + ": not a usable tensor name");
        if (!names.insert(t.name).second)
            throw InvalidArgument(where + ": given twice");
        const std::size_t elem = safetensors_dtype_size(t.dtype);
        if (elem == 0)
            throw InvalidArgument(where + ": unsupported dtype " + in_quotes(t.dtype) + " (gcray " +
                                  "writes " + kDtypes + ")");
        std::size_t bytes = 0;
        if (!byte_count(t.shape, elem, bytes))
            throw InvalidArgument(where + ": shape " + shape_text(t.shape) +
                                  " has a negative dimension or is too large");
        if (bytes > 0 && t.data == nullptr)
            throw InvalidArgument(where + ": no data for " + std::to_string(bytes) + " bytes");

        const bool as_f16 = f16 && t.dtype == "F32";
        const std::size_t begin = data.size();
        const auto* src = static_cast<const char*>(t.data);
        if (as_f16) {
            const std::size_t n = bytes / 4;
            data.resize(begin + 2 * n);
            for (std::size_t i = 0; i < n; ++i) {
                float x;
                std::memcpy(&x, src + 4 * i, 4);
                const std::uint16_t h = f32_to_f16(x);
                if (std::isfinite(x) && (h & 0x7fffu) == 0x7c00u)
                    throw InvalidArgument(where + ": element " + std::to_string(i) + " (" +
                                          number_text(x) + ") is beyond the f16 range");
                std::memcpy(&data[begin + 2 * i], &h, 2);
            }
        } else if (bytes > 0) {
            data.append(src, bytes);
        }
        ojson entry = ojson::object();
        entry["dtype"] = as_f16 ? "F16" : t.dtype;
        entry["shape"] = t.shape;
        entry["data_offsets"] = {begin, data.size()};
        header[t.name] = std::move(entry);
    }
    std::string text;
    try {
        text = header.dump();
    } catch (const ojson::exception& e) { // type_error 316: invalid UTF-8
        throw InvalidArgument(std::string("a tensor name or metadata string is not UTF-8: ") +
                              e.what());
    }
    text.append((8 - text.size() % 8) % 8, ' ');
    return u64_le(text.size()) + text + data;
}

void write_safetensors(const std::string& path, const std::vector<SafeTensorOut>& tensors,
                       const std::map<std::string, std::string>& metadata, bool f16) {
    std::string bytes;
    try {
        bytes = safetensors_bytes(tensors, metadata, f16);
    } catch (const InvalidArgument& e) {
        throw InvalidArgument(path + ": " + e.what());
    }
    write_file_atomic(path, bytes);
}

void require_tensors(const SafeTensorsFile& file, const std::vector<ExpectedTensor>& expected,
                     bool allow_extra) {
    constexpr size_t kListed = 5;
    std::vector<std::string> problems;
    std::size_t count = 0;
    const auto problem = [&](std::string text) {
        if (problems.size() < kListed)
            problems.push_back(std::move(text));
        ++count;
    };
    const auto dtypes_text = [](const std::vector<std::string>& dtypes) {
        std::string s;
        for (size_t i = 0; i < dtypes.size(); ++i)
            s += (i == 0 ? "" : i + 1 == dtypes.size() ? " or " : ", ") + dtypes[i];
        return s;
    };
    std::set<std::string> known;
    for (const ExpectedTensor& e : expected) {
        known.insert(e.name);
        const SafeTensorInfo* t = file.find(e.name);
        if (t == nullptr) {
            problem(e.name + ": missing (the model expects " +
                    (e.dtypes.empty() ? "" : dtypes_text(e.dtypes) + " ") + shape_text(e.shape) +
                    ")");
            continue;
        }
        if (t->shape != e.shape)
            problem(e.name + ": shape " + shape_text(t->shape) +
                    " in the file, the model expects " + shape_text(e.shape));
        if (!e.dtypes.empty() &&
            std::find(e.dtypes.begin(), e.dtypes.end(), t->dtype) == e.dtypes.end())
            problem(e.name + ": dtype " + t->dtype + " in the file, the model expects " +
                    dtypes_text(e.dtypes));
    }
    if (!allow_extra)
        for (const SafeTensorInfo& t : file.tensors())
            if (known.count(t.name) == 0)
                problem(t.name + ": in the file (" + t.dtype + " " + shape_text(t.shape) +
                        ") but not in the model");
    if (count == 0)
        return;
    std::string msg =
        file.source() + ": " + std::to_string(count) + (count == 1 ? " problem" : " problems") +
        " with the tensors the model expects" +
        (count > problems.size() ? " (the first " + std::to_string(problems.size()) + ")"
                                 : std::string()) +
        ":";
    for (const std::string& p : problems)
        msg += "\n  " + p;
    throw InvalidArgument(msg);
}

} // namespace gcray::io
