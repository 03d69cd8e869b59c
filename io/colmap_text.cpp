// COLMAP text model read/write (see colmap_text.hpp). Numbers go through std::to_chars /
// std::from_chars: locale-independent and exact.
#include "io/colmap_text.hpp"

#include "io/atomic_file.hpp"
#include "runtime/error.hpp"

#include <Eigen/Geometry>

#include <cctype>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>
#include <sstream>
#include <string_view>

namespace gcray::io {

namespace {

namespace fs = std::filesystem;

std::string join(const std::string& folder, const char* name) {
    return (fs::path(folder) / name).string();
}

// --- writing -----------------------------------------------------------------------------------

void append(std::string& out, double v) {
    char buf[32];
    const auto res = std::to_chars(buf, buf + sizeof buf, v);
    out.append(buf, res.ptr);
}

void append_fields(std::string& out, std::initializer_list<double> values) {
    for (const double v : values) {
        out += ' ';
        append(out, v);
    }
}

// Unit Hamilton quaternion of R with w >= 0 (q and -q are the same rotation; COLMAP's own
// writer does not fix the sign, we do so files are reproducible).
Eigen::Quaterniond quaternion_of(const Eigen::Matrix3d& R) {
    Eigen::Quaterniond q(R);
    q.normalize();
    if (q.w() < 0.0)
        q.coeffs() = -q.coeffs();
    return q;
}

// --- reading -----------------------------------------------------------------------------------

// One line of a file: its number (1-based), whether it is a '#' comment, and its
// whitespace-separated fields (none for comments and blank lines).
struct Line {
    int number = 0;
    bool comment = false;
    std::vector<std::string_view> fields;
};

std::vector<std::string_view> split(std::string_view line) {
    std::vector<std::string_view> fields;
    size_t i = 0;
    while (i < line.size()) {
        while (i < line.size() && std::isspace(static_cast<unsigned char>(line[i])))
            ++i;
        const size_t start = i;
        while (i < line.size() && !std::isspace(static_cast<unsigned char>(line[i])))
            ++i;
        if (i > start)
            fields.push_back(line.substr(start, i - start));
    }
    return fields;
}

// Every line is kept, blank ones included: images.txt pairs each image line with the next line,
// its POINTS2D, which is blank when the image has no keypoints.
std::vector<Line> read_lines(const std::string& text) {
    std::vector<Line> lines;
    int number = 0;
    size_t pos = 0;
    while (pos < text.size()) {
        size_t end = text.find('\n', pos);
        if (end == std::string::npos)
            end = text.size();
        std::string_view line(text.data() + pos, end - pos);
        if (!line.empty() && line.back() == '\r')
            line.remove_suffix(1);
        Line parsed;
        parsed.number = ++number;
        parsed.fields = split(line);
        parsed.comment = !parsed.fields.empty() && parsed.fields[0].front() == '#';
        if (parsed.comment)
            parsed.fields.clear();
        lines.push_back(std::move(parsed));
        pos = end + 1;
    }
    return lines;
}

class Reader {
  public:
    Reader(std::string path, const Line& line) : path_(std::move(path)), line_(line) {}

    std::string where() const { return path_ + ":" + std::to_string(line_.number); }

    [[noreturn]] void fail(const std::string& problem) const {
        throw InvalidArgument(where() + ": " + problem);
    }

    void need(size_t count, const char* layout) const {
        if (line_.fields.size() < count)
            fail("too few fields (" + std::to_string(line_.fields.size()) + ", need " +
                 std::to_string(count) + ": " + layout + ")");
    }

    double number(size_t i, const char* name) const {
        const std::string_view s = line_.fields.at(i);
        double v = 0.0;
        const auto res = std::from_chars(s.data(), s.data() + s.size(), v);
        if (res.ec != std::errc() || res.ptr != s.data() + s.size())
            fail(std::string(name) + " \"" + std::string(s) + "\" is not a number");
        if (!std::isfinite(v))
            fail(std::string(name) + " is not finite");
        return v;
    }

    long long integer(size_t i, const char* name) const {
        const std::string_view s = line_.fields.at(i);
        long long v = 0;
        const auto res = std::from_chars(s.data(), s.data() + s.size(), v);
        if (res.ec != std::errc() || res.ptr != s.data() + s.size())
            fail(std::string(name) + " \"" + std::string(s) + "\" is not an integer");
        return v;
    }

    int positive(size_t i, const char* name) const {
        const long long v = integer(i, name);
        if (v <= 0 || v > 2147483647LL)
            fail(std::string(name) + " " + std::to_string(v) + " is not a positive integer");
        return static_cast<int>(v);
    }

    std::string text(size_t i) const { return std::string(line_.fields.at(i)); }
    size_t size() const { return line_.fields.size(); }

