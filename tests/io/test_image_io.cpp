// Image reads and writes: exact PNG round trips, RGB channel order in memory (OpenCV stores BGR),
// JPEG decoding, masks, and a clear error naming the file for every kind of bad input; writes
// leave no temporary files and nothing at all when they fail.
#include "io/image_io.hpp"

#include "io_test_support.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <random>

using gcray::io::Image;
using gcray::io::read_mask;
using gcray::io::read_rgb;
using gcray::io::write_png;
using gcray::io::testing::expect_invalid;
using gcray::io::testing::read_text;
using gcray::io::testing::ScratchDir;
using gcray::io::testing::write_text;

namespace {

Image random_image(int w, int h, int channels, unsigned seed) {
    std::mt19937 rng(seed);
    Image image(w, h, channels);
    for (auto& v : image.data)
        v = static_cast<std::uint8_t>(rng() & 0xff);
    return image;
}

} // namespace

TEST(ImageIo, RgbPngRoundTripIsExact) {
    ScratchDir dir;
    const Image image = random_image(7, 5, 3, 1); // odd sizes: no row padding assumptions
    const std::vector<std::uint8_t> before = image.data;
    write_png(dir.file("a.png"), image);
    EXPECT_EQ(image.data, before); // the RGB -> BGR conversion works on a copy
    const Image back = read_rgb(dir.file("a.png"));
    EXPECT_EQ(back.width, 7);
    EXPECT_EQ(back.height, 5);
    EXPECT_EQ(back.channels, 3);
    EXPECT_EQ(back.data, image.data);
    EXPECT_EQ(dir.entries(), std::vector<std::string>{"a.png"}); // no temporary file left
}

TEST(ImageIo, MaskPngRoundTripIsExact) {
    ScratchDir dir;
    const Image mask = random_image(4, 9, 1, 2);
    write_png(dir.file("m.png"), mask);
    const Image back = read_mask(dir.file("m.png"));
    EXPECT_EQ(back.channels, 1);
    EXPECT_EQ(back.width, 4);
    EXPECT_EQ(back.height, 9);
    EXPECT_EQ(back.data, mask.data);
}

TEST(ImageIo, MemoryIsRgbWhileOpenCvFilesAreBgr) {
    ScratchDir dir;
    // A file OpenCV writes from a BGR matrix holding pure red at (0,0) and pure blue at (1,0).
    cv::Mat bgr(1, 2, CV_8UC3);
    bgr.at<cv::Vec3b>(0, 0) = {0, 0, 255};
    bgr.at<cv::Vec3b>(0, 1) = {255, 0, 0};
    ASSERT_TRUE(cv::imwrite(dir.file("rb.png"), bgr));
    const Image image = read_rgb(dir.file("rb.png"));
    EXPECT_EQ(image.at(0, 0, 0), 255); // red first
    EXPECT_EQ(image.at(0, 0, 2), 0);
    EXPECT_EQ(image.at(1, 0, 0), 0);
    EXPECT_EQ(image.at(1, 0, 2), 255);
    EXPECT_FLOAT_EQ(image.unit(0, 0, 0), 1.0f);
    EXPECT_FLOAT_EQ(image.unit(0, 0, 1), 0.0f);

    // And our writer stores it so OpenCV sees BGR again.
    write_png(dir.file("back.png"), image);
    const cv::Mat reread = cv::imread(dir.file("back.png"), cv::IMREAD_UNCHANGED);
    EXPECT_EQ(reread.at<cv::Vec3b>(0, 0), cv::Vec3b(0, 0, 255));
    EXPECT_EQ(reread.at<cv::Vec3b>(0, 1), cv::Vec3b(255, 0, 0));
}

TEST(ImageIo, ReadsJpegWithinCompressionError) {
    ScratchDir dir;
    cv::Mat bgr(16, 24, CV_8UC3, cv::Scalar(50, 100, 200)); // B, G, R
    ASSERT_TRUE(cv::imwrite(dir.file("c.jpg"), bgr, {cv::IMWRITE_JPEG_QUALITY, 95}));
    const Image image = read_rgb(dir.file("c.jpg"));
    ASSERT_EQ(image.width, 24);
    ASSERT_EQ(image.height, 16);
    // A flat colour survives JPEG within a few levels (chroma subsampling and rounding).
    for (int y = 0; y < image.height; ++y)
        for (int x = 0; x < image.width; ++x) {
            EXPECT_NEAR(image.at(x, y, 0), 200, 3);
            EXPECT_NEAR(image.at(x, y, 1), 100, 3);
            EXPECT_NEAR(image.at(x, y, 2), 50, 3);
        }
}

