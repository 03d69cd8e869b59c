// Device listing and selection rules, and the error for a selector that matches nothing.
#include "runtime/device.hpp"
#include "runtime/error.hpp"

#include <gtest/gtest.h>

#include <cstdlib>

using namespace gcray;

TEST(Devices, ListsAtLeastOneDeviceWithSaneLimits) {
    const auto devices = list_devices();
    ASSERT_FALSE(devices.empty()) << "no OpenCL device: install pocl-opencl-icd";
    for (std::size_t i = 0; i < devices.size(); ++i) {
        const DeviceInfo& d = devices[i];
        EXPECT_EQ(d.index, static_cast<int>(i));
        EXPECT_FALSE(d.name.empty());
        EXPECT_GT(d.compute_units, 0u);
        EXPECT_GE(d.max_work_group_size, 64u) << d.summary();
        EXPECT_GT(d.global_mem_bytes, 0u);
        EXPECT_GT(d.base_addr_align_bytes, 0u);
        EXPECT_NE(d.summary().find(d.name), std::string::npos);
    }
}

TEST(Devices, SelectsByIndexAndByNameSubstring) {
    const auto devices = list_devices();
    ASSERT_FALSE(devices.empty());
    const DeviceInfo last = devices.back();
    EXPECT_EQ(select_device(std::to_string(last.index)).device, last.device);
    // A case-changed substring of the device name finds it too.
    std::string part = last.name.substr(0, std::min<std::size_t>(6, last.name.size()));
    for (char& c : part)
        c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    EXPECT_EQ(select_device(part).name.substr(0, 6), last.name.substr(0, 6));
}

TEST(Devices, UnknownSelectorThrowsDeviceErrorListingDevices) {
    try {
        select_device("no-such-device-xyz");
        FAIL() << "expected DeviceError";
    } catch (const DeviceError& e) {
        const std::string msg = e.what();
        EXPECT_NE(msg.find("no-such-device-xyz"), std::string::npos) << msg;
        EXPECT_NE(msg.find(list_devices().front().name), std::string::npos) << msg;
    }
    EXPECT_THROW(select_device("999"), DeviceError);
}

TEST(Devices, EnvironmentVariableIsUsedWhenSelectorEmpty) {
    const char* old = std::getenv("GCRAY_DEVICE");
    const std::string saved = old ? old : "";
    setenv("GCRAY_DEVICE", "definitely-not-a-device", 1);
    EXPECT_THROW(select_device(""), DeviceError);
    if (old)
        setenv("GCRAY_DEVICE", saved.c_str(), 1);
    else
        unsetenv("GCRAY_DEVICE");
    EXPECT_NO_THROW(select_device(""));
}
