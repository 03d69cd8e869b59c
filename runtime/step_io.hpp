// The host side of one training or inference step without stalls: queue this step's uploads
// (copied into staging the object owns, so the caller may reuse its memory at once), enqueue the
// step's launches, queue the few reads that must come back (the losses), then wait once.
//
//   StepIO io(ctx);
//   io.upload(inputs, batch);           // non-blocking
//   model.step(...);                    // launches only
//   const auto loss = io.download(loss_tensor);
//   io.wait();                          // the step's one host synchronisation
//   float l = io.result(loss)[0];
//   io.reset();                         // next step; staging memory is kept
#pragma once

#include "runtime/context.hpp"

#include <cstddef>
#include <cstring>
#include <vector>

namespace gcray {

class StepIO {
  public:
    explicit StepIO(Context& ctx) : ctx_(ctx) {}

    // Queues a non-blocking write of `bytes` (the whole view) from a private copy of `host`.
    void upload(const Tensor& t, const void* host, std::size_t bytes);
    template <class T>
    void upload(const Tensor& t, const std::vector<T>& host) {
        upload(t, host.data(), host.size() * sizeof(T));
    }
    // Queues a non-blocking read of the whole view; the returned handle's values are valid after
    // wait().
    std::size_t download(const Tensor& t);
    // Waits for everything queued so far (launches included: the queue is in order) with one
    // blocking call. Idempotent until the next upload or download.
    void wait();
    // The values read by download(handle), as floats (f32 and i32 views are both 4 bytes wide:
    // read i32 results with result_i32).
    const std::vector<float>& result(std::size_t handle) const;
    std::vector<int> result_i32(std::size_t handle) const;
    // Starts the next step: handles are invalidated, staging memory is kept for reuse.
    void reset();

  private:
    Context& ctx_;
    std::vector<std::vector<unsigned char>> staged_; // upload copies, reused across steps
    std::vector<std::vector<float>> results_;        // download targets, reused across steps
    std::size_t staged_used_ = 0, results_used_ = 0;
    cl::Event last_;
    bool pending_ = false, waited_ = false;
};

} // namespace gcray