TEST(ImageIo, RgbaDropsAlpha) {
    ScratchDir dir;
    cv::Mat bgra(2, 2, CV_8UC4, cv::Scalar(10, 20, 30, 7));
    ASSERT_TRUE(cv::imwrite(dir.file("a.png"), bgra));
    const Image image = read_rgb(dir.file("a.png"));
    EXPECT_EQ(image.channels, 3);
    EXPECT_EQ(image.at(1, 1, 0), 30);
    EXPECT_EQ(image.at(1, 1, 1), 20);
    EXPECT_EQ(image.at(1, 1, 2), 10);
}

TEST(ImageIo, UnitFloatScalesBytes) {
    Image image(2, 1, 1);
    image.data = {0, 255};
    const std::vector<float> f = gcray::io::to_unit_float(image);
    ASSERT_EQ(f.size(), 2u);
    EXPECT_EQ(f[0], 0.0f);
    EXPECT_EQ(f[1], 1.0f);
}

TEST(ImageIo, WrongChannelCountNamesTheFile) {
    ScratchDir dir;
    write_png(dir.file("grey.png"), random_image(3, 3, 1, 3));
    write_png(dir.file("rgb.png"), random_image(3, 3, 3, 4));
    expect_invalid([&] { read_rgb(dir.file("grey.png")); }, {dir.file("grey.png"), "1 channel"});
    expect_invalid([&] { read_mask(dir.file("rgb.png")); },
                   {dir.file("rgb.png"), "3 channels", "single-channel"});
}

TEST(ImageIo, SixteenBitIsRejected) {
    ScratchDir dir;
    cv::Mat deep(3, 3, CV_16UC1, cv::Scalar(1000));
    ASSERT_TRUE(cv::imwrite(dir.file("deep.png"), deep));
    expect_invalid([&] { read_mask(dir.file("deep.png")); }, {dir.file("deep.png"), "8-bit"});
}

TEST(ImageIo, MissingEmptyAndCorruptFilesNameTheFile) {
    ScratchDir dir;
    expect_invalid([&] { read_rgb(dir.file("none.png")); }, {dir.file("none.png"), "no such file"});
    write_text(dir.file("empty.png"), "");
    expect_invalid([&] { read_rgb(dir.file("empty.png")); }, {dir.file("empty.png"), "empty"});
    write_text(dir.file("text.png"), "this is not an image");
    expect_invalid([&] { read_rgb(dir.file("text.png")); }, {dir.file("text.png"), "corrupt"});
    // A real PNG cut in half: the header is fine, the pixel data is not.
    write_png(dir.file("full.png"), random_image(32, 32, 3, 5));
    const std::string bytes = read_text(dir.file("full.png"));
    write_text(dir.file("cut.png"), bytes.substr(0, bytes.size() / 2));
    expect_invalid([&] { read_rgb(dir.file("cut.png")); }, {dir.file("cut.png"), "corrupt"});
    expect_invalid([&] { read_rgb(dir.str()); }, {dir.str(), "not a regular file"});
}

TEST(ImageIo, BadWritesThrowAndLeaveNothing) {
    ScratchDir dir;
    expect_invalid([&] { write_png(dir.file("a.jpg"), random_image(2, 2, 3, 6)); },
                   {dir.file("a.jpg"), ".png"});
    Image wrong = random_image(2, 2, 3, 7);
    wrong.data.pop_back();
    expect_invalid([&] { write_png(dir.file("short.png"), wrong); },
                   {dir.file("short.png"), "bytes"});
    Image empty;
    expect_invalid([&] { write_png(dir.file("empty.png"), empty); },
                   {dir.file("empty.png"), "not positive"});
    expect_invalid([&] { write_png(dir.file("no/such/folder/a.png"), random_image(2, 2, 1, 8)); },
                   {"no/such/folder/a.png", "does not exist"});
    EXPECT_TRUE(dir.entries().empty());
    expect_invalid([] { Image(0, 3, 3); }, {"not positive"});
    expect_invalid([] { Image(2, 3, 2); }, {"2 channels"});
}

TEST(ImageIo, OverwriteReplacesTheWholeFile) {
    ScratchDir dir;
    write_png(dir.file("a.png"), random_image(64, 64, 3, 9));
    const Image small = random_image(2, 3, 3, 10);
    write_png(dir.file("a.png"), small);
    EXPECT_EQ(read_rgb(dir.file("a.png")).data, small.data);
    EXPECT_EQ(dir.entries(), std::vector<std::string>{"a.png"});
}
