// Masks of photos (photo_masks.hpp).
#include "io/photo_masks.hpp"

#include "runtime/error.hpp"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <array>
#include <cstdlib>
#include <vector>

namespace gcray::io {

const char* mask_origin_name(MaskOrigin origin) {
    switch (origin) {
    case MaskOrigin::file:
        return "file";
    case MaskOrigin::alpha:
        return "alpha";
    case MaskOrigin::background:
        return "background";
    }
    return "?";
}

namespace {

// The per-channel median of the pixels on the image's border.
std::array<int, 3> border_median(const Image& rgb) {
    std::array<std::vector<std::uint8_t>, 3> samples;
    const auto take = [&](int x, int y) {
        for (int c = 0; c < 3; ++c)
            samples[static_cast<std::size_t>(c)].push_back(rgb.at(x, y, c));
    };
    for (int x = 0; x < rgb.width; ++x) {
        take(x, 0);
        take(x, rgb.height - 1);
    }
    for (int y = 1; y + 1 < rgb.height; ++y) {
        take(0, y);
        take(rgb.width - 1, y);
    }
    std::array<int, 3> median{};
    for (std::size_t c = 0; c < 3; ++c) {
        std::vector<std::uint8_t>& s = samples[c];
        std::nth_element(s.begin(), s.begin() + static_cast<std::ptrdiff_t>(s.size() / 2), s.end());
        median[c] = s[s.size() / 2];
    }
    return median;
}

// A mask thresholded at > 127 to 0 / 255.
Image binarised(const Image& m) {
    Image out(m.width, m.height, 1);
    for (std::size_t i = 0; i < m.data.size(); ++i)
        out.data[i] = m.data[i] > 127 ? 255 : 0;
    return out;
}

void check_coverage(const Image& mask, const std::string& what) {
    const std::size_t on =
        static_cast<std::size_t>(std::count(mask.data.begin(), mask.data.end(), 255));
    if (on == 0)
        throw InvalidArgument(what + ": the mask has no foreground pixel (no object to crop)");
    if (on == mask.data.size())
        throw InvalidArgument(what + ": every pixel is foreground (no background around the "
                                     "object to crop to; give a mask with --masks)");
}

} // namespace

Image background_mask(const Image& rgb, const BackgroundMaskSettings& settings) {
    if (rgb.channels != 3)
        throw InvalidArgument("background_mask: needs an RGB image");
    const std::array<int, 3> bg = border_median(rgb);
    Image mask(rgb.width, rgb.height, 1);
    for (int y = 0; y < rgb.height; ++y)
        for (int x = 0; x < rgb.width; ++x) {
            int d = 0;
            for (int c = 0; c < 3; ++c)
                d = std::max(d, std::abs(static_cast<int>(rgb.at(x, y, c)) -
                                         bg[static_cast<std::size_t>(c)]));
            mask.at(x, y) = d > settings.tolerance ? 255 : 0;
        }
    // Sensor noise and dust make specks that would stretch the crop box: keep the connected
    // pieces of at least min_piece of the largest one (an object may have several).
    cv::Mat view(mask.height, mask.width, CV_8UC1, mask.data.data()), labels, stats, centroids;
    const int count = cv::connectedComponentsWithStats(view, labels, stats, centroids, 8, CV_32S);
    int largest = 0;
    for (int k = 1; k < count; ++k)
        largest = std::max(largest, stats.at<int>(k, cv::CC_STAT_AREA));
    for (int y = 0; y < mask.height; ++y)
        for (int x = 0; x < mask.width; ++x) {
            const int k = labels.at<int>(y, x);
            if (k > 0 && stats.at<int>(k, cv::CC_STAT_AREA) < settings.min_piece * largest)
                mask.at(x, y) = 0;
        }
    return mask;
}

PhotoMask photo_mask(const Photo& photo, const std::string& image_path,
                     const std::string& mask_path, const BackgroundMaskSettings& settings) {
    PhotoMask out;
    std::string what = image_path;
    if (!mask_path.empty()) {
        const Image m = read_mask(mask_path);
        if (m.width != photo.rgb.width || m.height != photo.rgb.height)
            throw InvalidArgument(mask_path + ": the mask is " + std::to_string(m.width) + "x" +
                                  std::to_string(m.height) + ", its image " + image_path + " " +
                                  std::to_string(photo.rgb.width) + "x" +
                                  std::to_string(photo.rgb.height));
        out.mask = binarised(m);
        out.origin = MaskOrigin::file;
        what = mask_path;
    } else if (photo.alpha.width > 0) {
        out.mask = binarised(photo.alpha);
        out.origin = MaskOrigin::alpha;
        what = image_path + " (alpha channel)";
    } else {
        out.mask = background_mask(photo.rgb, settings);
        out.origin = MaskOrigin::background;
        what = image_path + " (background threshold)";
    }
    check_coverage(out.mask, what);
    return out;
}

} // namespace gcray::io
