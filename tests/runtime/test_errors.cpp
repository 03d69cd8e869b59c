// OpenCL failures become ClError with the error name, the call text and file:line; tunable tables
// resolve the most specific device match.
#include "runtime/error.hpp"
#include "runtime/tunables.hpp"

#include <gtest/gtest.h>

using namespace gcray;

TEST(Errors, ClErrorNamesCodeCallAndLocation) {
    try {
        GCRAY_CL(clFinish(nullptr));
        FAIL() << "expected ClError";
    } catch (const ClError& e) {
        const std::string msg = e.what();
        EXPECT_EQ(e.code(), CL_INVALID_COMMAND_QUEUE);
        EXPECT_NE(msg.find("CL_INVALID_COMMAND_QUEUE"), std::string::npos) << msg;
        EXPECT_NE(msg.find("clFinish(nullptr)"), std::string::npos) << msg;
        EXPECT_NE(msg.find("test_errors.cpp:"), std::string::npos) << msg;
    }
}

TEST(Errors, ErrorNamesCoverCommonCodes) {
    EXPECT_STREQ(cl_error_name(CL_SUCCESS), "CL_SUCCESS");
    EXPECT_STREQ(cl_error_name(CL_OUT_OF_RESOURCES), "CL_OUT_OF_RESOURCES");
    EXPECT_STREQ(cl_error_name(CL_INVALID_KERNEL_ARGS), "CL_INVALID_KERNEL_ARGS");
    EXPECT_STREQ(cl_error_name(-12345), "CL_UNKNOWN_ERROR");
}

namespace {
struct P {
    int tile;
};
DeviceInfo fake(const std::string& platform, const std::string& vendor, const std::string& name) {
    DeviceInfo d;
    d.platform_name = platform;
    d.vendor = vendor;
    d.name = name;
    return d;
}
} // namespace

TEST(Tunables, MostSpecificRowWins) {
    const DeviceInfo pocl = fake("Portable Computing Language", "GenuineIntel",
                                 "pthread-skylake-avx512-Intel(R) Xeon(R)");
    const DeviceInfo h100 = fake("NVIDIA CUDA", "NVIDIA Corporation", "NVIDIA H100 80GB HBM3");
    const DeviceInfo amd =
        fake("AMD Accelerated Parallel Processing", "Advanced Micro Devices", "gfx90a");
    EXPECT_EQ(vendor_family(pocl), "pocl");
    EXPECT_EQ(vendor_family(h100), "nvidia");
    EXPECT_EQ(vendor_family(amd), "amd");
    auto pick = [](const DeviceInfo& d) {
        return lookup_defaults<P>(d,
                                  {{"pocl", "", "", {1}},
                                   {"pocl", "avx512", "", {2}},
                                   {"nvidia", "", "", {3}},
                                   {"nvidia", "", "H100", {4}}},
                                  P{0})
            .tile;
    };
    EXPECT_EQ(pick(pocl), 2);
    EXPECT_EQ(pick(fake("Portable Computing Language", "x", "pthread-haswell")), 1);
    EXPECT_EQ(pick(h100), 4);
    EXPECT_EQ(pick(fake("NVIDIA CUDA", "NVIDIA Corporation", "NVIDIA A100")), 3);
    EXPECT_EQ(pick(amd), 0);
}

TEST(Tunables, RowGroupSizeCoversTheRowUpToTheCap) {
    EXPECT_EQ(row_group_size(1, 8, 1000), 1);   // CPU: one work-item per row
    EXPECT_EQ(row_group_size(16, 4, 1000), 16); // small caps are used as given
    EXPECT_EQ(row_group_size(256, 4, 1), 32);   // at least 32 on GPUs
    EXPECT_EQ(row_group_size(256, 4, 129), 64); // 33 vectors -> 64
    EXPECT_EQ(row_group_size(256, 4, 768), 256);
    EXPECT_EQ(row_group_size(128, 4, 100000), 128);
}

TEST(Tunables, DefinesFormatsNameValuePairs) {
    Defines d;
    d.set("TILE_M", 8).set("NEG", -3).flag("USE_LOCAL");
    ASSERT_EQ(d.list().size(), 3u);
    EXPECT_EQ(d.list()[0], "-DTILE_M=8");
    EXPECT_EQ(d.list()[1], "-DNEG=-3");
    EXPECT_EQ(d.list()[2], "-DUSE_LOCAL");
}
