// The network config: TOML (configs/*.toml, through toml++) and JSON (checkpoint metadata,
// through nlohmann) readers sharing one table of fields, so that both formats have the same
// tables, keys, type rules and error messages, and the checks of every size the model supports.
#include "model/net/config.hpp"

#include "runtime/error.hpp"

#include <nlohmann/json.hpp>
#include <toml++/toml.h>

#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <sstream>
#include <type_traits>
#include <utility>

namespace gcray::net {

namespace {

// Every field, as (table, key, member), in the order the tables are documented. Templated on
// constness so that the readers and the writer walk the same list.
template <class Config, class F>
void for_each_field(Config& c, F&& f) {
    f("model", "name", c.name);
    f("model", "image_size", c.image_size);
    f("model", "patch", c.patch);
    f("model", "max_views", c.max_views);
    f("encoder", "width", c.encoder.width);
    f("encoder", "depth", c.encoder.depth);
    f("encoder", "mlp_ratio", c.encoder.mlp_ratio);
    f("encoder", "conv_stem", c.encoder.conv_stem);
    f("triplane", "width", c.triplane.width);
    f("triplane", "query_res", c.triplane.query_res);
    f("triplane", "cross_blocks", c.triplane.cross_blocks);
    f("triplane", "self_blocks", c.triplane.self_blocks);
    f("triplane", "mlp_ratio", c.triplane.mlp_ratio);
    f("triplane", "channels", c.triplane.channels);
    f("triplane", "resolution", c.triplane.resolution);
    f("triplane", "bound", c.triplane.bound);
    f("sdf", "hidden", c.sdf.hidden);
    f("sdf", "layers", c.sdf.layers);
    f("sdf", "beta", c.sdf.beta);
    f("sdf", "reduce", c.sdf.reduce);
    f("denoiser", "width", c.denoiser.width);
    f("denoiser", "depth", c.denoiser.depth);
    f("denoiser", "mlp_ratio", c.denoiser.mlp_ratio);
    f("denoiser", "prediction", c.denoiser.prediction);
    f("denoiser", "sdf_condition", c.denoiser.sdf_condition);
    f("denoiser", "detach_condition", c.denoiser.detach_condition);
    f("diffusion", "steps", c.diffusion.steps);
    f("diffusion", "beta_start", c.diffusion.beta_start);
    f("diffusion", "beta_end", c.diffusion.beta_end);
    f("loss", "lambda_sdf", c.loss.lambda_sdf);
    f("loss", "lambda_eik", c.loss.lambda_eik);
    f("loss", "lambda_surf", c.loss.lambda_surf);
    f("loss", "eik_step", c.loss.eik_step);
}

const char* const kTables[] = {"model",    "encoder",   "triplane", "sdf",
                               "denoiser", "diffusion", "loss"};

bool known_table(const std::string& table) {
    for (const char* t : kTables)
        if (table == t)
            return true;
    return false;
}

std::string table_list() {
    std::string s;
    for (const char* t : kTables)
        s += (s.empty() ? "[" : ", [") + std::string(t) + "]";
    return s;
}

std::string key_list(const std::string& table) {
    static const ModelConfig defaults;
    std::string s;
    for_each_field(defaults, [&](const char* t, const char* k, const auto&) {
        if (table == t)
            s += (s.empty() ? "" : ", ") + std::string(k);
    });
    return s;
}

// The shortest decimal that reads back as the same number (to_chars' guarantee).
template <class T>
std::string shortest_text(T x) {
    char buf[64];
    const auto r = std::to_chars(buf, buf + sizeof buf, x);
    return std::string(buf, r.ptr);
}

std::string float_text(float x) {
    return shortest_text(x);
}

// One value from either format, before it is checked against its field's type.
struct Value {
    enum class Kind { Integer, Float, String, Boolean, Other } kind = Kind::Other;
    std::int64_t integer = 0;
    double number = 0;
    std::string text; // a String's value; for Other, what it is ("an array")
    bool boolean = false;
};

std::string describe(const Value& v) {
    switch (v.kind) {
    case Value::Kind::Integer:
        return "the integer " + std::to_string(v.integer);
    case Value::Kind::Float: {
        std::string t = shortest_text(v.number);
        if (t.find_first_of(".ein") == std::string::npos)
            t += ".0"; // "the float 128.0" where the file says 128.0
        return "the float " + t;
    }
    case Value::Kind::String:
        return "the string \"" + v.text + "\"";
    case Value::Kind::Boolean:
        return std::string("the boolean ") + (v.boolean ? "true" : "false");
    case Value::Kind::Other:
        break;
    }
    return v.text;
}

// Type rules: an int field takes integers only (2.0 is a float: a typo such as 12.8 for 128
// must not be truncated), a float field takes both, strings and booleans only themselves.
void assign(int& field, const Value& v, const std::string& where) {
    if (v.kind != Value::Kind::Integer)
        throw InvalidArgument(where + ": expected an integer, got " + describe(v));
    if (v.integer < std::numeric_limits<int>::min() || v.integer > std::numeric_limits<int>::max())
        throw InvalidArgument(where + " = " + std::to_string(v.integer) + ": out of range");
    field = static_cast<int>(v.integer);
}

void assign(float& field, const Value& v, const std::string& where) {
    double x = 0;
    if (v.kind == Value::Kind::Integer)
        x = static_cast<double>(v.integer);
    else if (v.kind == Value::Kind::Float)
        x = v.number;
    else
        throw InvalidArgument(where + ": expected a number, got " + describe(v));
    if (std::isfinite(x) && std::abs(x) > std::numeric_limits<float>::max())
        throw InvalidArgument(where + ": " + describe(v) + " is beyond the range of a float");
    field = static_cast<float>(x); // nan and inf pass here and fail validate()
}

void assign(std::string& field, const Value& v, const std::string& where) {
    if (v.kind != Value::Kind::String)
        throw InvalidArgument(where + ": expected a string, got " + describe(v));
    field = v.text;
}

void assign(bool& field, const Value& v, const std::string& where) {
    if (v.kind != Value::Kind::Boolean)
        throw InvalidArgument(where + ": expected true or false, got " + describe(v));
    field = v.boolean;
}

// Sets [table] key of c; errors are "[table] key: problem" (the caller adds the source).
void check_table(const std::string& table) {
    if (!known_table(table))
        throw InvalidArgument("unknown table [" + table + "] (the tables are " + table_list() +
                              ")");
}

void set_field(ModelConfig& c, const std::string& table, const std::string& key, const Value& v) {
    bool done = false;
    const std::string where = "[" + table + "] " + key;
    for_each_field(c, [&](const char* t, const char* k, auto& field) {
        if (table == t && key == k) {
            assign(field, v, where);
            done = true;
        }
    });
    if (!done)
        throw InvalidArgument(where + ": unknown key (the keys of [" + table + "] are " +
                              key_list(table) + ")");
}

Value from_toml(const toml::node& n) {
    Value v;
    switch (n.type()) {
    case toml::node_type::integer:
        v.kind = Value::Kind::Integer;
        v.integer = n.as_integer()->get();
        break;
    case toml::node_type::floating_point:
        v.kind = Value::Kind::Float;
        v.number = n.as_floating_point()->get();
        break;
    case toml::node_type::string:
        v.kind = Value::Kind::String;
        v.text = n.as_string()->get();
        break;
    case toml::node_type::boolean:
        v.kind = Value::Kind::Boolean;
        v.boolean = n.as_boolean()->get();
        break;
    case toml::node_type::table:
        v.text = "a table";
        break;
    case toml::node_type::array:
        v.text = "an array";
        break;
    default:
        v.text = "a date or time";
        break;
    }
    return v;
}

using ojson = nlohmann::ordered_json;

Value from_json(const ojson& j) {
    Value v;
    if (j.is_number_unsigned()) {
        const auto u = j.get<std::uint64_t>();
        if (u > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max())) {
            v.text = "the integer " + std::to_string(u) + ", beyond 64 bits";
        } else {
            v.kind = Value::Kind::Integer;
            v.integer = static_cast<std::int64_t>(u);
        }
    } else if (j.is_number_integer()) {
        v.kind = Value::Kind::Integer;
        v.integer = j.get<std::int64_t>();
    } else if (j.is_number_float()) {
        v.kind = Value::Kind::Float;
        v.number = j.get<double>();
    } else if (j.is_string()) {
        v.kind = Value::Kind::String;
        v.text = j.get<std::string>();
    } else if (j.is_boolean()) {
        v.kind = Value::Kind::Boolean;
        v.boolean = j.get<bool>();
    } else {
        v.text = j.is_null()
                     ? std::string("null")
                     : std::string(j.is_object() || j.is_array() ? "an " : "a ") + j.type_name();
    }
    return v;
}

// A float as the double JSON should print: the shortest decimal of the float read as a double
// ("0.1", not 0.10000000149011612), unless reading that back as a float could round differently,
// in which case the float's exact value.
double json_number(float x) {
    const double d = std::strtod(float_text(x).c_str(), nullptr);
    return static_cast<float>(d) == x ? d : static_cast<double>(x);
}

// The checks of validate(): "[table] key = value: problem".
[[noreturn]] void invalid(const char* table, const char* key, const std::string& value,
                          const std::string& problem) {
    throw InvalidArgument("[" + std::string(table) + "] " + key + " = " + value + ": " + problem);
}

void check_int(const char* table, const char* key, int x, int lo, int hi = 1 << 30) {
    if (x < lo || x > hi)
        invalid(table, key, std::to_string(x),
                hi == 1 << 30 ? "must be at least " + std::to_string(lo)
                              : "must be " + std::to_string(lo) + " .. " + std::to_string(hi));
}

// Positive multiples of the 32-wide attention head (so heads = width / 32).
void check_width(const char* table, int width) {
    check_int(table, "width", width, 1);
    if (width % 32 != 0)
        invalid(table, "width", std::to_string(width), "must be a multiple of 32");
}

// x > 0 (or >= 0) and finite; written so that nan fails.
void check_positive(const char* table, const char* key, float x, bool zero_ok = false) {
    const bool ok = std::isfinite(x) && (zero_ok ? x >= 0.f : x > 0.f);
    if (!ok)
        invalid(table, key, float_text(x),
                zero_ok ? "must be a finite number >= 0" : "must be a finite number > 0");
}

void check_choice(const char* table, const char* key, const std::string& x, const char* a,
                  const char* b) {
    if (x != a && x != b)
        invalid(table, key, "\"" + x + "\"",
                "must be \"" + std::string(a) + "\" or \"" + std::string(b) + "\"");
}

std::string read_text_file(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in)
        throw InvalidArgument(path + ": cannot open the config file");
    std::ostringstream s;
    s << in.rdbuf();
    if (in.bad())
        throw InvalidArgument(path + ": read error");
    return s.str();
}

