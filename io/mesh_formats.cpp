// The OFF parser and the PLY/STL structure checks of mesh_formats.hpp.
#include "io/mesh_formats.hpp"

#include "runtime/error.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cstdint>
#include <fstream>
#include <sstream>
#include <string>
#include <string_view>
#include <system_error>

namespace gcray::io::detail {

namespace fs = std::filesystem;

namespace {

[[noreturn]] void fail(const fs::path& path, const std::string& what) {
    throw InvalidArgument("mesh file '" + path.string() + "': " + what);
}

std::string read_all(const fs::path& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in)
        fail(path, "cannot open it for reading");
    std::stringstream buffer;
    buffer << in.rdbuf();
    if (in.bad())
        fail(path, "read error");
    return buffer.str();
}

bool is_space(char c) {
    return std::isspace(static_cast<unsigned char>(c)) != 0;
}

// Whitespace-separated tokens of one line.
std::vector<std::string_view> split(std::string_view line) {
    std::vector<std::string_view> out;
    std::size_t i = 0;
    while (i < line.size()) {
        while (i < line.size() && is_space(line[i]))
            ++i;
        std::size_t j = i;
        while (j < line.size() && !is_space(line[j]))
            ++j;
        if (j > i)
            out.push_back(line.substr(i, j - i));
        i = j;
    }
    return out;
}

// Locale-independent number parsing of a whole token.
template <typename T>
bool parse_number(std::string_view token, T& value) {
    const char* begin = token.data();
    if (!token.empty() && token[0] == '+')
        ++begin; // from_chars takes no '+'
    const auto [ptr, ec] = std::from_chars(begin, token.data() + token.size(), value);
    return ec == std::errc() && ptr == token.data() + token.size() && begin != ptr;
}

// Lines of a text with comments (# to the end of the line) removed and blank lines skipped.
class Lines {
  public:
    explicit Lines(const std::string& text) : text_(text) {}

    bool next(std::string_view& line) {
        while (pos_ < text_.size()) {
            const std::size_t end = std::min(text_.find('\n', pos_), text_.size());
            std::string_view l(text_.data() + pos_, end - pos_);
            pos_ = end + 1;
            ++number_;
            l = l.substr(0, std::min(l.find('#'), l.size()));
            const std::size_t first = l.find_first_not_of(" \t\r\f\v");
            if (first == std::string_view::npos)
                continue;
            line = l.substr(first);
            return true;
        }
        return false;
    }
    std::string where() const { return " (line " + std::to_string(number_) + ")"; }

  private:
    const std::string& text_;
    std::size_t pos_ = 0;
    int number_ = 0;
};

} // namespace

