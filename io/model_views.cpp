// Views on disk cut by the one input path (model_views.hpp).
#include "io/model_views.hpp"

#include "io/image_io.hpp"
#include "runtime/error.hpp"

#include <filesystem>

namespace gcray::io {

std::string mask_path_for(const std::string& image_path) {
    const std::filesystem::path p(image_path);
    return (p.parent_path().parent_path() / "masks" / p.filename()).string();
}

infer::PreparedView prepare_view_file(const std::string& image_path,
                                      const data::CropSettings& settings) {
    const Image rgb = read_rgb(image_path);
    const std::vector<float> rgb_f = to_unit_float(rgb);
    const data::ImageView rgb_view{rgb_f.data(), rgb.width, rgb.height, 3};
    data::CropBox box;
    const std::string mask_path = mask_path_for(image_path);
    if (std::filesystem::exists(mask_path)) {
        const Image mask = read_mask(mask_path);
        if (mask.width != rgb.width || mask.height != rgb.height)
            throw InvalidArgument(mask_path + ": the mask is " + std::to_string(mask.width) + "x" +
                                  std::to_string(mask.height) + ", its image " +
                                  std::to_string(rgb.width) + "x" + std::to_string(rgb.height));
        const std::vector<float> mask_f = to_unit_float(mask);
        try {
            box = data::crop_box_from_mask({mask_f.data(), mask.width, mask.height, 1}, settings);
        } catch (const InvalidArgument& e) {
            throw InvalidArgument(mask_path + ": " + e.what());
        }
    } else {
        box = data::centre_square(rgb.width, rgb.height);
    }
    infer::PreparedView view;
    view.rgb = data::crop_image(rgb_view, box, settings.out_size);
    view.box = {box.x0, box.y0, box.side};
    view.source_width = rgb.width;
    view.source_height = rgb.height;
    return view;
}

infer::ViewPreparer file_view_preparer(const data::CropSettings& settings) {
    return [settings](const eval::EvalScene& scene, const std::vector<int>& views) {
        std::vector<infer::PreparedView> out;
        for (const int v : views) {
            if (v < 0 || static_cast<std::size_t>(v) >= scene.images.size())
                throw InvalidArgument(scene.name + ": view " + std::to_string(v) +
                                      " has no image file");
            out.push_back(prepare_view_file(scene.images[static_cast<std::size_t>(v)], settings));
        }
        return out;
    };
}

} // namespace gcray::io
