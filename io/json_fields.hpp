// Internal to io/ (included by .cpp files only): typed access to JSON fields where every failure
// is an InvalidArgument naming the file, the record and the field ("<where>: <problem>").
#pragma once

#include "io/atomic_file.hpp"
#include "runtime/error.hpp"

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include <cmath>
#include <string>

namespace gcray::io::json_fields {

using json = nlohmann::json;

inline json parse_file(const std::string& path) {
    const std::string text = read_file_bytes(path);
    try {
        return json::parse(text);
    } catch (const json::exception& e) { // parse_error, and out_of_range for 1e999
        throw InvalidArgument(path + ": malformed JSON: " + e.what());
    }
}

inline std::string field(const std::string& where, const std::string& key) {
    return where + ", field \"" + key + "\"";
}

inline const json& member(const json& object, const std::string& key, const std::string& where) {
    if (!object.is_object())
        throw InvalidArgument(where + ": expected a JSON object, got " + object.type_name());
    const auto it = object.find(key);
    if (it == object.end())
        throw InvalidArgument(field(where, key) + ": missing");
    return *it;
}

// The member or nullptr when absent (object already checked by the caller).
inline const json* optional_member(const json& object, const std::string& key) {
    const auto it = object.find(key);
    return it == object.end() ? nullptr : &*it;
}

inline double finite_number(const json& v, const std::string& where) {
    if (!v.is_number())
        throw InvalidArgument(where + ": expected a number, got " + std::string(v.type_name()));
    const double x = v.get<double>();
    if (!std::isfinite(x))
        throw InvalidArgument(where + ": not a finite number");
    return x;
}

// `integral_float`: also take 64.0 (some writers of transforms.json print sizes as floats).
inline int positive_int(const json& v, const std::string& where, bool integral_float = false) {
    if (integral_float && v.is_number_float()) {
        const double x = v.get<double>();
        if (std::isfinite(x) && x == std::floor(x) && x > 0 && x <= 1000000)
            return static_cast<int>(x);
    }
    if (!v.is_number_integer())
        throw InvalidArgument(
            where + ": expected an integer, got " +
            (v.is_number() ? std::string("a fractional number") : std::string(v.type_name())));
    const auto x = v.get<long long>();
    if (x <= 0 || x > 1000000)
        throw InvalidArgument(where + ": " + std::to_string(x) + " is not a positive image size");
    return static_cast<int>(x);
}

inline std::string nonempty_string(const json& v, const std::string& where) {
    if (!v.is_string())
        throw InvalidArgument(where + ": expected a string, got " + std::string(v.type_name()));
    std::string s = v.get<std::string>();
    if (s.empty())
        throw InvalidArgument(where + ": empty string");
    return s;
}

// A rows x cols array of arrays of finite numbers.
inline Eigen::MatrixXd matrix(const json& v, int rows, int cols, const std::string& where) {
    const std::string shape = std::to_string(rows) + "x" + std::to_string(cols);
    if (!v.is_array() || v.size() != static_cast<size_t>(rows))
        throw InvalidArgument(where + ": expected a " + shape + " array of numbers (" +
                              std::to_string(rows) + " rows)");
    Eigen::MatrixXd M(rows, cols);
    for (int r = 0; r < rows; ++r) {
        const json& row = v[static_cast<size_t>(r)];
        if (!row.is_array() || row.size() != static_cast<size_t>(cols))
            throw InvalidArgument(where + ": expected a " + shape + " array of numbers (row " +
                                  std::to_string(r) + " has the wrong length or type)");
        for (int c = 0; c < cols; ++c)
            M(r, c) =
                finite_number(row[static_cast<size_t>(c)],
                              where + "[" + std::to_string(r) + "][" + std::to_string(c) + "]");
    }
    return M;
}

inline Eigen::Vector3d vector3(const json& v, const std::string& where) {
    if (!v.is_array() || v.size() != 3)
        throw InvalidArgument(where + ": expected an array of 3 numbers");
    Eigen::Vector3d x;
    for (int i = 0; i < 3; ++i)
        x(i) = finite_number(v[static_cast<size_t>(i)], where + "[" + std::to_string(i) + "]");
    return x;
}

// Writers use ordered_json so the file keeps the field order a person expects.
inline nlohmann::ordered_json to_json(const Eigen::MatrixXd& M) {
    nlohmann::ordered_json rows = nlohmann::ordered_json::array();
    for (Eigen::Index r = 0; r < M.rows(); ++r) {
        nlohmann::ordered_json row = nlohmann::ordered_json::array();
        for (Eigen::Index c = 0; c < M.cols(); ++c)
            row.push_back(M(r, c));
        rows.push_back(std::move(row));
    }
    return rows;
}

} // namespace gcray::io::json_fields
