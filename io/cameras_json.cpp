// cameras.json read/write through nlohmann_json, with per-field checks (see cameras_json.hpp).
#include "io/cameras_json.hpp"

#include "io/atomic_file.hpp"
#include "io/json_fields.hpp"
#include "runtime/error.hpp"

namespace gcray::io {

namespace {

constexpr int kVersion = 1;
constexpr const char* kFormat = "gcray.cameras";

using namespace json_fields;

ViewCamera read_camera(const json& entry, const std::string& where) {
    if (!entry.is_object())
        throw InvalidArgument(where + ": expected a JSON object, got " + entry.type_name());
    ViewCamera view;
    view.image = nonempty_string(member(entry, "image", where), field(where, "image"));
    geom::Camera& cam = view.camera;
    cam.width = positive_int(member(entry, "width", where), field(where, "width"));
    cam.height = positive_int(member(entry, "height", where), field(where, "height"));
    cam.K = matrix(member(entry, "K", where), 3, 3, field(where, "K"));
    cam.R = matrix(member(entry, "R", where), 3, 3, field(where, "R"));
    cam.t = vector3(member(entry, "t", where), field(where, "t"));
    check_camera(cam, where);
    return view;
}

} // namespace

CameraSet read_cameras_json(const std::string& path) {
    const json root = parse_file(path);
    if (!root.is_object())
        throw InvalidArgument(path + ": expected a JSON object at the top, got " +
                              root.type_name());
    if (const json* format = optional_member(root, "format");
        format && (!format->is_string() || format->get<std::string>() != kFormat))
        throw InvalidArgument(field(path, "format") + ": not \"" + kFormat + "\"");
    const json& version = member(root, "version", path);
    if (!version.is_number_integer() || version.get<long long>() != kVersion)
        throw InvalidArgument(field(path, "version") + ": unsupported version " + version.dump() +
                              " (this reader knows version " + std::to_string(kVersion) + ")");
    const json& cameras = member(root, "cameras", path);
    if (!cameras.is_array())
        throw InvalidArgument(field(path, "cameras") + ": expected an array, got " +
                              cameras.type_name());
    CameraSet set;
    for (size_t i = 0; i < cameras.size(); ++i)
        set.views.push_back(read_camera(cameras[i], path + ": camera " + std::to_string(i)));
    return set;
}

void write_cameras_json(const std::string& path, const std::vector<ViewCamera>& views) {
    nlohmann::ordered_json cameras = nlohmann::ordered_json::array();
    for (size_t i = 0; i < views.size(); ++i) {
        const std::string where = path + ": camera " + std::to_string(i);
        if (views[i].image.empty())
            throw InvalidArgument(where + ": empty image name");
        const geom::Camera& cam = views[i].camera;
        check_camera(cam, where);
        cameras.push_back(
            {{"image", views[i].image},
             {"width", cam.width},
             {"height", cam.height},
             {"K", to_json(cam.K)},
             {"R", to_json(cam.R)},
             {"t", nlohmann::ordered_json::array({cam.t.x(), cam.t.y(), cam.t.z()})}});
    }
    const nlohmann::ordered_json root = {
        {"format", kFormat},
        {"version", kVersion},
        {"convention", "opencv: x_cam = R x_world + t; pixel (0,0) = top-left image corner"},
        {"cameras", std::move(cameras)}};
    write_file_atomic(path, root.dump(2) + "\n");
}

} // namespace gcray::io
