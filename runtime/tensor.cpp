// Tensor views and their argument checks.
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

MemObject::~MemObject() {
    if (mem_ != nullptr)
        clReleaseMemObject(mem_);
}

Tensor::Tensor(std::shared_ptr<MemObject> mem, std::shared_ptr<MemObject> parent,
               std::size_t offset_bytes, Shape shape, DType dtype, std::string name)
    : mem_(std::move(mem)), parent_(std::move(parent)), offset_bytes_(offset_bytes),
      shape_(std::move(shape)), numel_(shape_numel(shape_)), dtype_(dtype), name_(std::move(name)) {
}

std::int64_t Tensor::dim(int i) const {
    if (i < 0)
        i += rank();
    if (i < 0 || i >= rank())
        throw InvalidArgument("tensor '" + name_ + "' of shape " + shape_string(shape_) +
                              " has no dimension " + std::to_string(i));
    return shape_[static_cast<std::size_t>(i)];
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
    Tensor t = *this;
    t.numel_ = shape_numel(shape);
    t.shape_ = std::move(shape);
    return t;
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