PolygonMesh read_off(const fs::path& path) {
    const std::string text = read_all(path);
    Lines lines(text);
    std::string_view line;
    if (!lines.next(line))
        fail(path, "the file is empty");
    std::vector<std::string_view> tokens = split(line);
    const std::string_view keyword = tokens.front();
    const std::size_t off = keyword.rfind("OFF");
    if (off == std::string_view::npos || off + 3 != keyword.size())
        fail(path, "not an OFF file: expected an 'OFF' header, got '" + std::string(keyword) + "'");
    const std::string_view prefix = keyword.substr(0, off);
    if (prefix.find_first_of("4n") != std::string_view::npos)
        fail(path, "homogeneous (4OFF) and n-dimensional (nOFF) files are not supported");
    if (prefix.find_first_not_of("STCN") != std::string_view::npos)
        fail(path, "unknown OFF variant '" + std::string(keyword) + "'");
    tokens.erase(tokens.begin());
    if (!tokens.empty() && tokens.front() == "BINARY")
        fail(path, "binary OFF is not supported");
    if (tokens.empty()) { // the counts are on the next line
        if (!lines.next(line))
            fail(path, "the file ends before the vertex and face counts");
        tokens = split(line);
    }
    long long nv = -1, nf = -1;
    if (tokens.size() < 2 || tokens.size() > 3 || !parse_number(tokens[0], nv) ||
        !parse_number(tokens[1], nf) || nv < 0 || nf < 0)
        fail(path, "expected 'vertices faces [edges]' counts" + lines.where());
    // Every vertex and face line takes at least 6 bytes ("0 0 0\n", "3 0 1 2\n"): larger counts
    // are a corrupt header, not a reason to allocate gigabytes.
    if (nv + nf > static_cast<long long>(text.size() / 6 + 1))
        fail(path, "the counts (" + std::to_string(nv) + " vertices, " + std::to_string(nf) +
                       " faces) do not fit in a file of " + std::to_string(text.size()) + " bytes");

    PolygonMesh mesh;
    mesh.vertices.resize(static_cast<std::size_t>(nv));
    for (long long i = 0; i < nv; ++i) {
        if (!lines.next(line))
            fail(path, "the file ends after " + std::to_string(i) + " of " + std::to_string(nv) +
                           " vertices");
        tokens = split(line);
        Eigen::Vector3d& x = mesh.vertices[static_cast<std::size_t>(i)];
        if (tokens.size() < 3 || !parse_number(tokens[0], x[0]) || !parse_number(tokens[1], x[1]) ||
            !parse_number(tokens[2], x[2]))
            fail(path, "vertex " + std::to_string(i) + " is not three numbers" + lines.where());
    }
    mesh.offsets.reserve(static_cast<std::size_t>(nf) + 1);
    for (long long f = 0; f < nf; ++f) {
        const std::string face = "face " + std::to_string(f);
        if (!lines.next(line))
            fail(path, "the file ends after " + std::to_string(f) + " of " + std::to_string(nf) +
                           " faces");
        tokens = split(line);
        long long n = 0;
        if (tokens.empty() || !parse_number(tokens[0], n))
            fail(path, face + " does not start with its vertex count" + lines.where());
        if (n < 3)
            fail(path, face + " has " + std::to_string(n) + " vertices; at least 3 are needed" +
                           lines.where());
        if (static_cast<long long>(tokens.size()) < n + 1)
            fail(path,
                 face + " lists fewer than its " + std::to_string(n) + " vertices" + lines.where());
        for (long long k = 1; k <= n; ++k) {
            long long id = -1;
            if (!parse_number(tokens[static_cast<std::size_t>(k)], id))
                fail(path, face + " has a vertex index that is not an integer" + lines.where());
            if (id < 0 || id >= nv)
                fail(path, face + " refers to vertex " + std::to_string(id) + " but there are " +
                               std::to_string(nv) + " vertices" + lines.where());
            mesh.indices.push_back(id);
        }
        mesh.offsets.push_back(mesh.indices.size());
    }
    return mesh;
}

// --- PLY ---------------------------------------------------------------------------------------

namespace {

struct PlyProperty {
    bool list = false;
    int count_size = 0; // bytes of a list's length
    bool count_signed = false;
    int size = 0; // bytes of the scalar, or of each list item
    std::string name;
};

struct PlyElement {
    std::string name;
    long long count = 0;
    std::vector<PlyProperty> properties;
};

// Size in bytes of a PLY scalar type and whether it is signed; 0 for an unknown type.
int ply_type_size(std::string_view type, bool* is_signed = nullptr) {
    struct Type {
        std::string_view name;
        int size;
        bool is_signed;
    };
    static constexpr std::array<Type, 16> types{{{"char", 1, true},
                                                 {"int8", 1, true},
                                                 {"uchar", 1, false},
                                                 {"uint8", 1, false},
                                                 {"short", 2, true},
                                                 {"int16", 2, true},
                                                 {"ushort", 2, false},
                                                 {"uint16", 2, false},
                                                 {"int", 4, true},
                                                 {"int32", 4, true},
                                                 {"uint", 4, false},
                                                 {"uint32", 4, false},
                                                 {"float", 4, true},
                                                 {"float32", 4, true},
                                                 {"double", 8, true},
                                                 {"float64", 8, true}}};
    for (const Type& t : types)
        if (t.name == type) {
            if (is_signed)
                *is_signed = t.is_signed;
            return t.size;
        }
    return 0;
}

} // namespace

