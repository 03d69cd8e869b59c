// Shared test fixtures: one OpenCL context per test binary, seeded random data, and comparison
// against double-precision host references (tolerance atol + rtol*|ref|, reporting the max error
// and the first mismatch) plus sentinel guards that catch writes past the end of an output.
#pragma once

#include "runtime/context.hpp"

#include <gtest/gtest.h>

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace gcray::test {

// The context every test in this binary shares ($GCRAY_DEVICE selects the device). It is created
// on first use and released in a GoogleTest environment's TearDown, before main() returns.
Context& context();

// n floats uniform in [lo, hi) from a fixed seed.
std::vector<float> random_floats(std::size_t n, std::uint32_t seed, float lo = -1.f,
                                 float hi = 1.f);

// Element-wise comparison; on failure names the first mismatch and the largest error.
::testing::AssertionResult all_close(const std::vector<float>& got, const std::vector<double>& ref,
                                     double atol, double rtol);

// all_close that also prints "what: <max error or first mismatch>", so test logs record the
// errors measured.
::testing::AssertionResult close_logged(const std::string& what, const std::vector<float>& got,
                                        const std::vector<double>& ref, double atol, double rtol);

// A device tensor of `n` elements followed by `guard` sentinel elements. fill_guard() writes the
// sentinel, guard_intact() checks nothing wrote past element n.
struct Guarded {
    Tensor tensor; // the whole allocation: n + guard elements
    Tensor view;   // the first n elements (a reshaped alias when guard == 0)
    std::size_t n = 0, guard = 0;
};
Guarded guarded(Context& ctx, std::size_t n, std::size_t guard = 67);
// Uploads `data` (n elements) followed by sentinels.
void upload_guarded(Context& ctx, const Guarded& g, const std::vector<float>& data);
// Reads back the first n elements after checking the sentinels; fails the test when one changed.
std::vector<float> download_guarded(Context& ctx, const Guarded& g);

// A tensor holding `data`.
Tensor upload(Context& ctx, const std::vector<float>& data, Shape shape = {});
std::vector<float> download(Context& ctx, const Tensor& t);

// True when both vectors are bitwise identical.
bool bit_identical(const std::vector<float>& a, const std::vector<float>& b);

} // namespace gcray::test
