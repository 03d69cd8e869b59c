// A test pool: one device buffer filled with sentinels, from which tests carve tensors at odd
// element offsets (inputs and outputs side by side in the same buffer, as arenas place them), and
// which afterwards checks that nothing outside the carved ranges was written.
#pragma once

#include "runtime/context.hpp"

#include <gtest/gtest.h>

#include <cstddef>
#include <string>
#include <vector>

namespace gcray::test {

class SlicePool {
  public:
    SlicePool(Context& ctx, std::size_t capacity);

    // A view of numel(shape) elements at the next odd offset, holding `data` (or sentinels when
    // data is empty) once upload() has run. Views are separated by a few sentinel elements.
    Tensor place(Shape shape, const std::vector<float>& data = {}, const std::string& name = "");
    Tensor place_i32(Shape shape, const std::vector<int>& data, const std::string& name = "");
    // Writes the whole pool (sentinels and placed data) to the device.
    void upload();
    // Fails the test (naming the element and its neighbours' owner) when a sentinel changed.
    ::testing::AssertionResult guards_intact();

    const Tensor& all() const { return all_; }

  private:
    std::size_t reserve(std::size_t n);
    Context& ctx_;
    Tensor all_;
    std::vector<float> host_;
    struct Range {
        std::size_t begin, end;
        std::string name;
    };
    std::vector<Range> used_;
    std::size_t next_ = 3;
};

} // namespace gcray::test
