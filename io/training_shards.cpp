// Training shards: SceneSource scenes as safetensors, their manifest, preparation and loading
// (training_shards.hpp).
#include "io/training_shards.hpp"

#include "io/atomic_file.hpp"
#include "io/safetensors.hpp"
#include "model/geometry/rays.hpp"
#include "runtime/error.hpp"

#include <nlohmann/json.hpp>

#include <chrono>
#include <cstring>
#include <sstream>

namespace gcray::io {

namespace {

using json = nlohmann::json;
namespace fs = std::filesystem;

constexpr const char* kShardFormat = "gcray.training_shard";
constexpr const char* kDataFormat = "gcray.training_data";
constexpr int kCameraFloats = 16, kBoxFloats = 3;

std::string shard_name(int k) {
    std::ostringstream s;
    s << "shard_" << std::string(6 - std::min<std::size_t>(6, std::to_string(k).size()), '0') << k
      << ".safetensors";
    return s.str();
}

json options_object(const data::SceneSourceOptions& o) {
    const scenes::CameraRanges& c = o.cameras;
    const render::RenderSettings& r = o.render;
    return json{
        {"generator_version", data::kSceneGeneratorVersion},
        {"image_size", o.image_size},
        {"patch", o.patch},
        {"render_size", o.render_size},
        {"crop_margin", o.crop_margin},
        {"near_samples", o.near_samples},
        {"near_band", o.near_band},
        {"solid_textures", o.solid_textures},
        {"lighting", "per scene (scenes::with_scene_lighting)"},
        {"cameras",
         {{"azimuth_deg", {c.azimuth_min_deg, c.azimuth_max_deg}},
          {"elevation_deg", {c.elevation_min_deg, c.elevation_max_deg}},
          {"span", {c.span_min, c.span_max}},
          {"bounding_radius", c.bounding_radius},
          {"fov_deg", {c.fov_min_deg, c.fov_max_deg}},
          {"target_jitter", c.target_jitter}}},
        {"render",
         {{"max_steps", r.max_steps},
          {"hit_epsilon", r.hit_epsilon},
          {"normal_epsilon", r.normal_epsilon},
          {"bound_radius", r.bound_radius}}},
    };
}

template <typename T>
const T* typed(const SafeTensorsFile& f, const char* name, const char* dtype,
               const std::vector<std::int64_t>& shape) {
    const SafeTensorInfo& t = f.at(name);
    if (t.dtype != dtype || t.shape != shape) {
        std::string want = std::string(dtype) + " [";
        for (std::size_t i = 0; i < shape.size(); ++i)
            want += (i ? ", " : "") + std::to_string(shape[i]);
        throw InvalidArgument(f.source() + ": tensor " + name + " is not " + want + "]");
    }
    return reinterpret_cast<const T*>(f.raw(t));
}

std::int64_t meta_int(const SafeTensorsFile& f, const char* key) {
    const auto it = f.metadata().find(key);
    if (it == f.metadata().end())
        throw InvalidArgument(f.source() + ": metadata \"" + key + "\" is missing");
    try {
        return std::stoll(it->second);
    } catch (const std::exception&) {
        throw InvalidArgument(f.source() + ": metadata \"" + key + "\" is not an integer");
    }
}

} // namespace

std::string scene_source_options_json(const data::SceneSourceOptions& options) {
    return options_object(options).dump();
}

void write_training_shard(const std::string& path, const std::vector<data::TrainingScene>& scenes,
                          const data::SceneSourceOptions& options) {
    if (scenes.empty())
        throw InvalidArgument(path + ": no scenes to write");
    const data::TrainingScene& s0 = scenes.front();
    const std::int64_t S = static_cast<std::int64_t>(scenes.size()), V = s0.views,
                       I = s0.image_size, L = s0.rays_per_view(),
                       P = static_cast<std::int64_t>(s0.near_distances.size());
    std::size_t F = 0;
    for (const data::TrainingScene& s : scenes) {
        s.check(path.c_str());
        if (s.views != V || s.image_size != I || s.patch != s0.patch ||
            static_cast<std::int64_t>(s.near_distances.size()) != P ||
            s.boxes.size() != s.cameras.size())
            throw InvalidArgument(path + ": scenes of one shard must have the same sizes");
        F = std::max(F, s.object.to_flat_floats().size());
    }
    std::vector<std::int64_t> seeds;
    std::vector<std::uint8_t> rgb, mask;
    std::vector<double> cameras, boxes;
    std::vector<float> hits, near_points, near_distances,
        object(static_cast<std::size_t>(S) * F, 0.f);
    std::vector<std::int32_t> object_floats;
    for (std::size_t n = 0; n < scenes.size(); ++n) {
        const data::TrainingScene& s = scenes[n];
        seeds.push_back(static_cast<std::int64_t>(s.seed));
        rgb.insert(rgb.end(), s.rgb.begin(), s.rgb.end());
        mask.insert(mask.end(), s.mask.begin(), s.mask.end());
        for (int v = 0; v < s.views; ++v) {
            const geom::Camera& c = s.cameras[static_cast<std::size_t>(v)];
            for (int i = 0; i < 3; ++i)
                for (int j = 0; j < 3; ++j)
                    cameras.push_back(c.R(i, j));
            for (int i = 0; i < 3; ++i)
                cameras.push_back(c.t[i]);
            cameras.insert(cameras.end(), {c.K(0, 0), c.K(1, 1), c.K(0, 2), c.K(1, 2)});
            const data::CropBox& b = s.boxes[static_cast<std::size_t>(v)];
            boxes.insert(boxes.end(), {b.x0, b.y0, b.side});
        }
        hits.insert(hits.end(), s.hits.begin(), s.hits.end());
        near_points.insert(near_points.end(), s.near_points.begin(), s.near_points.end());
        near_distances.insert(near_distances.end(), s.near_distances.begin(),
                              s.near_distances.end());
        const std::vector<float> flat = s.object.to_flat_floats();
        std::copy(flat.begin(), flat.end(), object.begin() + static_cast<std::ptrdiff_t>(n * F));
        object_floats.push_back(static_cast<std::int32_t>(flat.size()));
    }
    const std::int64_t Fi = static_cast<std::int64_t>(F);
    const std::vector<SafeTensorOut> out = {
        {"seeds", "I64", {S}, seeds.data()},
        {"rgb", "U8", {S, V, I, I, 3}, rgb.data()},
        {"mask", "U8", {S, V, I, I}, mask.data()},
        {"cameras", "F64", {S, V, kCameraFloats}, cameras.data()},
        {"boxes", "F64", {S, V, kBoxFloats}, boxes.data()},
        {"hits", "F32", {S, V, L}, hits.data()},
        {"near_points", "F32", {S, P, 3}, near_points.data()},
        {"near_distances", "F32", {S, P}, near_distances.data()},
        {"object", "F32", {S, Fi}, object.data()},
        {"object_floats", "I32", {S}, object_floats.data()},
    };
    const std::map<std::string, std::string> meta = {
        {"format", kShardFormat},
        {"version", "1"},
        {"patch", std::to_string(s0.patch)},
        {"options", scene_source_options_json(options)},
    };
    write_safetensors(path, out, meta);
}

std::vector<data::TrainingScene> read_training_shard(const std::string& path) {
    const SafeTensorsFile f = read_safetensors(path);
    const auto fmt = f.metadata().find("format");
    if (fmt == f.metadata().end() || fmt->second != kShardFormat)
        throw InvalidArgument(path + ": not a gcray training shard (metadata format is not \"" +
                              std::string(kShardFormat) + "\")");
    if (meta_int(f, "version") != 1)
        throw InvalidArgument(path + ": unsupported training shard version");
    const int patch = static_cast<int>(meta_int(f, "patch"));
    const std::vector<std::int64_t>& rs = f.at("rgb").shape;
    if (rs.size() != 5 || rs[4] != 3 || rs[2] != rs[3] || patch <= 0 || rs[2] % patch != 0)
        throw InvalidArgument(path + ": tensor rgb has an unusable shape");
    const std::int64_t S = rs[0], V = rs[1], I = rs[2], L = (I / patch) * (I / patch);
    const std::int64_t P =
        f.at("near_distances").shape.size() == 2 ? f.at("near_distances").shape[1] : -1;
    const std::int64_t F = f.at("object").shape.size() == 2 ? f.at("object").shape[1] : -1;
    if (P < 0 || F < 0)
        throw InvalidArgument(path + ": near_distances and object must be 2-D");
    const auto* seeds = typed<std::int64_t>(f, "seeds", "I64", {S});
    const auto* rgb = typed<std::uint8_t>(f, "rgb", "U8", {S, V, I, I, 3});
    const auto* mask = typed<std::uint8_t>(f, "mask", "U8", {S, V, I, I});
    const auto* cams = typed<double>(f, "cameras", "F64", {S, V, kCameraFloats});
    const auto* boxes = typed<double>(f, "boxes", "F64", {S, V, kBoxFloats});
    const auto* hits = typed<float>(f, "hits", "F32", {S, V, L});
    const auto* np = typed<float>(f, "near_points", "F32", {S, P, 3});
    const auto* nd = typed<float>(f, "near_distances", "F32", {S, P});
    const auto* obj = typed<float>(f, "object", "F32", {S, F});
    const auto* obj_n = typed<std::int32_t>(f, "object_floats", "I32", {S});

    std::vector<data::TrainingScene> scenes(static_cast<std::size_t>(S));
    const std::size_t px = static_cast<std::size_t>(V * I * I);
    for (std::int64_t n = 0; n < S; ++n) {
        data::TrainingScene& s = scenes[static_cast<std::size_t>(n)];
        const std::size_t un = static_cast<std::size_t>(n);
        s.seed = static_cast<std::uint64_t>(seeds[n]);
        s.views = static_cast<int>(V);
        s.image_size = static_cast<int>(I);
        s.patch = patch;
        s.rgb.assign(rgb + un * px * 3, rgb + (un + 1) * px * 3);
        s.mask.assign(mask + un * px, mask + (un + 1) * px);
        for (std::int64_t v = 0; v < V; ++v) {
            const double* c = cams + (n * V + v) * kCameraFloats;
            geom::Camera cam;
            for (int i = 0; i < 3; ++i)
                for (int j = 0; j < 3; ++j)
                    cam.R(i, j) = c[3 * i + j];
            cam.t = Eigen::Vector3d(c[9], c[10], c[11]);
            cam.K << c[12], 0, c[14], 0, c[13], c[15], 0, 0, 1;
            cam.width = cam.height = static_cast<int>(I);
            geom::check_camera(cam, (path + ": cameras").c_str());
            s.cameras.push_back(cam);
            const double* b = boxes + (n * V + v) * kBoxFloats;
            s.boxes.push_back({b[0], b[1], b[2]});
        }
        s.hits.assign(hits + n * V * L, hits + (n + 1) * V * L);
        s.near_points.assign(np + n * P * 3, np + (n + 1) * P * 3);
        s.near_distances.assign(nd + n * P, nd + (n + 1) * P);
        if (obj_n[n] < 0 || obj_n[n] > F)
            throw InvalidArgument(path + ": object_floats of scene " + std::to_string(n) +
                                  " is out of range");
        try {
            s.object = scenes::ProceduralObject::from_flat_floats(
                obj + n * F, static_cast<std::size_t>(obj_n[n]));
        } catch (const InvalidArgument& e) {
            throw InvalidArgument(path + ": object of scene " + std::to_string(n) + ": " +
                                  e.what());
        }
        s.check(path.c_str());
    }
    return scenes;
}

void prepare_training_data(Context& ctx, const fs::path& folder, const PrepareOptions& options) {
    if (options.scenes < 1 || options.shard_size < 1 || options.views < 2 || options.views > 8 ||
        options.workers < 1 || options.worker < 0 || options.worker >= options.workers)
        throw InvalidArgument("prepare_training_data: need scenes >= 1, shard_size >= 1, views "
                              "in [2, 8] and 0 <= worker < workers");
    options.source.validate();
    const int shards = (options.scenes + options.shard_size - 1) / options.shard_size;
    json manifest = {{"format", kDataFormat},    {"version", 1},
                     {"split", options.split},   {"first_seed", options.first_seed},
                     {"scenes", options.scenes}, {"shard_size", options.shard_size},
                     {"views", options.views},   {"options", options_object(options.source)}};
    json names = json::array();
    for (int k = 0; k < shards; ++k)
        names.push_back(shard_name(k));
    manifest["shards"] = names;

    fs::create_directories(folder);
    const fs::path manifest_path = folder / "manifest.json";
    int have = 0; // scenes a manifest already there describes
    if (fs::exists(manifest_path)) {
        json old;
        try {
            old = json::parse(read_file_bytes(manifest_path.string()));
        } catch (const json::exception& e) {
            throw InvalidArgument(manifest_path.string() + ": malformed JSON: " + e.what());
        }
        // Everything but the size must agree; a split can grow by whole shards.
        for (auto it = manifest.begin(); it != manifest.end(); ++it)
            if (it.key() != "scenes" && it.key() != "shards" &&
                (!old.contains(it.key()) || old[it.key()] != it.value()))
                throw InvalidArgument(
                    manifest_path.string() + ": made with another \"" + it.key() + "\" (" +
                    (old.contains(it.key()) ? old[it.key()].dump() : "missing") + ", now " +
                    it.value().dump() + "); delete the folder to render it again");
        have = old.value("scenes", 0);
        if (have < options.scenes && have % options.shard_size != 0)
            throw InvalidArgument(manifest_path.string() + ": holds " + std::to_string(have) +
                                  " scenes, not whole shards of " +
                                  std::to_string(options.shard_size) + ", so it cannot grow to " +
                                  std::to_string(options.scenes) +
                                  "; delete the folder to render it again");
    }
    if (have < options.scenes)
        write_file_atomic(manifest_path.string(), manifest.dump(2) + "\n");
    // A smaller request is a prefix of what is there: load_training_data(folder, scenes).

    data::SceneSource source(ctx, options.source);
    const auto start = std::chrono::steady_clock::now();
    int rendered = 0;
    for (int k = 0; k < shards; ++k) {
        const fs::path path = folder / shard_name(k);
        if (k % options.workers != options.worker)
            continue; // another worker's
        if (fs::exists(path)) {
            if (options.progress)
                options.progress(k + 1, shards, 0.0);
            continue; // written atomically, so a present shard is complete
        }
        const int first = k * options.shard_size;
        const int count = std::min(options.shard_size, options.scenes - first);
        std::vector<data::TrainingScene> scenes;
        for (int i = 0; i < count; ++i)
            scenes.push_back(source.generate(
                options.first_seed + static_cast<std::uint64_t>(first + i), options.views));
        write_training_shard(path.string(), scenes, options.source);
        rendered += count;
        if (options.progress) {
            const double s =
                std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
            options.progress(k + 1, shards, s > 0 ? rendered / s : 0.0);
        }
    }
}

TrainingData load_training_data(const fs::path& folder, int max_scenes) {
    const fs::path manifest_path = folder / "manifest.json";
    json m;
    try {
        m = json::parse(read_file_bytes(manifest_path.string()));
    } catch (const json::exception& e) {
        throw InvalidArgument(manifest_path.string() + ": malformed JSON: " + e.what());
    }
    if (!m.is_object() || m.value("format", "") != kDataFormat || !m.contains("shards") ||
        !m["shards"].is_array())
        throw InvalidArgument(manifest_path.string() + ": not a gcray training data manifest");
    TrainingData out;
    out.split = m.value("split", "");
    out.first_seed = m.value("first_seed", std::uint64_t{0});
    for (const json& name : m["shards"]) {
        if (max_scenes >= 0 && static_cast<int>(out.scenes.size()) >= max_scenes)
            break;
        if (!name.is_string())
            throw InvalidArgument(manifest_path.string() + ": shard names must be strings");
        std::vector<data::TrainingScene> s =
            read_training_shard((folder / name.get<std::string>()).string());
        for (data::TrainingScene& scene : s)
            out.scenes.push_back(std::move(scene));
    }
    if (max_scenes >= 0 && static_cast<int>(out.scenes.size()) < max_scenes)
        throw InvalidArgument(folder.string() + ": the split holds " +
                              std::to_string(out.scenes.size()) + " scenes, " +
                              std::to_string(max_scenes) + " were asked for");
    if (max_scenes >= 0)
        out.scenes.resize(static_cast<std::size_t>(max_scenes));
    if (out.scenes.empty())
        throw InvalidArgument(folder.string() + ": the split has no scenes");
    return out;
}

} // namespace gcray::io