// Runs f (which fills c), then validate(c); errors get "<source>: " in front.
template <class F>
ModelConfig read_with(const std::string& source, F&& f) {
    ModelConfig c;
    try {
        f(c);
        validate(c);
    } catch (const InvalidArgument& e) {
        throw InvalidArgument(source + ": " + e.what());
    }
    return c;
}

// The leaves of a JSON object as (dotted key, JSON text of the value), in the object's order.
void flatten(const ojson& j, const std::string& prefix,
             std::vector<std::pair<std::string, std::string>>& out) {
    if (!j.is_object()) {
        out.emplace_back(prefix, j.dump());
        return;
    }
    for (const auto& [key, value] : j.items())
        flatten(value, prefix.empty() ? key : prefix + "." + key, out);
}

std::vector<std::pair<std::string, std::string>> json_leaves(const ModelConfig& c) {
    std::vector<std::pair<std::string, std::string>> out;
    flatten(ojson::parse(config_to_json(c)), "", out);
    return out;
}

} // namespace

void validate(const ModelConfig& c) {
    if (c.name.empty())
        invalid("model", "name", "\"\"", "must not be empty");
    check_int("model", "patch", c.patch, 1);
    check_int("model", "image_size", c.image_size, c.patch);
    if (c.image_size % c.patch != 0)
        invalid("model", "image_size", std::to_string(c.image_size),
                "must be a multiple of patch (" + std::to_string(c.patch) + ")");
    check_int("model", "max_views", c.max_views, 1, 8);

    // A multiple of 32 is also the multiple of 4 that the 2-D sin-cos positions need.
    check_width("encoder", c.encoder.width);
    check_int("encoder", "depth", c.encoder.depth, 1);
    check_int("encoder", "mlp_ratio", c.encoder.mlp_ratio, 1);
    check_int("encoder", "conv_stem", c.encoder.conv_stem, 0);

    check_width("triplane", c.triplane.width);
    check_int("triplane", "query_res", c.triplane.query_res, 2);
    if (c.triplane.resolution < c.triplane.query_res)
        invalid("triplane", "resolution", std::to_string(c.triplane.resolution),
                "must be >= query_res (" + std::to_string(c.triplane.query_res) + ")");
    check_int("triplane", "cross_blocks", c.triplane.cross_blocks, 1);
    check_int("triplane", "self_blocks", c.triplane.self_blocks, 0);
    check_int("triplane", "mlp_ratio", c.triplane.mlp_ratio, 1);
    check_int("triplane", "channels", c.triplane.channels, 1);
    check_positive("triplane", "bound", c.triplane.bound);

    // The fused SDF kernel (kernels/sdf.cl) keeps a point's hidden activations in registers.
    check_int("sdf", "hidden", c.sdf.hidden, 1, 256);
    check_int("sdf", "layers", c.sdf.layers, 1, 4);
    check_positive("sdf", "beta", c.sdf.beta);
    check_choice("sdf", "reduce", c.sdf.reduce, "sum", "concat");

    check_width("denoiser", c.denoiser.width);
    check_int("denoiser", "depth", c.denoiser.depth, 1);
    check_int("denoiser", "mlp_ratio", c.denoiser.mlp_ratio, 1);
    check_choice("denoiser", "prediction", c.denoiser.prediction, "x0", "eps");

    check_int("diffusion", "steps", c.diffusion.steps, 2);
    const float b0 = c.diffusion.beta_start, b1 = c.diffusion.beta_end;
    if (!(b0 > 0.f && b0 < 1.f))
        invalid("diffusion", "beta_start", float_text(b0), "must be in (0, 1)");
    if (!(b1 > b0 && b1 < 1.f))
        invalid("diffusion", "beta_end", float_text(b1),
                "must be greater than beta_start (" + float_text(b0) + ") and less than 1");

    check_positive("loss", "lambda_sdf", c.loss.lambda_sdf, true);
    check_positive("loss", "lambda_eik", c.loss.lambda_eik, true);
    check_positive("loss", "lambda_surf", c.loss.lambda_surf, true);
    check_positive("loss", "eik_step", c.loss.eik_step);
}

