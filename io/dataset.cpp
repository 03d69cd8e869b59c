// The on-disk scene and dataset layout (see dataset.hpp): writing, atomic placement of a scene
// folder, and the loader's checks.
#include "io/dataset.hpp"

#include "io/atomic_file.hpp"
#include "io/cameras_json.hpp"
#include "io/json_fields.hpp"
#include "io/mesh_io.hpp"
#include "runtime/error.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <set>
#include <system_error>

#include <unistd.h>

namespace gcray::io {

namespace fs = std::filesystem;
using json_fields::json;
using ojson = nlohmann::ordered_json;

namespace {

std::string quoted(const fs::path& p) {
    return p.string();
}

std::uint8_t to_byte(float x) {
    const float c = std::min(1.0f, std::max(0.0f, std::isfinite(x) ? x : 0.0f));
    return static_cast<std::uint8_t>(std::lround(c * 255.0f));
}

void write_json(const fs::path& path, const ojson& j) {
    write_file_atomic(path.string(), j.dump(2) + "\n");
}

ojson info_to_json(const SceneInfo& info) {
    ojson j;
    j["format"] = "gcray.scene";
    j["version"] = 1;
    j["source"] = info.source;
    if (info.source == "procedural")
        j["seed"] = info.seed;
    if (!info.mesh_file.empty())
        j["mesh_file"] = info.mesh_file;
    j["camera_seed"] = info.camera_seed;
    j["views"] = info.views;
    j["width"] = info.width;
    j["height"] = info.height;
    j["generator"] = info.generator;
    j["gt_surface"] = info.gt_surface;
    return j;
}

std::uint64_t unsigned_field(const json& j, const std::string& key, const std::string& where) {
    const json& v = json_fields::member(j, key, where);
    if (!v.is_number_unsigned() && !(v.is_number_integer() && v.get<std::int64_t>() >= 0))
        throw InvalidArgument(json_fields::field(where, key) + ": expected an unsigned integer");
    return v.get<std::uint64_t>();
}

std::string string_field(const json& j, const std::string& key, const std::string& where) {
    const json* v = json_fields::optional_member(j, key);
    if (!v)
        return "";
    if (!v->is_string())
        throw InvalidArgument(json_fields::field(where, key) + ": expected a string");
    return v->get<std::string>();
}

void check_version(const json& j, const std::string& format, const std::string& where) {
    if (!j.is_object())
        throw InvalidArgument(where + ": expected a JSON object");
    if (const json* f = json_fields::optional_member(j, "format"))
        if (!f->is_string() || f->get<std::string>() != format)
            throw InvalidArgument(json_fields::field(where, "format") + ": expected \"" + format +
                                  "\"");
    const json& v = json_fields::member(j, "version", where);
    if (!v.is_number_integer() || v.get<int>() != 1)
        throw InvalidArgument(json_fields::field(where, "version") + ": unsupported (expected 1)");
}

SceneInfo read_info(const fs::path& path) {
    const std::string where = path.string();
    const json j = json_fields::parse_file(where);
    check_version(j, "gcray.scene", where);
    SceneInfo info;
    info.source = string_field(j, "source", where);
    if (json_fields::optional_member(j, "seed"))
        info.seed = unsigned_field(j, "seed", where);
    if (json_fields::optional_member(j, "camera_seed"))
        info.camera_seed = unsigned_field(j, "camera_seed", where);
    info.mesh_file = string_field(j, "mesh_file", where);
    info.views = json_fields::positive_int(json_fields::member(j, "views", where),
                                           json_fields::field(where, "views"));
    info.width = json_fields::positive_int(json_fields::member(j, "width", where),
                                           json_fields::field(where, "width"));
    info.height = json_fields::positive_int(json_fields::member(j, "height", where),
                                            json_fields::field(where, "height"));
    info.generator = string_field(j, "generator", where);
    info.gt_surface = string_field(j, "gt_surface", where);
    return info;
}

void write_object(const fs::path& path, const scenes::ProceduralObject& object,
                  std::uint64_t seed) {
    ojson j;
    j["format"] = "gcray.object";
    j["version"] = 1;
    j["seed"] = seed;
    j["layout"] = "model/scenes/procedural.hpp to_flat_floats";
    ojson flat = ojson::array();
    for (float f : object.to_flat_floats())
        flat.push_back(static_cast<double>(f)); // exact; 17 digits read back to the same float
    j["flat"] = flat;
    write_json(path, j);
}

scenes::ProceduralObject read_object(const fs::path& path, std::uint64_t& seed) {
    const std::string where = path.string();
    const json j = json_fields::parse_file(where);
    check_version(j, "gcray.object", where);
    seed = unsigned_field(j, "seed", where);
    const json& flat = json_fields::member(j, "flat", where);
    if (!flat.is_array())
        throw InvalidArgument(json_fields::field(where, "flat") + ": expected an array");
    std::vector<float> values;
    values.reserve(flat.size());
    for (std::size_t i = 0; i < flat.size(); ++i)
        values.push_back(static_cast<float>(json_fields::finite_number(
            flat[i], json_fields::field(where, "flat") + "[" + std::to_string(i) + "]")));
    try {
        return scenes::ProceduralObject::from_flat_floats(values.data(), values.size());
    } catch (const InvalidArgument& e) {
        throw InvalidArgument(where + ": " + e.what());
    }
}

// Regular files directly in `dir`, as names relative to the scene folder ("images/000.png").
std::set<std::string> files_in(const fs::path& folder, const std::string& sub) {
    std::set<std::string> names;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(folder / sub, ec))
        if (e.is_regular_file())
            names.insert(sub + "/" + e.path().filename().string());
    if (ec)
        throw InvalidArgument((folder / sub).string() + ": cannot list: " + ec.message());
    return names;
}

std::string mask_name(const std::string& image) {
    return "masks/" + fs::path(image).filename().string();
}

} // namespace

