// Implementation of the sentinel-guarded slice pool.
#include "tests/support/slice_pool.hpp"

#include <cstring>
#include <sstream>

namespace gcray::test {

static constexpr float kPoolSentinel = 3.0e33f;

SlicePool::SlicePool(Context& ctx, std::size_t capacity)
    : ctx_(ctx), all_(ctx.tensor({static_cast<std::int64_t>(capacity)}, DType::f32, "pool")),
      host_(capacity, kPoolSentinel) {}

std::size_t SlicePool::reserve(std::size_t n) {
    std::size_t off = next_ | 1; // odd: no view starts on a vector or cache-line boundary
    if (off + n + 5 > host_.size())
        throw InvalidArgument("slice pool of " + std::to_string(host_.size()) +
                              " elements is too small");
    next_ = off + n + 4; // at least three sentinels between views
    return off;
}

Tensor SlicePool::place(Shape shape, const std::vector<float>& data, const std::string& name) {
    const std::size_t n = shape_numel(shape);
    const std::size_t off = reserve(n);
    if (!data.empty()) {
        if (data.size() != n)
            throw InvalidArgument("slice pool: data of " + std::to_string(data.size()) +
                                  " values for a view of " + std::to_string(n));
        std::memcpy(host_.data() + off, data.data(), n * sizeof(float));
    }
    const std::string label = name.empty() ? "view" + std::to_string(used_.size()) : name;
    used_.push_back({off, off + n, label});
    return all_.slice(off, std::move(shape)).named(label);
}

Tensor SlicePool::place_i32(Shape shape, const std::vector<int>& data, const std::string& name) {
    const std::size_t n = shape_numel(shape);
    const std::size_t off = reserve(n);
    if (data.size() != n)
        throw InvalidArgument("slice pool: i32 data size mismatch");
    std::memcpy(host_.data() + off, data.data(), n * sizeof(int));
    const std::string label = name.empty() ? "ints" + std::to_string(used_.size()) : name;
    used_.push_back({off, off + n, label});
    return Tensor(all_.buffer(), off, std::move(shape), DType::i32, label);
}

void SlicePool::upload() {
    ctx_.write(all_, host_);
}

::testing::AssertionResult SlicePool::guards_intact() {
    const std::vector<float> now = ctx_.read<float>(all_);
    std::vector<char> owned(now.size(), 0);
    for (const Range& r : used_)
        for (std::size_t i = r.begin; i < r.end; ++i)
            owned[i] = 1;
    for (std::size_t i = 0; i < now.size(); ++i) {
        if (owned[i] || std::memcmp(&now[i], &kPoolSentinel, sizeof(float)) == 0)
            continue;
        std::ostringstream s;
        s << "sentinel at pool element " << i << " was overwritten with " << now[i];
        for (const Range& r : used_)
            if (i >= r.end && i < r.end + 4)
                s << " (just after view '" << r.name << "')";
            else if (i < r.begin && i + 4 >= r.begin)
                s << " (just before view '" << r.name << "')";
        return ::testing::AssertionFailure() << s.str();
    }
    return ::testing::AssertionSuccess();
}

} // namespace gcray::test
