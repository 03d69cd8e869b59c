// The one input path: mask box, square crop, area resampling and the cropped camera (crop.hpp).
#include "model/data/crop.hpp"

#include "runtime/error.hpp"

#include <algorithm>
#include <cmath>
#include <string>

namespace gcray::data {

namespace {

void check_view(const ImageView& v, int channels, const char* what) {
    if (v.data == nullptr || v.width <= 0 || v.height <= 0 ||
        (channels > 0 && v.channels != channels) || v.channels <= 0)
        throw InvalidArgument(std::string(what) + ": empty image or wrong channel count");
}

// Bilinear sample of channel c at continuous coordinates (x, y), pixel centres at +0.5; zero
// outside the image, so the border fades into the background as it does beyond the box.
float bilinear(const ImageView& v, double x, double y, int c) {
    const double fx = x - 0.5, fy = y - 0.5;
    const double x0 = std::floor(fx), y0 = std::floor(fy);
    const double ax = fx - x0, ay = fy - y0;
    const int ix = static_cast<int>(x0), iy = static_cast<int>(y0);
    auto at = [&](int i, int j) -> double {
        if (i < 0 || j < 0 || i >= v.width || j >= v.height)
            return 0.0;
        return v.data[(static_cast<std::size_t>(j) * static_cast<std::size_t>(v.width) +
                       static_cast<std::size_t>(i)) *
                          static_cast<std::size_t>(v.channels) +
                      static_cast<std::size_t>(c)];
    };
    return static_cast<float>((1 - ay) * ((1 - ax) * at(ix, iy) + ax * at(ix + 1, iy)) +
                              ay * ((1 - ax) * at(ix, iy + 1) + ax * at(ix + 1, iy + 1)));
}

} // namespace

CropBox crop_box_from_mask(const ImageView& mask, const CropSettings& settings) {
    check_view(mask, 1, "crop_box_from_mask");
    int x_min = mask.width, y_min = mask.height, x_max = -1, y_max = -1;
    for (int y = 0; y < mask.height; ++y)
        for (int x = 0; x < mask.width; ++x)
            if (mask.data[static_cast<std::size_t>(y) * static_cast<std::size_t>(mask.width) +
                          static_cast<std::size_t>(x)] > settings.threshold) {
                x_min = std::min(x_min, x);
                x_max = std::max(x_max, x);
                y_min = std::min(y_min, y);
                y_max = std::max(y_max, y);
            }
    if (x_max < 0)
        throw InvalidArgument("the mask has no foreground pixel (nothing to crop around)");
    // The box covers whole pixels: [x_min, x_max + 1).
    const double cx = 0.5 * (x_min + x_max + 1), cy = 0.5 * (y_min + y_max + 1);
    const double longer = std::max(x_max + 1 - x_min, y_max + 1 - y_min);
    const double side = std::max(1.0, (1.0 + settings.margin) * longer);
    return {cx - 0.5 * side, cy - 0.5 * side, side};
}

CropBox centre_square(int width, int height) {
    if (width <= 0 || height <= 0)
        throw InvalidArgument("centre_square: non-positive image size");
    const double side = std::min(width, height);
    return {0.5 * (width - side), 0.5 * (height - side), side};
}

geom::Camera crop_camera(const geom::Camera& camera, const CropBox& box, int out_size) {
    if (!(box.side > 0) || out_size <= 0)
        throw InvalidArgument("crop_camera: the box side and out_size must be positive");
    const double s = out_size / box.side;
    Eigen::Matrix3d A;
    A << s, 0, -s * box.x0, 0, s, -s * box.y0, 0, 0, 1;
    geom::Camera out = camera;
    out.K = A * camera.K;
    out.width = out.height = out_size;
    return out;
}

std::vector<float> crop_image(const ImageView& image, const CropBox& box, int out_size) {
    check_view(image, 0, "crop_image");
    if (!(box.side > 0) || out_size <= 0)
        throw InvalidArgument("crop_image: the box side and out_size must be positive");
    const double step = box.side / out_size; // source pixels per output pixel
    const int n = std::max(1, static_cast<int>(std::ceil(step - 1e-9)));
    const int C = image.channels;
    std::vector<float> out(static_cast<std::size_t>(out_size) * static_cast<std::size_t>(out_size) *
                           static_cast<std::size_t>(C));
    std::vector<double> acc(static_cast<std::size_t>(C));
    for (int j = 0; j < out_size; ++j)
        for (int i = 0; i < out_size; ++i) {
            std::fill(acc.begin(), acc.end(), 0.0);
            for (int b = 0; b < n; ++b)
                for (int a = 0; a < n; ++a) {
                    const double x = box.x0 + (i + (a + 0.5) / n) * step;
                    const double y = box.y0 + (j + (b + 0.5) / n) * step;
                    for (int c = 0; c < C; ++c)
                        acc[static_cast<std::size_t>(c)] += bilinear(image, x, y, c);
                }
            float* o =
                out.data() + (static_cast<std::size_t>(j) * static_cast<std::size_t>(out_size) +
                              static_cast<std::size_t>(i)) *
                                 static_cast<std::size_t>(C);
            for (int c = 0; c < C; ++c)
                o[c] = static_cast<float>(acc[static_cast<std::size_t>(c)] / (n * n));
        }
    return out;
}

CroppedView crop_view(const ImageView& rgb, const ImageView& mask, const geom::Camera& camera,
                      const CropSettings& settings) {
    check_view(rgb, 3, "crop_view: rgb");
    if (camera.width != rgb.width || camera.height != rgb.height)
        throw InvalidArgument("crop_view: the camera's image size (" +
                              std::to_string(camera.width) + "x" + std::to_string(camera.height) +
                              ") is not the image's (" + std::to_string(rgb.width) + "x" +
                              std::to_string(rgb.height) + ")");
    CroppedView out;
    if (mask.data != nullptr) {
        if (mask.width != rgb.width || mask.height != rgb.height)
            throw InvalidArgument("crop_view: the mask's size differs from the image's");
        out.box = crop_box_from_mask(mask, settings);
        out.mask = crop_image(mask, out.box, settings.out_size);
    } else {
        out.box = centre_square(rgb.width, rgb.height);
    }
    out.rgb = crop_image(rgb, out.box, settings.out_size);
    out.camera = crop_camera(camera, out.box, settings.out_size);
    return out;
}

} // namespace gcray::data
