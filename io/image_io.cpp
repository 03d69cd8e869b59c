// Image reads through cv::imdecode of the file's bytes (so a missing file, an unreadable one and
// a corrupt one give different messages) and PNG writes through cv::imencode + an atomic rename.
#include "io/image_io.hpp"

#include "io/atomic_file.hpp"
#include "runtime/error.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cctype>
#include <cstring>

namespace gcray::io {

Image::Image(int w, int h, int c) : width(w), height(h), channels(c) {
    if (w <= 0 || h <= 0)
        throw InvalidArgument("Image: size " + std::to_string(w) + "x" + std::to_string(h) +
                              " is not positive");
    if (c != 1 && c != 3)
        throw InvalidArgument("Image: " + std::to_string(c) + " channels (need 1 or 3)");
    data.assign(static_cast<size_t>(w) * static_cast<size_t>(h) * static_cast<size_t>(c), 0);
}

std::vector<float> to_unit_float(const Image& image) {
    std::vector<float> out(image.data.size());
    std::transform(image.data.begin(), image.data.end(), out.begin(),
                   [](std::uint8_t v) { return static_cast<float>(v) / 255.0f; });
    return out;
}

namespace {

// Decodes the file as stored (IMREAD_UNCHANGED keeps channel count and depth, so they can be
// checked rather than silently converted) and checks the parts common to colour and mask reads.
cv::Mat decode(const std::string& path) {
    const std::string bytes = read_file_bytes(path);
    if (bytes.empty())
        throw InvalidArgument(path + ": empty file (0 bytes), not an image");
    const cv::Mat buffer(1, static_cast<int>(bytes.size()), CV_8UC1,
                         const_cast<char*>(bytes.data()));
    cv::Mat mat;
    try {
        mat = cv::imdecode(buffer, cv::IMREAD_UNCHANGED);
    } catch (const cv::Exception& e) {
        throw InvalidArgument(path + ": corrupt or unsupported image: " + e.what());
    }
    if (mat.empty())
        throw InvalidArgument(path + ": corrupt or unsupported image (not a decodable PNG/JPEG)");
    if (mat.rows <= 0 || mat.cols <= 0)
        throw InvalidArgument(path + ": image has zero size");
    if (mat.depth() != CV_8U)
        throw InvalidArgument(path + ": not an 8-bit image (only 8 bits per channel are read)");
    return mat;
}

Image from_mat(const cv::Mat& mat) {
    Image image(mat.cols, mat.rows, mat.channels());
    const size_t row_bytes = static_cast<size_t>(mat.cols) * static_cast<size_t>(mat.channels());
    for (int y = 0; y < mat.rows; ++y)
        std::memcpy(image.data.data() + static_cast<size_t>(y) * row_bytes, mat.ptr(y), row_bytes);
    return image;
}

bool ends_with_png(const std::string& path) {
    if (path.size() < 4)
        return false;
    std::string ext = path.substr(path.size() - 4);
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char ch) { return static_cast<char>(std::tolower(ch)); });
    return ext == ".png";
}

} // namespace

Image read_rgb(const std::string& path) {
    const cv::Mat mat = decode(path);
    cv::Mat rgb;
    switch (mat.channels()) {
    case 3:
        cv::cvtColor(mat, rgb, cv::COLOR_BGR2RGB);
        break;
    case 4:
        cv::cvtColor(mat, rgb, cv::COLOR_BGRA2RGB);
        break;
    default:
        throw InvalidArgument(path + ": image has " + std::to_string(mat.channels()) +
                              " channel(s), expected a colour (RGB) image");
    }
    return from_mat(rgb);
}

Image read_mask(const std::string& path) {
    const cv::Mat mat = decode(path);
    if (mat.channels() != 1)
        throw InvalidArgument(path + ": mask has " + std::to_string(mat.channels()) +
                              " channels, expected a single-channel image");
    return from_mat(mat);
}

void write_png(const std::string& path, const Image& image) {
    if (!ends_with_png(path))
        throw InvalidArgument(path + ": write_png needs a file name ending in .png");
    if (image.width <= 0 || image.height <= 0)
        throw InvalidArgument(path + ": image size " + std::to_string(image.width) + "x" +
                              std::to_string(image.height) + " is not positive");
    if (image.channels != 1 && image.channels != 3)
        throw InvalidArgument(path + ": image has " + std::to_string(image.channels) +
                              " channels, PNG writes take 1 or 3");
    const size_t expected = static_cast<size_t>(image.width) * static_cast<size_t>(image.height) *
                            static_cast<size_t>(image.channels);
    if (image.data.size() != expected)
        throw InvalidArgument(path + ": image data has " + std::to_string(image.data.size()) +
                              " bytes, its size needs " + std::to_string(expected));

    const cv::Mat view(image.height, image.width, CV_8UC(image.channels),
                       const_cast<std::uint8_t*>(image.data.data()));
    // A fresh matrix for the BGR copy: converting into `view` would swap the caller's bytes.
    cv::Mat stored;
    if (image.channels == 3)
        cv::cvtColor(view, stored, cv::COLOR_RGB2BGR); // OpenCV encoders take BGR
    else
        stored = view;
    std::vector<uchar> png;
    bool ok = false;
    try {
        ok = cv::imencode(".png", stored, png);
    } catch (const cv::Exception& e) {
        throw InvalidArgument(path + ": PNG encoding failed: " + e.what());
    }
    if (!ok)
        throw InvalidArgument(path + ": PNG encoding failed");
    write_file_atomic(path, std::string(png.begin(), png.end()));
}

} // namespace gcray::io