ModelConfig parse_config_toml(const std::string& text, const std::string& source_name) {
    toml::table doc;
    try {
        doc = toml::parse(text, source_name);
    } catch (const toml::parse_error& e) {
        const auto& at = e.source().begin;
        throw InvalidArgument(source_name + ":" + std::to_string(at.line) + ":" +
                              std::to_string(at.column) +
                              ": invalid TOML: " + std::string(e.description()));
    }
    return read_with(source_name, [&](ModelConfig& c) {
        for (const auto& [table_key, table_node] : doc) {
            const std::string table(table_key.str());
            const toml::table* t = table_node.as_table();
            if (t == nullptr)
                throw InvalidArgument("key \"" + table +
                                      "\" outside the tables (every key belongs to one of " +
                                      table_list() + ")");
            check_table(table);
            for (const auto& [key, node] : *t)
                set_field(c, table, std::string(key.str()), from_toml(node));
        }
    });
}

ModelConfig load_config_toml(const std::string& path) {
    return parse_config_toml(read_text_file(path), path);
}

std::string config_to_json(const ModelConfig& c) {
    ojson j = ojson::object();
    for_each_field(c, [&](const char* table, const char* key, const auto& field) {
        using T = std::decay_t<decltype(field)>;
        if constexpr (std::is_same_v<T, float>)
            j[table][key] = json_number(field);
        else
            j[table][key] = field;
    });
    return j.dump();
}

