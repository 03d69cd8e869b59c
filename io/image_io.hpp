// Images through OpenCV: 8-bit PNG/JPEG read as RGB (channel order R, G, B in memory) or as
// single-channel masks, and PNG written atomically. read_rgb and read_mask take pixels as stored
// (JPEG EXIF orientation is not applied, so the grid is the one a dataset's intrinsics refer to);
// read_photo, for users' photos, converts depth and channels and applies the orientation.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace gcray::io {

// An 8-bit image, row-major with interleaved channels: data[(y * width + x) * channels + c].
struct Image {
    int width = 0, height = 0;
    int channels = 0;               // 3 (R, G, B) or 1 (mask / grey)
    std::vector<std::uint8_t> data; // width * height * channels bytes

    Image() = default;
    // A zero-filled image; throws InvalidArgument for non-positive sizes or channels not 1 or 3.
    Image(int width, int height, int channels);

    std::uint8_t& at(int x, int y, int c = 0) { return data[index(x, y, c)]; }
    std::uint8_t at(int x, int y, int c = 0) const { return data[index(x, y, c)]; }
    // The same sample scaled to [0, 1] (byte / 255).
    float unit(int x, int y, int c = 0) const { return static_cast<float>(at(x, y, c)) / 255.0f; }

  private:
    size_t index(int x, int y, int c) const {
        return (static_cast<size_t>(y) * static_cast<size_t>(width) + static_cast<size_t>(x)) *
                   static_cast<size_t>(channels) +
               static_cast<size_t>(c);
    }
};

// All samples scaled to [0, 1] in the layout of Image::data.
std::vector<float> to_unit_float(const Image& image);

// An 8-bit colour PNG or JPEG as RGB. A 4-channel (RGBA) PNG is accepted and its alpha dropped.
// Throws InvalidArgument naming the file when it is missing, unreadable, empty, not a decodable
// image, not 8-bit, or has 1 or 2 channels (a grey image is not taken for a colour one).
Image read_rgb(const std::string& path);

// An 8-bit single-channel PNG or JPEG (a mask: 0 background, > 0 foreground by convention of the
// caller). Throws InvalidArgument naming the file for the failures of read_rgb and for any image
// with more than one channel.
Image read_mask(const std::string& path);

// A photo as `gcray reconstruct` takes it: any 8- or 16-bit PNG/JPEG, as a viewer shows it.
struct Photo {
    Image rgb;   // 3 channels (R, G, B)
    Image alpha; // 1 channel when the file has an alpha channel; empty (width 0) otherwise
    // How the stored pixels were converted, for the user's report ("16-bit scaled to 8 bits",
    // "grey replicated to RGB"); empty when they are used as stored.
    std::string conversion;
};

// Reads a photo: grey images are replicated to RGB, 16-bit ones scaled to 8 bits (v / 257), an
// alpha channel is kept apart, and a JPEG's EXIF orientation is applied (so the pixel grid, and
// the intrinsics gcray reports, are those of the upright image a viewer shows). Throws
// InvalidArgument naming the file when it is missing, empty, not a decodable image, or not 8- or
// 16-bit.
Photo read_photo(const std::string& path);

// Writes a 1- or 3-channel image as PNG (lossless) to `path`, which must end in ".png".
// Atomic: a failed write leaves no file (and an existing file unchanged). Throws InvalidArgument
// naming the file for an inconsistent image, a wrong extension, or a failed write.
void write_png(const std::string& path, const Image& image);

} // namespace gcray::io
