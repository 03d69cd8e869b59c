// The one input path (model/data/crop.hpp) for images on disk: a view of a scene folder read as
// 8-bit RGB with its mask (masks/<image name> beside images/, when present), cropped around the
// mask's box and resampled to the model's size; without a mask, the centred square. This is what
// the model's pose source (model/infer/model_pose_source.hpp) is given in `gcray eval` and
// `gcray reconstruct`.
#pragma once

#include "model/data/crop.hpp"
#include "model/infer/model_pose_source.hpp"

#include <string>

namespace gcray::io {

// The mask file of an image "<scene>/images/NAME": "<scene>/masks/NAME".
std::string mask_path_for(const std::string& image_path);

// One view: throws InvalidArgument naming the file when it cannot be read, the mask's size
// differs from the image's, or the mask is empty.
infer::PreparedView prepare_view_file(const std::string& image_path,
                                      const data::CropSettings& settings);

// A ViewPreparer over EvalScene::images.
infer::ViewPreparer file_view_preparer(const data::CropSettings& settings);

} // namespace gcray::io
