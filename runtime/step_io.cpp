// Staged non-blocking transfers of a step and its single wait.
#include "runtime/step_io.hpp"

namespace gcray {

void StepIO::upload(const Tensor& t, const void* host, std::size_t bytes) {
    if (staged_used_ == staged_.size())
        staged_.emplace_back();
    std::vector<unsigned char>& s = staged_[staged_used_++];
    s.resize(bytes);
    if (bytes > 0)
        std::memcpy(s.data(), host, bytes);
    last_ = ctx_.write_async(t, s.data(), bytes);
    pending_ = true;
    waited_ = false;
}

std::size_t StepIO::download(const Tensor& t) {
    if (t.bytes() % sizeof(float) != 0)
        throw InvalidArgument("StepIO::download of '" + t.name() + "': not 4-byte elements");
    if (results_used_ == results_.size())
        results_.emplace_back();
    std::vector<float>& r = results_[results_used_];
    r.resize(t.bytes() / sizeof(float));
    last_ = ctx_.read_async(t, r.data(), t.bytes());
    pending_ = true;
    waited_ = false;
    return results_used_++;
}

void StepIO::wait() {
    if (waited_)
        return;
    // The queue is in order: the last transfer's completion implies every earlier command's.
    if (pending_)
        ctx_.wait(last_);
    else
        ctx_.finish();
    waited_ = true;
}

const std::vector<float>& StepIO::result(std::size_t handle) const {
    if (handle >= results_used_)
        throw InvalidArgument("StepIO::result: no download " + std::to_string(handle) +
                              " in this step");
    if (!waited_)
        throw InvalidArgument("StepIO::result before wait(): the read may not have completed");
    return results_[handle];
}

std::vector<int> StepIO::result_i32(std::size_t handle) const {
    const std::vector<float>& r = result(handle);
    std::vector<int> out(r.size());
    std::memcpy(out.data(), r.data(), r.size() * sizeof(int));
    return out;
}

void StepIO::reset() {
    if (pending_ && !waited_)
        wait(); // staging may still be read by the device
    staged_used_ = 0;
    results_used_ = 0;
    pending_ = false;
    waited_ = false;
    last_ = cl::Event();
}

} // namespace gcray
