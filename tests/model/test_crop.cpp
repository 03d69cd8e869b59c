// The one input path (model/data/crop.hpp): the box around a mask, the cropped camera (a world
// point projects to the same place in the crop as the resampled pixel it fell on), area
// resampling (a constant image stays constant; the mean is kept when downscaling by an integer
// factor), background beyond the image, and errors for empty masks and mismatched sizes.
#include "model/data/crop.hpp"
#include "runtime/error.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace {

using gcray::data::CropBox;
using gcray::data::CropSettings;
using gcray::data::ImageView;

TEST(Crop, BoxAroundTheMaskWithMargin) {
    const int W = 37, H = 29;
    std::vector<float> mask(W * H, 0.f);
    for (int y = 5; y <= 14; ++y) // rows 5..14 (10), columns 8..11 (4)
        for (int x = 8; x <= 11; ++x)
            mask[y * W + x] = 1.f;
    CropSettings s;
    s.margin = 0.2;
    const CropBox b = gcray::data::crop_box_from_mask({mask.data(), W, H, 1}, s);
    EXPECT_DOUBLE_EQ(b.side, 12.0);
    EXPECT_DOUBLE_EQ(b.x0 + b.side / 2, 10.0); // centre of [8, 12)
    EXPECT_DOUBLE_EQ(b.y0 + b.side / 2, 10.0); // centre of [5, 15)
    std::vector<float> empty(W * H, 0.3f);     // below the threshold
    EXPECT_THROW(gcray::data::crop_box_from_mask({empty.data(), W, H, 1}, s),
                 gcray::InvalidArgument);
}

TEST(Crop, CameraMovesWithTheCrop) {
    const gcray::geom::Camera cam = gcray::geom::Camera::look_at(
        {0.3, -2.5, 1.0}, {0.05, 0, 0.1}, {0, 0, 1}, 40 * M_PI / 180, 101, 77);
    const CropBox box{23.5, -4.0, 61.0};
    const gcray::geom::Camera c = gcray::data::crop_camera(cam, box, 64);
    EXPECT_EQ(c.width, 64);
    const double s = 64 / 61.0;
    for (const Eigen::Vector3d& x : {Eigen::Vector3d(0.1, 0.2, 0.3), Eigen::Vector3d(-0.4, 0, 0)}) {
        const Eigen::Vector2d p = cam.project(x), q = c.project(x);
        EXPECT_NEAR(q.x(), (p.x() - box.x0) * s, 1e-9);
        EXPECT_NEAR(q.y(), (p.y() - box.y0) * s, 1e-9);
    }
    EXPECT_TRUE(c.R.isApprox(cam.R));
}

TEST(Crop, AreaResampling) {
    const int W = 30, H = 20;
    std::vector<float> constant(W * H * 3, 0.6f);
    // A box inside the image: constant stays constant (pixel-centre samples never leave it).
    const std::vector<float> a =
        gcray::data::crop_image({constant.data(), W, H, 3}, {2.0, 1.0, 16.0}, 7);
    for (const float v : a)
        EXPECT_NEAR(v, 0.6f, 1e-6);
    // Downscaling a checkerboard by 2 on pixel boundaries averages each 2x2 cell.
    std::vector<float> checker(W * H);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x)
            checker[y * W + x] = static_cast<float>((x + y) % 2);
    const std::vector<float> b =
        gcray::data::crop_image({checker.data(), W, H, 1}, {4.0, 2.0, 16.0}, 8);
    for (const float v : b)
        EXPECT_NEAR(v, 0.5f, 1e-6);
    // Beyond the image is background.
    const std::vector<float> c =
        gcray::data::crop_image({constant.data(), W, H, 3}, {-100.0, -100.0, 50.0}, 5);
    for (const float v : c)
        EXPECT_EQ(v, 0.0f);
}

TEST(Crop, ViewWithAndWithoutMask) {
    const int W = 40, H = 30;
    std::vector<float> rgb(W * H * 3, 0.25f), mask(W * H, 0.f);
    mask[10 * W + 20] = 1.f;
    const gcray::geom::Camera cam =
        gcray::geom::Camera::look_at({0, -3, 0}, {0, 0, 0}, {0, 0, 1}, 45 * M_PI / 180, W, H);
    CropSettings s;
    s.out_size = 16;
    const auto v = gcray::data::crop_view({rgb.data(), W, H, 3}, {mask.data(), W, H, 1}, cam, s);
    EXPECT_EQ(v.rgb.size(), 16u * 16 * 3);
    EXPECT_EQ(v.mask.size(), 16u * 16);
    const auto centre = gcray::data::crop_view({rgb.data(), W, H, 3}, {}, cam, s);
    EXPECT_DOUBLE_EQ(centre.box.side, 30.0);
    EXPECT_DOUBLE_EQ(centre.box.x0, 5.0);
    EXPECT_TRUE(centre.mask.empty());
    gcray::geom::Camera wrong = cam;
    wrong.width = 41;
    EXPECT_THROW(gcray::data::crop_view({rgb.data(), W, H, 3}, {}, wrong, s),
                 gcray::InvalidArgument);
}

} // namespace