ModelConfig config_from_json(const std::string& json, const std::string& source_name) {
    ojson j;
    try {
        j = ojson::parse(json);
    } catch (const ojson::exception& e) {
        throw InvalidArgument(source_name + ": the config is not JSON: " + e.what());
    }
    return read_with(source_name, [&](ModelConfig& c) {
        if (!j.is_object())
            throw InvalidArgument(std::string("the config is a JSON ") + j.type_name() +
                                  ", not an object");
        for (const auto& [table, members] : j.items()) {
            if (!members.is_object())
                throw InvalidArgument("key \"" + table + "\" is a JSON " + members.type_name() +
                                      ", not a table (one of " + table_list() + ")");
            check_table(table);
            for (const auto& [key, value] : members.items())
                set_field(c, table, key, from_json(value));
        }
    });
}

std::vector<std::string> config_differences(const ModelConfig& a, const ModelConfig& b) {
    // Compared as JSON text, the form a checkpoint keeps: a float differs exactly when the
    // numbers written for it do.
    const auto la = json_leaves(a), lb = json_leaves(b);
    const auto value_in = [](const auto& leaves, const std::string& key) -> const std::string* {
        for (const auto& [k, v] : leaves)
            if (k == key)
                return &v;
        return nullptr;
    };
    std::vector<std::string> keys;
    for (const auto& [key, value] : la) {
        const std::string* other = value_in(lb, key);
        if (other == nullptr || *other != value)
            keys.push_back(key);
    }
    for (const auto& leaf : lb)
        if (value_in(la, leaf.first) == nullptr)
            keys.push_back(leaf.first);
    return keys;
}

std::string config_value(const ModelConfig& c, const std::string& key) {
    for (const auto& [k, v] : json_leaves(c))
        if (k == key)
            return v;
    throw InvalidArgument("config: no key \"" + key + "\"");
}

} // namespace gcray::net
