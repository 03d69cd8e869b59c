// Helpers for the io/ tests: a scratch folder per test, whole-file text reads and writes, random
// cameras, and a check that a call throws gcray::InvalidArgument whose message holds given parts.
#pragma once

#include "io/camera_io.hpp"
#include "model/geometry/rotation.hpp"
#include "runtime/error.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

namespace gcray::io::testing {

// A fresh folder under the system temp dir, removed with its contents at the end of the test.
class ScratchDir {
  public:
    ScratchDir() {
        const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
        path_ = std::filesystem::temp_directory_path() /
                ("gcray-io-" + std::string(info->test_suite_name()) + "-" + info->name() + "-" +
                 std::to_string(std::random_device{}()));
        std::filesystem::create_directories(path_);
    }
    ~ScratchDir() {
        std::error_code ec;
        std::filesystem::remove_all(path_, ec);
    }
    ScratchDir(const ScratchDir&) = delete;
    ScratchDir& operator=(const ScratchDir&) = delete;

    std::string file(const std::string& name) const { return (path_ / name).string(); }
    std::string str() const { return path_.string(); }
    // Names of everything in the folder (to check that no temporary file was left behind).
    std::vector<std::string> entries() const {
        std::vector<std::string> names;
        for (const auto& e : std::filesystem::directory_iterator(path_))
            names.push_back(e.path().filename().string());
        std::sort(names.begin(), names.end());
        return names;
    }

  private:
    std::filesystem::path path_;
};

inline void write_text(const std::string& path, const std::string& text) {
    std::ofstream out(path, std::ios::binary);
    out << text;
}

inline std::string read_text(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
}

// Runs f, expects InvalidArgument, and that its message contains every part.
template <class F>
void expect_invalid(F&& f, const std::vector<std::string>& parts) {
    try {
        f();
        ADD_FAILURE() << "expected gcray::InvalidArgument, nothing was thrown";
    } catch (const InvalidArgument& e) {
        const std::string msg = e.what();
        for (const std::string& part : parts)
            EXPECT_NE(msg.find(part), std::string::npos)
                << "message \"" << msg << "\" lacks \"" << part << "\"";
    }
}

// A random pinhole camera without skew: uniform rotation, centre within 5 of the origin, focal
// lengths 50..800 px (fx != fy), principal point inside the image, size 16..1024.
inline geom::Camera random_camera(std::mt19937_64& rng) {
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    std::uniform_int_distribution<int> size(16, 1024);
    geom::Camera c;
    c.R = geom::random_rotation(rng);
    c.t = Eigen::Vector3d(unit(rng) - 0.5, unit(rng) - 0.5, unit(rng) - 0.5) * 10.0;
    c.width = size(rng);
    c.height = size(rng);
    c.K << 50.0 + 750.0 * unit(rng), 0.0, c.width * unit(rng), 0.0, 50.0 + 750.0 * unit(rng),
        c.height * unit(rng), 0.0, 0.0, 1.0;
    return c;
}

inline std::vector<ViewCamera> random_views(std::mt19937_64& rng, int n) {
    std::vector<ViewCamera> views;
    for (int i = 0; i < n; ++i) {
        char name[32];
        std::snprintf(name, sizeof name, "images/%03d.png", i);
        views.push_back({name, random_camera(rng)});
    }
    return views;
}

// Largest absolute entry difference of R, t and K, and equal sizes and names.
inline void expect_same_views(const std::vector<ViewCamera>& a, const std::vector<ViewCamera>& b,
                              double tol) {
    ASSERT_EQ(a.size(), b.size());
    for (size_t i = 0; i < a.size(); ++i) {
        SCOPED_TRACE("camera " + std::to_string(i));
        EXPECT_EQ(a[i].image, b[i].image);
        EXPECT_EQ(a[i].camera.width, b[i].camera.width);
        EXPECT_EQ(a[i].camera.height, b[i].camera.height);
        EXPECT_LE((a[i].camera.R - b[i].camera.R).cwiseAbs().maxCoeff(), tol);
        EXPECT_LE((a[i].camera.t - b[i].camera.t).cwiseAbs().maxCoeff(),
                  tol * std::max(1.0, a[i].camera.t.norm()));
        EXPECT_LE((a[i].camera.K - b[i].camera.K).cwiseAbs().maxCoeff(),
                  tol * a[i].camera.K.cwiseAbs().maxCoeff());
    }
}

} // namespace gcray::io::testing
