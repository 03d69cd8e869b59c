// Writing a reconstruction's folder (reconstruction_files.hpp).
#include "io/reconstruction_files.hpp"

#include "io/atomic_file.hpp"
#include "io/cameras_json.hpp"
#include "io/colmap_text.hpp"
#include "io/json_fields.hpp"
#include "io/mesh_io.hpp"
#include "io/preview.hpp"
#include "io/transforms_json.hpp"
#include "runtime/error.hpp"

#include <cctype>

namespace gcray::io {

namespace fs = std::filesystem;
using ojson = nlohmann::ordered_json;

std::string colmap_image_name(const std::string& image_path) {
    std::string name = fs::path(image_path).filename().string();
    for (char& ch : name)
        if (std::isspace(static_cast<unsigned char>(ch)))
            ch = '_';
    return name;
}

namespace {

ojson stages_json(const std::vector<StageTime>& a, const std::vector<StageTime>& b) {
    ojson out = ojson::object();
    for (const auto* list : {&a, &b})
        for (const StageTime& s : *list)
            out[s.stage] = s.seconds;
    return out;
}

ojson vector_json(const Eigen::Vector3d& x) {
    return ojson::array({x.x(), x.y(), x.z()});
}

ojson camera_json(const geom::Camera& c) {
    ojson j;
    j["K"] = json_fields::to_json(c.K);
    j["R"] = json_fields::to_json(c.R);
    j["t"] = vector_json(c.t);
    j["centre"] = vector_json(c.centre());
    return j;
}

} // namespace

void write_reconstruction(Context& ctx, const fs::path& out, bool overwrite,
                          const std::vector<PreparedPhoto>& photos, const Reconstruction& r,
                          const ReconstructionRecord& record) {
    if (photos.size() != r.cameras.size())
        throw InvalidArgument("write_reconstruction: " + std::to_string(photos.size()) +
                              " photos for " + std::to_string(r.cameras.size()) + " cameras");
    const fs::path final_dir = fs::absolute(out);
    // Everything that can fail on the results is built before the folder is touched.
    std::vector<ViewCamera> own, colmap;
    std::vector<std::vector<float>> crops;
    ojson views = ojson::array();
    for (std::size_t i = 0; i < photos.size(); ++i) {
        const PreparedPhoto& p = photos[i];
        crops.push_back(p.view.rgb);
        ojson v;
        v["image"] = p.image;
        v["width"] = p.view.source_width;
        v["height"] = p.view.source_height;
        v["mask"] = mask_origin_name(p.mask_origin);
        if (!p.conversion.empty())
            v["conversion"] = p.conversion;
        v["crop"] = {{"x0", p.view.box.x0}, {"y0", p.view.box.y0}, {"side", p.view.box.side}};
        if (r.cameras[i]) {
            const std::string relative =
                fs::absolute(p.image).lexically_relative(final_dir).generic_string();
            own.push_back({relative, *r.cameras[i]});
            colmap.push_back({colmap_image_name(p.image), *r.cameras[i]});
            v["camera"] = camera_json(*r.cameras[i]);
        } else {
            v["camera"] = nullptr;
            v["reason"] = r.reasons[i];
        }
        views.push_back(std::move(v));
    }
    const Image preview = preview_picture(ctx, r.mesh, r.cameras, crops);

    ojson summary;
    summary["format"] = "gcray.reconstruction";
    summary["version"] = 1;
    summary["frame"] = "normalised: the first photo's camera at R = I, t = (0, 0, 1); intrinsics "
                       "in each photo's pixels (opencv convention, as cameras.json)";
    summary["photos"] = std::move(views);
    summary["mesh"] = {{"file", r.mesh.empty() ? ojson(nullptr) : ojson("mesh.ply")},
                       {"vertices", r.mesh.vertices.size()},
                       {"faces", r.mesh.faces.size()},
                       {"resolution", r.mesh_resolution},
                       {"bound", r.mesh_bound},
                       {"sdf_evaluations", r.sdf_stats.evaluated}};
    summary["seconds"] = stages_json(record.extra_stages, r.stages);
    ojson settings = ojson::object();
    for (const auto& [k, v] : record.settings)
        settings[k] = v;
    summary["settings"] = std::move(settings);

    write_folder_atomic(out, overwrite, [&](const fs::path& temp) {
        if (!r.mesh.empty())
            write_mesh(temp / "mesh.ply", r.mesh);
        if (!own.empty()) {
            write_cameras_json((temp / "cameras.json").string(), own);
            fs::create_directories(temp / "colmap");
            write_colmap_text((temp / "colmap").string(), colmap);
            write_transforms_json((temp / "transforms.json").string(), own);
        }
        write_png((temp / "preview.png").string(), preview);
        write_file_atomic((temp / "reconstruction.json").string(), summary.dump(2) + "\n");
    });
}

} // namespace gcray::io
