// Photos as `gcray reconstruct` reads them (io/image_io.hpp read_photo, io/photo_masks.hpp):
// grey, 16-bit, RGBA and EXIF-rotated files are converted the way a viewer shows them and say so;
// masks come from a file, the alpha channel or the background rule, and masks that leave nothing
// to crop (empty, all foreground, the wrong size) are refused naming the file.
#include "io/image_io.hpp"
#include "io/photo_masks.hpp"

#include "io_test_support.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cstdint>
#include <string>
#include <vector>

using gcray::io::Image;
using gcray::io::MaskOrigin;
using gcray::io::Photo;
using gcray::io::photo_mask;
using gcray::io::read_photo;
using gcray::io::testing::expect_invalid;
using gcray::io::testing::ScratchDir;
using gcray::io::testing::write_text;

namespace {

// A w x h BGR picture on a flat grey backdrop (90, 90, 90) with a coloured rectangle.
cv::Mat object_on_backdrop(int w, int h, cv::Rect object) {
    cv::Mat m(h, w, CV_8UC3, cv::Scalar(90, 90, 90));
    m(object).setTo(cv::Scalar(20, 160, 230));
    return m;
}

// A JPEG of `bgr` with an EXIF APP1 segment (big-endian TIFF, one IFD entry: Orientation =
// `orientation`) inserted after the SOI marker, the way cameras store it.
std::string jpeg_with_orientation(const cv::Mat& bgr, int orientation) {
    std::vector<uchar> jpeg;
    EXPECT_TRUE(cv::imencode(".jpg", bgr, jpeg, {cv::IMWRITE_JPEG_QUALITY, 100}));
    const std::vector<std::uint8_t> app1 = {0xFF, 0xE1,
                                            0x00, 0x22,
                                            'E',  'x',
                                            'i',  'f',
                                            0,    0, // marker, length 34, "Exif"
                                            'M',  'M',
                                            0x00, 0x2A,
                                            0x00, 0x00,
                                            0x00, 0x08, // TIFF header, IFD at 8
                                            0x00, 0x01, // one entry
                                            0x01, 0x12,
                                            0x00, 0x03,
                                            0x00, 0x00,
                                            0x00, 0x01, // Orientation, SHORT, 1
                                            0x00, static_cast<std::uint8_t>(orientation),
                                            0x00, 0x00, // its value
                                            0x00, 0x00,
                                            0x00, 0x00}; // no next IFD
    std::string bytes(jpeg.begin(), jpeg.begin() + 2);
    bytes.append(app1.begin(), app1.end());
    bytes.append(jpeg.begin() + 2, jpeg.end());
    return bytes;
}

Image mask_of(int w, int h, cv::Rect on) {
    Image m(w, h, 1);
    for (int y = on.y; y < on.y + on.height; ++y)
        for (int x = on.x; x < on.x + on.width; ++x)
            m.at(x, y) = 255;
    return m;
}

} // namespace

TEST(PhotoIo, ColourPngIsReadAsStored) {
    ScratchDir dir;
    ASSERT_TRUE(cv::imwrite(dir.file("a.png"), object_on_backdrop(9, 7, {2, 2, 3, 3})));
    const Photo p = read_photo(dir.file("a.png"));
    EXPECT_EQ(p.rgb.width, 9);
    EXPECT_EQ(p.rgb.height, 7);
    EXPECT_EQ(p.rgb.at(3, 3, 0), 230); // stored BGR, read RGB
    EXPECT_EQ(p.alpha.width, 0);
    EXPECT_EQ(p.conversion, "");
}

TEST(PhotoIo, GreyIsReplicatedAndSaysSo) {
    ScratchDir dir;
    cv::Mat grey(4, 5, CV_8UC1, cv::Scalar(77));
    ASSERT_TRUE(cv::imwrite(dir.file("g.png"), grey));
    const Photo p = read_photo(dir.file("g.png"));
    ASSERT_EQ(p.rgb.channels, 3);
    for (int c = 0; c < 3; ++c)
        EXPECT_EQ(p.rgb.at(4, 3, c), 77);
    EXPECT_NE(p.conversion.find("grey"), std::string::npos);
}

TEST(PhotoIo, SixteenBitIsScaledToEight) {
    ScratchDir dir;
    cv::Mat deep(3, 3, CV_16UC3, cv::Scalar(257 * 10, 257 * 20, 257 * 200));
    ASSERT_TRUE(cv::imwrite(dir.file("d.png"), deep));
    const Photo p = read_photo(dir.file("d.png"));
    EXPECT_EQ(p.rgb.at(1, 1, 0), 200);
    EXPECT_EQ(p.rgb.at(1, 1, 2), 10);
    EXPECT_NE(p.conversion.find("16-bit"), std::string::npos);
}

TEST(PhotoIo, AlphaIsKeptApartAndBecomesTheMask) {
    ScratchDir dir;
    cv::Mat bgra(6, 8, CV_8UC4, cv::Scalar(50, 60, 70, 0));
    bgra(cv::Rect(2, 1, 3, 2)).setTo(cv::Scalar(50, 60, 70, 255));
    ASSERT_TRUE(cv::imwrite(dir.file("a.png"), bgra));
    const Photo p = read_photo(dir.file("a.png"));
    ASSERT_EQ(p.alpha.width, 8);
    EXPECT_EQ(p.alpha.at(3, 2), 255);
    EXPECT_EQ(p.alpha.at(0, 0), 0);
    EXPECT_EQ(p.rgb.at(0, 0, 0), 70);
    const auto m = photo_mask(p, dir.file("a.png"), "");
    EXPECT_EQ(m.origin, MaskOrigin::alpha);
    EXPECT_EQ(m.mask.at(2, 1), 255);
    EXPECT_EQ(m.mask.at(5, 1), 0);
}

