// Tensor views, their slices and argument checks.
#include "runtime/tensor.hpp"

#include "runtime/error.hpp"

#include <sstream>

namespace gcray {

std::size_t dtype_size(DType t) {
    switch (t) {
    case DType::f32:
        return 4;
    case DType::i32:
        return 4;
    }
    return 0;
}

const char* dtype_name(DType t) {
    return t == DType::f32 ? "f32" : "i32";
}

std::size_t shape_numel(const Shape& s) {
    std::size_t n = 1;
    for (std::int64_t d : s) {
        if (d < 0)
            throw InvalidArgument("negative dimension in shape " + shape_string(s));
        n *= static_cast<std::size_t>(d);
    }
    return n;
}

std::string shape_string(const Shape& s) {
    std::ostringstream o;
    o << "[";
    for (std::size_t i = 0; i < s.size(); ++i)
        o << (i ? ", " : "") << s[i];
    o << "]";
    return o.str();
}

Tensor::Tensor(cl::Buffer buffer, std::size_t offset, Shape shape, DType dtype, std::string name)
    : buffer_(std::move(buffer)), offset_(offset), shape_(std::move(shape)),
      numel_(shape_numel(shape_)), dtype_(dtype), name_(std::move(name)) {}

std::int64_t Tensor::dim(int i) const {
    if (i < 0)
        i += rank();
    if (i < 0 || i >= rank())
        throw InvalidArgument("tensor '" + name_ + "' of shape " + shape_string(shape_) +
                              " has no dimension " + std::to_string(i));
    return shape_[static_cast<std::size_t>(i)];
}

Tensor Tensor::slice(std::size_t offset, Shape shape) const {
    const std::size_t n = shape_numel(shape);
    if (offset > numel_ || n > numel_ - offset)
        throw InvalidArgument("slice of " + std::to_string(n) + " elements at offset " +
                              std::to_string(offset) + " does not fit tensor '" + name_ +
                              "' of shape " + shape_string(shape_));
    Tensor t = *this;
    t.offset_ = offset_ + offset;
    t.numel_ = n;
    t.shape_ = std::move(shape);
    return t;
}

Tensor Tensor::rows(std::int64_t first, std::int64_t count) const {
    if (shape_.empty())
        throw InvalidArgument("rows() of tensor '" + name_ + "' without dimensions");
    if (first < 0 || count < 0 || first + count > shape_[0])
        throw InvalidArgument("rows [" + std::to_string(first) + ", " +
                              std::to_string(first + count) + ") outside tensor '" + name_ +
                              "' of shape " + shape_string(shape_));
    const std::size_t row = shape_[0] == 0 ? 0 : numel_ / static_cast<std::size_t>(shape_[0]);
    Shape s = shape_;
    s[0] = count;
    return slice(static_cast<std::size_t>(first) * row, std::move(s));
}

Tensor Tensor::reshaped(Shape shape) const {
    if (shape_numel(shape) != numel_)
        throw InvalidArgument("cannot reshape tensor '" + name_ + "' of shape " +
                              shape_string(shape_) + " to " + shape_string(shape));
    Tensor t = *this;
    t.shape_ = std::move(shape);
    return t;
}

Tensor Tensor::prefix(Shape shape) const {
    if (shape_numel(shape) > numel_)
        throw InvalidArgument("prefix " + shape_string(shape) + " is larger than tensor '" + name_ +
                              "' of shape " + shape_string(shape_));
    return slice(0, std::move(shape));
}

Tensor Tensor::named(std::string name) const {
    Tensor t = *this;
    t.name_ = std::move(name);
    return t;
}

bool Tensor::overlaps(const Tensor& other) const {
    if (mem() == nullptr || mem() != other.mem() || numel_ == 0 || other.numel_ == 0)
        return false;
    const std::size_t a0 = offset_bytes(), a1 = a0 + bytes();
    const std::size_t b0 = other.offset_bytes(), b1 = b0 + other.bytes();
    return a0 < b1 && b0 < a1;
}

void require_elements(const Tensor& t, std::size_t elements, DType dtype, const char* op,
                      const char* arg) {
    if (!t)
        throw InvalidArgument(std::string(op) + ": argument '" + arg + "' is an empty tensor");
    if (t.dtype() != dtype)
        throw InvalidArgument(std::string(op) + ": argument '" + arg + "' ('" + t.name() +
                              "') has dtype " + dtype_name(t.dtype()) + ", expected " +
                              dtype_name(dtype));
    if (t.numel() < elements) {
        std::ostringstream s;
        s << op << ": argument '" << arg << "' ('" << t.name() << "', shape "
          << shape_string(t.shape()) << ") holds " << t.numel() << " elements but the launch reads "
          << elements;
        throw InvalidArgument(s.str());
    }
}

} // namespace gcray