std::string image_name(int view) {
    char name[32];
    std::snprintf(name, sizeof name, "images/%03d.png", view);
    return name;
}

std::vector<Image> rgb_images(const render::Views& views) {
    std::vector<Image> out;
    for (int n = 0; n < views.count; ++n) {
        Image im(views.width, views.height, 3);
        for (int j = 0; j < views.height; ++j)
            for (int i = 0; i < views.width; ++i)
                for (int c = 0; c < 3; ++c)
                    im.at(i, j, c) =
                        to_byte(views.rgb[3 * views.index(n, i, j) + static_cast<std::size_t>(c)]);
        out.push_back(std::move(im));
    }
    return out;
}

std::vector<Image> mask_images(const render::Views& views) {
    std::vector<Image> out;
    for (int n = 0; n < views.count; ++n) {
        Image im(views.width, views.height, 1);
        for (int j = 0; j < views.height; ++j)
            for (int i = 0; i < views.width; ++i)
                im.at(i, j) = views.mask[views.index(n, i, j)] > 0.5f ? 255 : 0;
        out.push_back(std::move(im));
    }
    return out;
}

void write_scene_files(const fs::path& folder, const Scene& scene) {
    const std::string where = folder.string();
    if (scene.cameras.empty())
        throw InvalidArgument(where + ": a scene needs at least one camera");
    if (scene.images.size() != scene.cameras.size())
        throw InvalidArgument(where + ": " + std::to_string(scene.images.size()) + " images for " +
                              std::to_string(scene.cameras.size()) + " cameras");
    if (!scene.masks.empty() && scene.masks.size() != scene.images.size())
        throw InvalidArgument(where + ": " + std::to_string(scene.masks.size()) + " masks for " +
                              std::to_string(scene.images.size()) + " images");
    std::error_code ec;
    fs::create_directories(folder, ec);
    if (ec)
        throw InvalidArgument(where + ": cannot create folder: " + ec.message());
    for (std::size_t i = 0; i < scene.cameras.size(); ++i) {
        const ViewCamera& view = scene.cameras[i];
        const fs::path image_path = folder / view.image;
        if (scene.images[i].width != view.camera.width ||
            scene.images[i].height != view.camera.height)
            throw InvalidArgument(image_path.string() + ": image size differs from its camera's");
        fs::create_directories(image_path.parent_path(), ec);
        if (ec)
            throw InvalidArgument(image_path.parent_path().string() +
                                  ": cannot create folder: " + ec.message());
        write_png(image_path.string(), scene.images[i]);
        if (!scene.masks.empty()) {
            const fs::path mask_path = folder / mask_name(view.image);
            if (scene.masks[i].width != view.camera.width ||
                scene.masks[i].height != view.camera.height || scene.masks[i].channels != 1)
                throw InvalidArgument(mask_path.string() +
                                      ": mask must be single-channel and of the camera's size");
            fs::create_directories(mask_path.parent_path(), ec);
            write_png(mask_path.string(), scene.masks[i]);
        }
    }
    write_cameras_json((folder / "cameras.json").string(), scene.cameras);
    if (scene.object)
        write_object(folder / "object.json", *scene.object, scene.object_seed);
    if (scene.mesh)
        write_mesh(folder / "mesh.ply", *scene.mesh);
    if (scene.info)
        write_json(folder / "scene.json", info_to_json(*scene.info));
}

void write_scene(const fs::path& folder, const Scene& scene, bool overwrite) {
    if (fs::exists(folder) && !overwrite)
        throw InvalidArgument(folder.string() + ": scene folder already exists (not overwritten)");
    write_folder_atomic(folder, overwrite,
                        [&](const fs::path& temp) { write_scene_files(temp, scene); });
}