TEST(PhotoIo, ExifOrientationIsApplied) {
    ScratchDir dir;
    // 12 wide, 6 high, a mark in the top-left corner; orientation 6 = rotate 90 degrees clockwise
    // to display, so the upright photo is 6 wide, 12 high with the mark top-right.
    cv::Mat bgr(6, 12, CV_8UC3, cv::Scalar(0, 0, 0));
    bgr(cv::Rect(0, 0, 3, 3)).setTo(cv::Scalar(255, 255, 255));
    write_text(dir.file("r.jpg"), jpeg_with_orientation(bgr, 6));
    const Photo p = read_photo(dir.file("r.jpg"));
    EXPECT_EQ(p.rgb.width, 6);
    EXPECT_EQ(p.rgb.height, 12);
    EXPECT_GT(p.rgb.at(5, 0, 0), 200);
    EXPECT_LT(p.rgb.at(0, 0, 0), 50);
    // The dataset reader keeps the stored grid (its cameras refer to it).
    const Image stored = gcray::io::read_rgb(dir.file("r.jpg"));
    EXPECT_EQ(stored.width, 12);
}

TEST(PhotoIo, BadFilesNameTheFile) {
    ScratchDir dir;
    write_text(dir.file("empty.png"), "");
    write_text(dir.file("junk.jpg"), "not an image at all");
    expect_invalid([&] { read_photo(dir.file("none.png")); }, {dir.file("none.png"), "no such"});
    expect_invalid([&] { read_photo(dir.file("empty.png")); }, {dir.file("empty.png"), "empty"});
    expect_invalid([&] { read_photo(dir.file("junk.jpg")); }, {dir.file("junk.jpg"), "corrupt"});
    cv::Mat f(3, 3, CV_32FC1, cv::Scalar(0.5));
    ASSERT_TRUE(cv::imwrite(dir.file("f.tiff"), f));
    expect_invalid([&] { read_photo(dir.file("f.tiff")); }, {dir.file("f.tiff"), "8- or 16-bit"});
}

TEST(PhotoMasks, BackgroundRuleFindsTheObjectAndDropsSpecks) {
    cv::Mat bgr = object_on_backdrop(40, 30, {10, 8, 12, 9});
    bgr.at<cv::Vec3b>(27, 37) = cv::Vec3b(255, 255, 255); // a speck of dust
    Image rgb(40, 30, 3);
    for (int y = 0; y < 30; ++y)
        for (int x = 0; x < 40; ++x)
            for (int c = 0; c < 3; ++c)
                rgb.at(x, y, c) = bgr.at<cv::Vec3b>(y, x)[2 - c];
    const Image m = gcray::io::background_mask(rgb);
    int on = 0;
    for (int y = 0; y < 30; ++y)
        for (int x = 0; x < 40; ++x) {
            const bool inside = x >= 10 && x < 22 && y >= 8 && y < 17;
            EXPECT_EQ(m.at(x, y), inside ? 255 : 0) << x << "," << y;
            on += m.at(x, y) ? 1 : 0;
        }
    EXPECT_EQ(on, 12 * 9);
}

TEST(PhotoMasks, FileMaskWinsAndIsChecked) {
    ScratchDir dir;
    ASSERT_TRUE(cv::imwrite(dir.file("p.png"), object_on_backdrop(20, 10, {5, 2, 4, 4})));
    const Photo p = read_photo(dir.file("p.png"));
    gcray::io::write_png(dir.file("m.png"), mask_of(20, 10, {1, 1, 2, 2}));
    const auto m = photo_mask(p, dir.file("p.png"), dir.file("m.png"));
    EXPECT_EQ(m.origin, MaskOrigin::file);
    EXPECT_EQ(m.mask.at(1, 1), 255);
    EXPECT_EQ(m.mask.at(6, 3), 0); // the file's mask, not the background rule's

    gcray::io::write_png(dir.file("small.png"), mask_of(10, 10, {1, 1, 2, 2}));
    expect_invalid([&] { photo_mask(p, dir.file("p.png"), dir.file("small.png")); },
                   {dir.file("small.png"), "10x10", "20x10"});
    gcray::io::write_png(dir.file("empty.png"), Image(20, 10, 1));
    expect_invalid([&] { photo_mask(p, dir.file("p.png"), dir.file("empty.png")); },
                   {dir.file("empty.png"), "no foreground"});
    gcray::io::write_png(dir.file("full.png"), mask_of(20, 10, {0, 0, 20, 10}));
    expect_invalid([&] { photo_mask(p, dir.file("p.png"), dir.file("full.png")); },
                   {dir.file("full.png"), "every pixel is foreground"});
    expect_invalid([&] { photo_mask(p, dir.file("p.png"), dir.file("none.png")); },
                   {dir.file("none.png")});
}

TEST(PhotoMasks, PlainPhotoWithoutObjectIsRefused) {
    ScratchDir dir;
    ASSERT_TRUE(cv::imwrite(dir.file("flat.png"), cv::Mat(8, 8, CV_8UC3, cv::Scalar(9, 9, 9))));
    const Photo p = read_photo(dir.file("flat.png"));
    expect_invalid([&] { photo_mask(p, dir.file("flat.png"), ""); },
                   {dir.file("flat.png"), "background threshold", "no foreground"});
}
