// The object's mask of a photo for `gcray reconstruct` (DESIGN.md section 8): the user's mask file
// when one is given, else the photo's alpha channel, else the pixels that differ from the
// background colour (the median colour of the image border, for photos on a plain backdrop). The
// crop of the one input path (model/data/crop.hpp) is cut around this mask, so a mask with no
// object or no background is refused here, naming the file.
#pragma once

#include "io/image_io.hpp"

#include <string>

namespace gcray::io {

enum class MaskOrigin { file, alpha, background };
const char* mask_origin_name(MaskOrigin origin); // "file", "alpha", "background"

struct BackgroundMaskSettings {
    // A pixel is foreground when one of its channels differs from the border's median colour by
    // more than this (0..255).
    int tolerance = 24;
    // Connected pieces smaller than this share of the largest piece are dropped (specks).
    double min_piece = 0.05;
};

struct PhotoMask {
    Image mask; // 1 channel, the photo's size: 255 foreground, 0 background
    MaskOrigin origin = MaskOrigin::background;
};

// The background rule alone: 255 where a pixel differs from the median colour of the image's
// outermost rows and columns by more than `tolerance` in some channel, in a connected piece of at
// least min_piece of the largest such piece.
Image background_mask(const Image& rgb, const BackgroundMaskSettings& settings = {});

// The mask of `photo` (read from image_path): mask_path when it is not empty (a 1-channel 8-bit
// image, > 127 foreground), else the alpha channel (> 127), else background_mask. Throws
// InvalidArgument naming the mask file (or the image, for alpha and background) when the mask's
// size differs from the photo's, it has no foreground pixel, or every pixel is foreground (no
// background to crop around).
PhotoMask photo_mask(const Photo& photo, const std::string& image_path,
                     const std::string& mask_path, const BackgroundMaskSettings& settings = {});

} // namespace gcray::io