void check_ply_structure(const fs::path& path) {
    const std::string text = read_all(path);
    std::size_t pos = 0;
    const auto next_line = [&](std::string_view& line) {
        if (pos >= text.size())
            return false;
        const std::size_t end = std::min(text.find('\n', pos), text.size());
        line = std::string_view(text.data() + pos, end - pos);
        if (!line.empty() && line.back() == '\r')
            line.remove_suffix(1);
        pos = end + 1;
        return true;
    };
    std::string_view line;
    if (!next_line(line) || line != "ply")
        fail(path, "not a PLY file (it must start with a 'ply' line)");
    enum class Format { ascii, little, big } format = Format::ascii;
    bool have_format = false, ended = false;
    std::vector<PlyElement> elements;
    while (next_line(line)) {
        const std::vector<std::string_view> t = split(line);
        if (t.empty() || t[0] == "comment" || t[0] == "obj_info")
            continue;
        if (t[0] == "end_header") {
            ended = true;
            break;
        }
        if (t[0] == "format" && t.size() == 3) {
            have_format = true;
            if (t[1] == "ascii")
                format = Format::ascii;
            else if (t[1] == "binary_little_endian")
                format = Format::little;
            else if (t[1] == "binary_big_endian")
                format = Format::big;
            else
                fail(path, "unknown PLY format '" + std::string(t[1]) + "'");
        } else if (t[0] == "element" && t.size() == 3) {
            PlyElement e;
            e.name = std::string(t[1]);
            if (!parse_number(t[2], e.count) || e.count < 0)
                fail(path, "bad count in PLY header line '" + std::string(line) + "'");
            elements.push_back(std::move(e));
        } else if (t[0] == "property" && !elements.empty()) {
            PlyProperty p;
            if (t.size() == 5 && t[1] == "list") {
                p.list = true;
                p.count_size = ply_type_size(t[2], &p.count_signed);
                p.size = ply_type_size(t[3]);
                p.name = std::string(t[4]);
            } else if (t.size() == 3) {
                p.size = ply_type_size(t[1]);
                p.name = std::string(t[2]);
                p.count_size = 1; // unused; keeps the check below uniform
            }
            if (p.size == 0 || p.count_size == 0)
                fail(path, "unknown type in PLY header line '" + std::string(line) + "'");
            elements.back().properties.push_back(p);
        } else {
            fail(path, "unexpected PLY header line '" + std::string(line) + "'");
        }
    }
    if (!ended)
        fail(path, "the PLY header has no 'end_header' line");
    if (!have_format)
        fail(path, "the PLY header has no 'format' line");
    const auto vertex = std::find_if(elements.begin(), elements.end(),
                                     [](const PlyElement& e) { return e.name == "vertex"; });
    const auto has = [&](const char* name) {
        return vertex != elements.end() &&
               std::any_of(vertex->properties.begin(), vertex->properties.end(),
                           [&](const PlyProperty& p) { return !p.list && p.name == name; });
    };
    if (!has("x") || !has("y") || !has("z"))
        fail(path, "the PLY header declares no 'vertex' element with x, y and z");

    const std::string truncated = "the file ends before all the data its PLY header declares";
    if (format == Format::ascii) {
        const auto next_token = [&](std::string_view& token) {
            while (pos < text.size() && is_space(text[pos]))
                ++pos;
            const std::size_t begin = pos;
            while (pos < text.size() && !is_space(text[pos]))
                ++pos;
            token = std::string_view(text.data() + begin, pos - begin);
            return pos > begin;
        };
        std::string_view token;
        for (const PlyElement& e : elements) {
            if (!e.properties.empty() && e.count > static_cast<long long>(text.size() - pos))
                fail(path, truncated + " (element '" + e.name + "')");
            for (long long r = 0; r < e.count; ++r)
                for (const PlyProperty& p : e.properties) {
                    if (!next_token(token))
                        fail(path, truncated + " (element '" + e.name + "', row " +
                                       std::to_string(r) + ")");
                    if (!p.list)
                        continue;
                    long long n = -1;
                    if (!parse_number(token, n) || n < 0 || n > 1000000)
                        fail(path, "bad list length '" + std::string(token) + "' in element '" +
                                       e.name + "', row " + std::to_string(r));
                    for (long long k = 0; k < n; ++k)
                        if (!next_token(token))
                            fail(path, truncated + " (element '" + e.name + "', row " +
                                           std::to_string(r) + ")");
                }
        }
        return;
    }
    const auto read_count = [&](const PlyProperty& p) {
        std::uint64_t v = 0;
        for (int b = 0; b < p.count_size; ++b) {
            const int shift = 8 * (format == Format::little ? b : p.count_size - 1 - b);
            v |= static_cast<std::uint64_t>(static_cast<unsigned char>(text[pos + b])) << shift;
        }
        if (p.count_signed && (v >> (8 * p.count_size - 1)) != 0)
            return -1LL; // negative
        return static_cast<long long>(v);
    };
    for (const PlyElement& e : elements) {
        const bool fixed = std::none_of(e.properties.begin(), e.properties.end(),
                                        [](const PlyProperty& p) { return p.list; });
        if (fixed) {
            long long row = 0;
            for (const PlyProperty& p : e.properties)
                row += p.size;
            if (row > 0 && e.count > static_cast<long long>(text.size() - pos) / row)
                fail(path, truncated + " (element '" + e.name + "')");
            pos += static_cast<std::size_t>(row * e.count);
            continue;
        }
        if (e.count > static_cast<long long>(text.size() - pos))
            fail(path, truncated + " (element '" + e.name + "')");
        for (long long r = 0; r < e.count; ++r)
            for (const PlyProperty& p : e.properties) {
                if (!p.list) {
                    if (text.size() - pos < static_cast<std::size_t>(p.size))
                        fail(path, truncated + " (element '" + e.name + "', row " +
                                       std::to_string(r) + ")");
                    pos += static_cast<std::size_t>(p.size);
                    continue;
                }
                if (text.size() - pos < static_cast<std::size_t>(p.count_size))
                    fail(path,
                         truncated + " (element '" + e.name + "', row " + std::to_string(r) + ")");
                const long long n = read_count(p);
                pos += static_cast<std::size_t>(p.count_size);
                if (n < 0 || n > static_cast<long long>(text.size() - pos) / p.size)
                    fail(path, (n < 0 ? "negative list length" : truncated) + " (element '" +
                                   e.name + "', row " + std::to_string(r) + ")");
                pos += static_cast<std::size_t>(n * p.size);
            }
    }
}

