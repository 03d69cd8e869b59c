// Tensor views: a shape and dtype at an element offset inside a cl::Buffer (a buffer of its own or
// an arena). Kernels take every tensor as (buffer, element offset), so a slice — one scene of a
// batch, a block of rows, a parameter range — is a view, never a copy.
#pragma once

#include "runtime/cl.hpp"

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace gcray {

enum class DType : std::uint8_t { f32, i32 };
std::size_t dtype_size(DType t);
const char* dtype_name(DType t);

using Shape = std::vector<std::int64_t>;
std::size_t shape_numel(const Shape& s);
std::string shape_string(const Shape& s); // "[2, 3, 4]"

class Tensor {
  public:
    Tensor() = default;
    // A view of `shape` starting `offset` elements (of dtype) into `buffer`. The caller guarantees
    // the buffer holds the view; Context and Arena are the usual makers.
    Tensor(cl::Buffer buffer, std::size_t offset, Shape shape, DType dtype, std::string name);

    const cl::Buffer& buffer() const { return buffer_; }
    cl_mem mem() const { return buffer_(); }
    std::size_t offset() const { return offset_; } // elements from the buffer's first byte
    std::size_t offset_bytes() const { return offset_ * dtype_size(dtype_); }
    const Shape& shape() const { return shape_; }
    std::int64_t dim(int i) const;
    int rank() const { return static_cast<int>(shape_.size()); }
    DType dtype() const { return dtype_; }
    std::size_t numel() const { return numel_; }
    std::size_t bytes() const { return numel_ * dtype_size(dtype_); }
    const std::string& name() const { return name_; }
    explicit operator bool() const { return buffer_() != nullptr; }

    // The elements [offset, offset + numel(shape)) of this view, under `shape`. Throws
    // InvalidArgument when they do not lie inside the view.
    Tensor slice(std::size_t offset, Shape shape) const;
    // Rows [first, first + count) of a view whose leading dimension counts rows (shape keeps the
    // trailing dimensions), e.g. one scene of a [B, P, 3] batch.
    Tensor rows(std::int64_t first, std::int64_t count) const;
    // The same memory under another shape with the same element count.
    Tensor reshaped(Shape shape) const;
    // The leading numel(shape) elements, viewed under `shape` (a smaller case in a planned slot).
    Tensor prefix(Shape shape) const;
    // The same view under another name (names appear in errors).
    Tensor named(std::string name) const;

    // True when both views are in the same buffer and their element ranges intersect.
    bool overlaps(const Tensor& other) const;

  private:
    cl::Buffer buffer_;
    std::size_t offset_ = 0;
    Shape shape_;
    std::size_t numel_ = 0;
    DType dtype_ = DType::f32;
    std::string name_;
};

// Throws InvalidArgument unless t holds at least `elements` elements of type `dtype`; names the op
// and the argument. Ops call this before anything reaches the driver.
void require_elements(const Tensor& t, std::size_t elements, DType dtype, const char* op,
                      const char* arg);

} // namespace gcray
