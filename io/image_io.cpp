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

// Decodes a file's bytes with the given cv::imdecode flags, with messages that tell a missing,
// an empty and a corrupt file apart.
cv::Mat decode_bytes(const std::string& path, const std::string& bytes, int flags) {
    if (bytes.empty())
        throw InvalidArgument(path + ": empty file (0 bytes), not an image");
    const cv::Mat buffer(1, static_cast<int>(bytes.size()), CV_8UC1,
                         const_cast<char*>(bytes.data()));
    cv::Mat mat;
    try {
        mat = cv::imdecode(buffer, flags);
    } catch (const cv::Exception& e) {
        throw InvalidArgument(path + ": corrupt or unsupported image: " + e.what());
    }
    if (mat.empty())
        throw InvalidArgument(path + ": corrupt or unsupported image (not a decodable PNG/JPEG)");
    if (mat.rows <= 0 || mat.cols <= 0)
        throw InvalidArgument(path + ": image has zero size");
    return mat;
}

// Decodes the file as stored (IMREAD_UNCHANGED keeps channel count and depth, so they can be
// checked rather than silently converted) and checks the parts common to colour and mask reads.
cv::Mat decode(const std::string& path) {
    cv::Mat mat = decode_bytes(path, read_file_bytes(path), cv::IMREAD_UNCHANGED);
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

Photo read_photo(const std::string& path) {
    const std::string bytes = read_file_bytes(path);
    // As stored first, to see the depth and whether there is an alpha channel.
    const cv::Mat stored = decode_bytes(path, bytes, cv::IMREAD_UNCHANGED);
    if (stored.depth() != CV_8U && stored.depth() != CV_16U)
        throw InvalidArgument(path + ": not an 8- or 16-bit image");
    Photo photo;
    std::vector<std::string> notes;
    if (stored.depth() == CV_16U)
        notes.push_back("16-bit scaled to 8 bits");
    cv::Mat colour, alpha;
    if (stored.channels() == 4 || stored.channels() == 2) {
        // Files with alpha are PNGs, which carry no EXIF orientation for OpenCV to apply.
        std::vector<cv::Mat> planes;
        cv::split(stored, planes);
        alpha = planes.back();
        planes.pop_back();
        if (planes.size() == 1) {
            notes.push_back("grey replicated to RGB");
            cv::cvtColor(planes[0], colour, cv::COLOR_GRAY2RGB);
        } else {
            cv::Mat bgr;
            cv::merge(planes, bgr);
            cv::cvtColor(bgr, colour, cv::COLOR_BGR2RGB);
        }
    } else {
        if (stored.channels() == 1)
            notes.push_back("grey replicated to RGB");
        // IMREAD_COLOR applies the EXIF orientation; ANYDEPTH keeps 16 bits for the scaling below.
        const cv::Mat oriented = decode_bytes(path, bytes, cv::IMREAD_COLOR | cv::IMREAD_ANYDEPTH);
        cv::cvtColor(oriented, colour, cv::COLOR_BGR2RGB);
    }
    const auto to_8_bit = [](const cv::Mat& m) {
        if (m.depth() == CV_8U)
            return m;
        cv::Mat out;
        m.convertTo(out, CV_8U, 1.0 / 257.0);
        return out;
    };
    photo.rgb = from_mat(to_8_bit(colour));
    if (!alpha.empty())
        photo.alpha = from_mat(to_8_bit(alpha));
    for (const std::string& n : notes)
        photo.conversion += (photo.conversion.empty() ? "" : ", ") + n;
    return photo;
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
