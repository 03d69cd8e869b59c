// Device buffers and tensor views: a shape and dtype over a cl_mem (a whole buffer or a
// sub-buffer of an arena).
#pragma once

#include "runtime/cl.hpp"

#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <memory>
#include <string>
#include <vector>

namespace gcray {

enum class DType : std::uint8_t { f32, i32 };
std::size_t dtype_size(DType t);
const char* dtype_name(DType t);

using Shape = std::vector<std::int64_t>;
std::size_t shape_numel(const Shape& s);
std::string shape_string(const Shape& s); // "[2, 3, 4]"

// Owns one reference to a cl_mem.
class MemObject {
  public:
    explicit MemObject(cl_mem m) : mem_(m) {}
    ~MemObject();
    MemObject(const MemObject&) = delete;
    MemObject& operator=(const MemObject&) = delete;
    cl_mem get() const { return mem_; }

  private:
    cl_mem mem_;
};

class Tensor {
  public:
    Tensor() = default;
    // mem: the cl_mem this view reads (its first byte is element 0); parent keeps an arena's
    // buffer alive under a sub-buffer; offset_bytes: where the view starts inside the parent.
    Tensor(std::shared_ptr<MemObject> mem, std::shared_ptr<MemObject> parent,
           std::size_t offset_bytes, Shape shape, DType dtype, std::string name);

    cl_mem mem() const { return mem_ ? mem_->get() : nullptr; }
    const Shape& shape() const { return shape_; }
    std::int64_t dim(int i) const;
    int rank() const { return static_cast<int>(shape_.size()); }
    DType dtype() const { return dtype_; }
    std::size_t numel() const { return numel_; }
    std::size_t bytes() const { return numel_ * dtype_size(dtype_); }
    std::size_t offset_bytes() const { return offset_bytes_; }
    const std::string& name() const { return name_; }
    explicit operator bool() const { return mem_ != nullptr; }

    // The same memory under another shape with the same element count.
    Tensor reshaped(Shape shape) const;
    // The leading shape_numel(shape) elements of the same memory, viewed under `shape`.
    Tensor prefix(Shape shape) const;

  private:
    std::shared_ptr<MemObject> mem_;
    std::shared_ptr<MemObject> parent_;
    std::size_t offset_bytes_ = 0;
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
