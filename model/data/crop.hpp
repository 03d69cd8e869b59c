// The one input path (DESIGN.md section 7): every image the network sees, in training, evaluation
// and `gcray reconstruct`, is cut by these functions: a square around the object's mask (with a
// margin) resampled to out_size x out_size with an area filter, and the camera's intrinsics moved
// to that crop. The model therefore never sees an image prepared differently from a user's.
//
// Pixel conventions are those of geom::Camera: pixel (i, j) covers [i, i + 1) x [j, j + 1), so a
// crop box of side `side` at (x0, y0) maps source pixel coordinate u to (u - x0) * out / side.
// The box may extend past the image; what lies outside is background (rgb 0, mask 0), as in the
// renders (black background).
#pragma once

#include "model/geometry/camera.hpp"

#include <vector>

namespace gcray::data {

struct CropSettings {
    int out_size = 64;      // the square crop's side in pixels (the model's image_size)
    double margin = 0.15;   // the square's side is (1 + margin) times the mask box's longer side
    double threshold = 0.5; // mask values above this are foreground
};

// A square box in source pixel coordinates.
struct CropBox {
    double x0 = 0, y0 = 0, side = 0;
};

// Float images, row-major, channels interleaved: data[(y * width + x) * channels + c].
struct ImageView {
    const float* data = nullptr;
    int width = 0, height = 0, channels = 0;
};

// The square around the foreground of `mask` (1 channel): centred on the mask's bounding box,
// side (1 + margin) * its longer side (at least 1 pixel). Throws InvalidArgument when the mask has
// no foreground pixel (the message says so; callers name the file).
CropBox crop_box_from_mask(const ImageView& mask, const CropSettings& settings);
// The largest centred square of a width x height image: the box for images without a mask.
CropBox centre_square(int width, int height);

// The camera whose image is the crop: K' = diag(s, s, 1) [1 0 -x0; 0 1 -y0; 0 0 1] K with
// s = out_size / side, size out_size x out_size; R and t unchanged.
geom::Camera crop_camera(const geom::Camera& camera, const CropBox& box, int out_size);

// The crop of an image (any channel count) resampled to out_size^2: each output pixel is the
// mean of n x n bilinear samples spread over its footprint, n = ceil(side / out_size), so a
// downscale averages every source pixel it covers (no aliasing) and an upscale interpolates.
std::vector<float> crop_image(const ImageView& image, const CropBox& box, int out_size);

struct CroppedView {
    CropBox box;
    geom::Camera camera;     // crop_camera of the input camera
    std::vector<float> rgb;  // [out, out, 3] in the input's range
    std::vector<float> mask; // [out, out] (empty when no mask was given)
};

// The whole path for one view: box from the mask (centre_square when mask.data is null), the
// crop of rgb and mask, the cropped camera. The camera's size must be the image's.
CroppedView crop_view(const ImageView& rgb, const ImageView& mask, const geom::Camera& camera,
                      const CropSettings& settings);

} // namespace gcray::data