// --- STL -------------------------------------------------------------------------------------

void check_stl_size(const fs::path& path) {
    std::error_code ec;
    const std::uintmax_t size = fs::file_size(path, ec);
    if (ec)
        fail(path, "cannot get its size: " + ec.message());
    std::ifstream in(path, std::ios::binary);
    std::array<char, 512> head{};
    in.read(head.data(), static_cast<std::streamsize>(head.size()));
    const std::size_t got = static_cast<std::size_t>(in.gcount());
    // Binary when it does not look like text starting with "solid" (exporters put "solid" in
    // binary headers too, but then binary bytes follow).
    const bool text = got >= 5 && std::string_view(head.data(), 5) == "solid" &&
                      std::all_of(head.begin(), head.begin() + static_cast<long>(got), [](char c) {
                          return is_space(c) || std::isprint(static_cast<unsigned char>(c));
                      });
    if (text)
        return;
    if (size < 84)
        fail(path, "too short for a binary STL (" + std::to_string(size) +
                       " bytes; the header alone takes 84)");
    std::uint32_t count = 0;
    for (int b = 0; b < 4; ++b)
        count |= static_cast<std::uint32_t>(static_cast<unsigned char>(head[80 + b])) << (8 * b);
    const std::uintmax_t expected = 84 + 50 * static_cast<std::uintmax_t>(count);
    if (size != expected)
        fail(path, "binary STL of " + std::to_string(size) + " bytes, but its header announces " +
                       std::to_string(count) + " triangles (" + std::to_string(expected) +
                       " bytes)");
}

} // namespace gcray::io::detail
