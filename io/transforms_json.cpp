// nerfstudio transforms.json read/write (see transforms_json.hpp for the conventions).
#include "io/transforms_json.hpp"

#include "io/atomic_file.hpp"
#include "io/json_fields.hpp"
#include "runtime/error.hpp"

#include <sstream>

namespace gcray::io {

namespace {

using namespace json_fields;

// OpenCV camera axes (x right, y down, z forward) <-> OpenGL ones (x right, y up, z back).
const Eigen::Matrix3d kFlipYZ = Eigen::Vector3d(1.0, -1.0, -1.0).asDiagonal();

// Tolerance on the rotation part: Blender and most NeRF tools write float32 values.
constexpr double kTransformRotationTolerance = 1e-5;

// A frame's key, else the top-level key, else nullptr.
const json* lookup(const json& frame, const json& root, const std::string& key) {
    if (const json* v = optional_member(frame, key))
        return v;
    return optional_member(root, key);
}

const json& required(const json& frame, const json& root, const std::string& key,
                     const std::string& where) {
    const json* v = lookup(frame, root, key);
    if (!v)
        throw InvalidArgument(field(where, key) +
                              ": missing (neither in the frame nor at the top level)");
    return *v;
}

void check_camera_model(const json& frame, const json& root, const std::string& where) {
    const json* model = lookup(frame, root, "camera_model");
    if (!model)
        return; // nerfstudio's default is OPENCV
    const std::string name = nonempty_string(*model, field(where, "camera_model"));
    for (const char* ok : {"OPENCV", "PINHOLE", "SIMPLE_PINHOLE", "SIMPLE_RADIAL", "RADIAL"})
        if (name == ok)
            return;
    throw InvalidArgument(field(where, "camera_model") + ": \"" + name +
                          "\" is not a perspective model (fisheye and equirectangular cameras "
                          "cannot be read as pinhole cameras)");
}

ViewCamera read_frame(const json& frame, const json& root, const std::string& where,
                      std::vector<std::string>& warnings) {
    if (!frame.is_object())
        throw InvalidArgument(where + ": expected a JSON object, got " + frame.type_name());
    check_camera_model(frame, root, where);
    ViewCamera view;
    view.image = nonempty_string(member(frame, "file_path", where), field(where, "file_path"));

    geom::Camera& cam = view.camera;
    auto number = [&](const char* key) {
        return finite_number(required(frame, root, key, where), field(where, key));
    };
    cam.K << number("fl_x"), 0.0, number("cx"), 0.0, number("fl_y"), number("cy"), 0.0, 0.0, 1.0;
    cam.width = positive_int(required(frame, root, "w", where), field(where, "w"), true);
    cam.height = positive_int(required(frame, root, "h", where), field(where, "h"), true);

    std::string dropped;
    for (const char* key : {"k1", "k2", "k3", "k4", "p1", "p2"}) {
        if (const json* v = lookup(frame, root, key)) {
            const double d = finite_number(*v, field(where, key));
            if (d != 0.0) {
                std::ostringstream s;
                s.imbue(std::locale::classic());
                s << ' ' << key << '=' << d;
                dropped += s.str();
            }
        }
    }
    if (!dropped.empty())
        warnings.push_back(where + ": distortion ignored, pinhole part kept:" + dropped);

    const json& m = member(frame, "transform_matrix", where);
    const std::string mwhere = field(where, "transform_matrix");
    const int rows = m.is_array() && m.size() == 3 ? 3 : 4;
    const Eigen::MatrixXd M = matrix(m, rows, 4, mwhere);
    if (rows == 4 && (M(3, 0) != 0.0 || M(3, 1) != 0.0 || M(3, 2) != 0.0 || M(3, 3) != 1.0))
        throw InvalidArgument(mwhere + ": last row is not (0, 0, 0, 1)");
    const Eigen::Matrix3d c2w_gl = M.block<3, 3>(0, 0);
    check_rotation(c2w_gl, mwhere, kTransformRotationTolerance);
    cam.R = nearest_rotation(c2w_gl * kFlipYZ).transpose();
    cam.t = -cam.R * Eigen::Vector3d(M.block<3, 1>(0, 3));
    check_camera(cam, where);
    return view;
}

// The keys of K and image size, for the top level or one frame.
void put_intrinsics(nlohmann::ordered_json& out, const geom::Camera& cam) {
    out["fl_x"] = cam.K(0, 0);
    out["fl_y"] = cam.K(1, 1);
    out["cx"] = cam.K(0, 2);
    out["cy"] = cam.K(1, 2);
    out["w"] = cam.width;
    out["h"] = cam.height;
}

bool same_intrinsics(const geom::Camera& a, const geom::Camera& b) {
    return a.K == b.K && a.width == b.width && a.height == b.height;
}

} // namespace

CameraSet read_transforms_json(const std::string& path) {
    const json root = parse_file(path);
    if (!root.is_object())
        throw InvalidArgument(path + ": expected a JSON object at the top, got " +
                              root.type_name());
    const json& frames = member(root, "frames", path);
    if (!frames.is_array())
        throw InvalidArgument(field(path, "frames") + ": expected an array, got " +
                              frames.type_name());
    CameraSet set;
    for (size_t i = 0; i < frames.size(); ++i)
        set.views.push_back(
            read_frame(frames[i], root, path + ": frame " + std::to_string(i), set.warnings));
    return set;
}

void write_transforms_json(const std::string& path, const std::vector<ViewCamera>& views) {
    bool shared = !views.empty();
    for (size_t i = 0; i < views.size(); ++i) {
        const std::string where = path + ": camera " + std::to_string(i);
        check_camera(views[i].camera, where);
        if (views[i].camera.K(0, 1) != 0.0)
            throw InvalidArgument(where + ": K has skew, which transforms.json cannot hold");
        if (views[i].image.empty())
            throw InvalidArgument(where + ": empty image name");
        shared = shared && same_intrinsics(views[i].camera, views[0].camera);
    }

    nlohmann::ordered_json root;
    root["camera_model"] = "OPENCV";
    if (shared)
        put_intrinsics(root, views[0].camera);
    nlohmann::ordered_json frames = nlohmann::ordered_json::array();
    for (const ViewCamera& view : views) {
        const geom::Camera& cam = view.camera;
        Eigen::Matrix4d c2w = Eigen::Matrix4d::Identity();
        c2w.block<3, 3>(0, 0) = cam.R.transpose() * kFlipYZ;
        c2w.block<3, 1>(0, 3) = cam.centre();
        nlohmann::ordered_json frame;
        frame["file_path"] = view.image;
        frame["transform_matrix"] = to_json(c2w);
        if (!shared)
            put_intrinsics(frame, cam);
        frames.push_back(std::move(frame));
    }
    root["frames"] = std::move(frames);
    write_file_atomic(path, root.dump(2) + "\n");
}

} // namespace gcray::io