LoadedScene load_scene(const fs::path& folder, const LoadOptions& options) {
    if (!fs::is_directory(folder))
        throw InvalidArgument(folder.string() + ": not a scene folder (no such directory)");
    LoadedScene loaded;
    loaded.folder = folder;
    Scene& scene = loaded.scene;
    const fs::path cameras_path = folder / "cameras.json";
    if (!fs::exists(cameras_path))
        throw InvalidArgument(cameras_path.string() + ": missing (every scene needs cameras.json)");
    scene.cameras = read_cameras_json(cameras_path.string()).views;
    if (scene.cameras.empty())
        throw InvalidArgument(cameras_path.string() + ": no cameras");

    // Every image a camera names, once, and nothing else in images/.
    std::set<std::string> named;
    for (const ViewCamera& view : scene.cameras)
        if (!named.insert(view.image).second)
            throw InvalidArgument(cameras_path.string() + ": image \"" + view.image +
                                  "\" is named by more than one camera");
    if (fs::is_directory(folder / "images"))
        for (const std::string& f : files_in(folder, "images"))
            if (!named.count(f))
                throw InvalidArgument((folder / f).string() + ": not named by cameras.json (" +
                                      std::to_string(named.size()) +
                                      " cameras; images and cameras must correspond one to one)");

    loaded.has_masks = fs::is_directory(folder / "masks");
    if (loaded.has_masks) {
        std::set<std::string> expected;
        for (const ViewCamera& view : scene.cameras)
            expected.insert(mask_name(view.image));
        for (const std::string& f : files_in(folder, "masks"))
            if (!expected.count(f))
                throw InvalidArgument((folder / f).string() +
                                      ": mask without a matching image in cameras.json");
    }

    for (const ViewCamera& view : scene.cameras) {
        const fs::path image_path = folder / view.image;
        const std::string size =
            std::to_string(view.camera.width) + "x" + std::to_string(view.camera.height);
        auto check_size = [&](const Image& im, const fs::path& p) {
            if (im.width != view.camera.width || im.height != view.camera.height)
                throw InvalidArgument(p.string() + ": image is " + std::to_string(im.width) + "x" +
                                      std::to_string(im.height) + " but its camera in " +
                                      cameras_path.string() + " is " + size);
        };
        if (options.read_images) {
            Image im = read_rgb(image_path.string());
            check_size(im, image_path);
            scene.images.push_back(std::move(im));
        } else if (!fs::is_regular_file(image_path)) {
            throw InvalidArgument(image_path.string() + ": missing (named by " +
                                  cameras_path.string() + ")");
        }
        if (loaded.has_masks) {
            const fs::path mask_path = folder / mask_name(view.image);
            if (!fs::is_regular_file(mask_path))
                throw InvalidArgument(mask_path.string() + ": missing (masks/ must hold one mask "
                                                           "per image)");
            if (options.read_images) {
                Image m = read_mask(mask_path.string());
                check_size(m, mask_path);
                scene.masks.push_back(std::move(m));
            }
        }
    }

    if (fs::exists(folder / "object.json"))
        scene.object = read_object(folder / "object.json", scene.object_seed);
    loaded.has_mesh = fs::exists(folder / "mesh.ply");
    if (loaded.has_mesh && options.read_mesh)
        scene.mesh = read_mesh(folder / "mesh.ply");
    const fs::path info_path = folder / "scene.json";
    if (fs::exists(info_path)) {
        scene.info = read_info(info_path);
        const SceneInfo& info = *scene.info;
        if (static_cast<std::size_t>(info.views) != scene.cameras.size())
            throw InvalidArgument(info_path.string() + ": says " + std::to_string(info.views) +
                                  " views but " + cameras_path.string() + " has " +
                                  std::to_string(scene.cameras.size()) + " cameras");
        if (info.width != scene.cameras[0].camera.width ||
            info.height != scene.cameras[0].camera.height)
            throw InvalidArgument(info_path.string() + ": image size differs from the cameras'");
    }
    return loaded;
}

void write_dataset_index(const fs::path& dataset, std::vector<std::string> scenes) {
    std::sort(scenes.begin(), scenes.end());
    scenes.erase(std::unique(scenes.begin(), scenes.end()), scenes.end());
    ojson j;
    j["format"] = "gcray.dataset";
    j["version"] = 1;
    j["scenes"] = scenes;
    write_json(dataset / "dataset.json", j);
}

std::vector<fs::path> read_dataset_index(const fs::path& dataset) {
    const fs::path path = dataset / "dataset.json";
    const std::string where = path.string();
    const json j = json_fields::parse_file(where);
    check_version(j, "gcray.dataset", where);
    const json& list = json_fields::member(j, "scenes", where);
    if (!list.is_array())
        throw InvalidArgument(json_fields::field(where, "scenes") + ": expected an array");
    std::vector<fs::path> out;
    for (std::size_t i = 0; i < list.size(); ++i) {
        if (!list[i].is_string() || list[i].get<std::string>().empty())
            throw InvalidArgument(json_fields::field(where, "scenes") + "[" + std::to_string(i) +
                                  "]: expected a folder name");
        const fs::path scene = dataset / list[i].get<std::string>();
        if (!fs::is_directory(scene))
            throw InvalidArgument(where + ": listed scene " + quoted(scene) + " does not exist");
        out.push_back(scene);
    }
    return out;
}

} // namespace gcray::io