  private:
    std::string path_;
    const Line& line_;
};

bool is_data(const Line& line) {
    return !line.comment && !line.fields.empty();
}

struct Intrinsics {
    Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
    int width = 0, height = 0;
};

// The pinhole part of one cameras.txt model; distortion parameters are checked for being zero.
std::map<int, Intrinsics> read_cameras(const std::string& path,
                                       std::vector<std::string>& warnings) {
    const std::string text = read_file_bytes(path);
    std::map<int, Intrinsics> cameras;
    for (const Line& line : read_lines(text)) {
        if (!is_data(line))
            continue;
        const Reader r(path, line);
        r.need(4, "CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]");
        const int id = r.positive(0, "CAMERA_ID");
        const std::string model = r.text(1);
        Intrinsics in;
        in.width = r.positive(2, "WIDTH");
        in.height = r.positive(3, "HEIGHT");

        // Parameter layout per model (COLMAP models.h): focal(s), principal point, distortion.
        size_t count = 0;
        bool two_focals = false;
        std::vector<const char*> distortion;
        if (model == "SIMPLE_PINHOLE") {
            count = 3;
        } else if (model == "PINHOLE") {
            count = 4, two_focals = true;
        } else if (model == "SIMPLE_RADIAL") {
            count = 4, distortion = {"k"};
        } else if (model == "RADIAL") {
            count = 5, distortion = {"k1", "k2"};
        } else if (model == "OPENCV") {
            count = 8, two_focals = true, distortion = {"k1", "k2", "p1", "p2"};
        } else {
            r.fail("unsupported camera model \"" + model +
                   "\" (supported: SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV)");
        }
        const std::string layout = model + " needs " + std::to_string(count) + " parameters";
        r.need(4 + count, layout.c_str());
        if (r.size() > 4 + count)
            r.fail("too many fields for " + layout);
        const double fx = r.number(4, "focal length");
        const double fy = two_focals ? r.number(5, "focal length fy") : fx;
        const size_t pp = two_focals ? 6 : 5;
        const double cx = r.number(pp, "cx"), cy = r.number(pp + 1, "cy");
        std::string dropped;
        for (size_t k = 0; k < distortion.size(); ++k) {
            const double d = r.number(pp + 2 + k, distortion[k]);
            if (d != 0.0) {
                std::ostringstream s;
                s.imbue(std::locale::classic());
                s << ' ' << distortion[k] << '=' << d;
                dropped += s.str();
            }
        }
        if (!dropped.empty())
            warnings.push_back(r.where() + ": camera " + std::to_string(id) + " (" + model +
                               ") distortion ignored, pinhole part kept:" + dropped);
        in.K << fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0;
        if (!cameras.emplace(id, in).second)
            r.fail("duplicate CAMERA_ID " + std::to_string(id));
    }
    return cameras;
}

void read_images(const std::string& path, const std::map<int, Intrinsics>& intrinsics,
                 const ColmapReadOptions& options, ColmapModel& model) {
    const std::string text = read_file_bytes(path);
    const std::vector<Line> lines = read_lines(text);
    std::set<int> seen;
    for (size_t i = 0; i < lines.size(); ++i) {
        if (!is_data(lines[i]))
            continue;
        const Reader r(path, lines[i]);
        r.need(10, "IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME");
        if (r.size() > 10)
            r.fail("too many fields (image names with spaces are not supported)");
        const int image_id = r.positive(0, "IMAGE_ID");
        if (!seen.insert(image_id).second)
            r.fail("duplicate IMAGE_ID " + std::to_string(image_id));
        const Eigen::Vector4d q(r.number(1, "QW"), r.number(2, "QX"), r.number(3, "QY"),
                                r.number(4, "QZ"));
        // Files written with 6 digits (COLMAP's docs) have |q| off by ~1e-6; a grossly
        // non-unit q is a broken file, not rounding.
        if (std::abs(q.norm() - 1.0) > 1e-3)
            r.fail("quaternion is not unit length (|q| = " + std::to_string(q.norm()) + ")");
        const int camera_id = r.positive(8, "CAMERA_ID");
        const auto cam = intrinsics.find(camera_id);
        if (cam == intrinsics.end())
            r.fail("CAMERA_ID " + std::to_string(camera_id) + " is not in cameras.txt");

        ViewCamera view;
        view.image = r.text(9);
        view.camera.R = Eigen::Quaterniond(q(0), q(1), q(2), q(3)).normalized().toRotationMatrix();
        view.camera.t = Eigen::Vector3d(r.number(5, "TX"), r.number(6, "TY"), r.number(7, "TZ"));
        view.camera.K = cam->second.K;
        view.camera.width = cam->second.width;
        view.camera.height = cam->second.height;
        bool valid = true;
        try {
            check_camera(view.camera, r.where() + ": image " + std::to_string(image_id));
        } catch (const InvalidArgument& e) {
            if (!options.drop_invalid_cameras)
                throw;
            model.cameras.warnings.push_back(std::string(e.what()) + "; image left out");
            valid = false;
        }

        // The POINTS2D line that belongs to this image (COLMAP writes it, blank when empty).
        // Its fields come in (X, Y, POINT3D_ID) triples; an image line (10 fields) in its place
        // means the file left the POINTS2D lines out.
        if (i + 1 < lines.size()) {
            const Line& points = lines[++i];
            if (points.fields.size() % 3 != 0)
                Reader(path, points)
                    .fail("expected the POINTS2D line (X Y POINT3D_ID triples) of image " +
                          std::to_string(image_id));
        }
        if (!valid)
            continue;
        model.cameras.views.push_back(std::move(view));
        model.image_ids.push_back(image_id);
    }
}

std::vector<ColmapPoint> read_points(const std::string& path) {
    const std::string text = read_file_bytes(path);
    std::vector<ColmapPoint> points;
    std::set<long long> seen;
    for (const Line& line : read_lines(text)) {
        if (!is_data(line))
            continue;
        const Reader r(path, line);
        r.need(8, "POINT3D_ID X Y Z R G B ERROR TRACK[]");
        if ((r.size() - 8) % 2 != 0)
            r.fail("TRACK has an odd number of fields (needs IMAGE_ID POINT2D_IDX pairs)");
        const long long id = r.integer(0, "POINT3D_ID");
        if (!seen.insert(id).second)
            r.fail("duplicate POINT3D_ID " + std::to_string(id));
        ColmapPoint p;
        p.xyz = Eigen::Vector3d(r.number(1, "X"), r.number(2, "Y"), r.number(3, "Z"));
        for (size_t c = 0; c < 3; ++c) {
            const long long v = r.integer(4 + c, "colour");
            if (v < 0 || v > 255)
                r.fail("colour " + std::to_string(v) + " is outside 0..255");
            p.rgb[c] = static_cast<std::uint8_t>(v);
        }
        p.error = r.number(7, "ERROR");
        points.push_back(p);
    }
    return points;
}

} // namespace

ColmapModel read_colmap_text(const std::string& folder, const ColmapReadOptions& options) {
    ColmapModel model;
    const auto intrinsics = read_cameras(join(folder, "cameras.txt"), model.cameras.warnings);
    read_images(join(folder, "images.txt"), intrinsics, options, model);
    model.points = read_points(join(folder, "points3D.txt"));
    return model;
}

void write_colmap_text(const std::string& folder, const std::vector<ViewCamera>& views,
                       const std::vector<ColmapPoint>& points) {
    const std::string cameras_path = join(folder, "cameras.txt");
    const std::string images_path = join(folder, "images.txt");
    const std::string points_path = join(folder, "points3D.txt");

    std::string cameras = "# Camera list with one line of data per camera:\n"
                          "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
                          "# Number of cameras: " +
                          std::to_string(views.size()) + "\n";
    std::string images = "# Image list with two lines of data per image:\n"
                         "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
                         "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
                         "# Number of images: " +
                         std::to_string(views.size()) + ", mean observations per image: 0\n";
    for (size_t i = 0; i < views.size(); ++i) {
        const geom::Camera& cam = views[i].camera;
        const std::string where = images_path + ": camera " + std::to_string(i);
        check_camera(cam, where);
        if (cam.K(0, 1) != 0.0)
            throw InvalidArgument(where + ": K has skew, which COLMAP's PINHOLE cannot hold");
        const std::string& name = views[i].image;
        if (name.empty() || split(name).size() != 1 || split(name)[0].size() != name.size())
            throw InvalidArgument(where + ": image name \"" + name +
                                  "\" is empty or contains whitespace");
        const std::string id = std::to_string(i + 1);

        cameras += id + " PINHOLE " + std::to_string(cam.width) + " " + std::to_string(cam.height);
        append_fields(cameras, {cam.K(0, 0), cam.K(1, 1), cam.K(0, 2), cam.K(1, 2)});
        cameras += '\n';

        const Eigen::Quaterniond q = quaternion_of(cam.R);
        images += id;
        append_fields(images, {q.w(), q.x(), q.y(), q.z(), cam.t.x(), cam.t.y(), cam.t.z()});
        images += ' ' + id + ' ' + name + "\n\n"; // empty POINTS2D line
    }

    std::string points3d = "# 3D point list with one line of data per point:\n"
                           "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, "
                           "POINT2D_IDX)\n"
                           "# Number of points: " +
                           std::to_string(points.size()) + ", mean track length: 0\n";
    for (size_t i = 0; i < points.size(); ++i) {
        const ColmapPoint& p = points[i];
        if (!p.xyz.allFinite() || !std::isfinite(p.error))
            throw InvalidArgument(points_path + ": point " + std::to_string(i) +
                                  " has a non-finite coordinate or error");
        points3d += std::to_string(i + 1);
        append_fields(points3d, {p.xyz.x(), p.xyz.y(), p.xyz.z()});
        for (const std::uint8_t c : p.rgb)
            points3d += ' ' + std::to_string(c);
        append_fields(points3d, {p.error});
        points3d += '\n';
    }

    write_file_atomic(cameras_path, cameras);
    write_file_atomic(images_path, images);
    write_file_atomic(points_path, points3d);
}

} // namespace gcray::io
