// Finite-difference checks of model/nn layers (fd_check.hpp).
#include "tests/nn/fd_check.hpp"

#include "runtime/ops/elementwise.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace gcray::test {

namespace {

double weighted_sum(const std::vector<float>& y, const std::vector<float>& r) {
    double s = 0;
    for (std::size_t i = 0; i < y.size(); ++i)
        s += static_cast<double>(y[i]) * r[i];
    return s;
}

// Element indices to probe: the first, the last and a spread of others.
std::vector<std::size_t> sample(std::size_t n, int count, std::uint32_t seed) {
    std::vector<std::size_t> out{0, n - 1};
    std::uint64_t s = seed * 2654435761u + 1;
    while (out.size() < std::min<std::size_t>(static_cast<std::size_t>(count), n)) {
        s = s * 6364136223846793005ull + 1442695040888963407ull;
        out.push_back((s >> 33) % n);
    }
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
}

void compare(const std::string& what, const std::vector<float>& analytic,
             const std::vector<std::size_t>& idx, const std::vector<double>& fd,
             const FdOptions& o) {
    double scale = 1;
    for (double v : fd)
        scale = std::max(scale, std::abs(v));
    double worst = 0;
    for (std::size_t k = 0; k < idx.size(); ++k) {
        const double a = analytic[idx[k]], err = std::abs(a - fd[k]);
        worst = std::max(worst, err / scale);
        EXPECT_LE(err, o.atol * scale + o.rtol * std::abs(fd[k]))
            << what << "[" << idx[k] << "]: backward " << a << ", finite differences " << fd[k];
    }
    std::printf("fd %-40s max |error| / scale = %.2e\n", what.c_str(), worst);
}

} // namespace

void fd_check(Context& ctx, nn::Store& store, const std::function<Tensor()>& forward,
              const std::function<void(const Tensor& d_y)>& backward,
              const std::vector<FdInput>& inputs, const FdOptions& o) {
    const Tensor y = forward();
    const std::vector<float> r = random_floats(y.numel(), o.seed + 1);
    const Tensor d_y = upload(ctx, r, y.shape());
    ops::fill(ctx, store.grads_flat(), 0.f);
    backward(d_y);
    const std::vector<float> grads = ctx.read<float>(store.grads_flat());

    auto loss = [&] { return weighted_sum(ctx.read<float>(forward()), r); };
    auto probe = [&](const Tensor& t, std::size_t i) {
        const Tensor one = t.slice(i, {1});
        const float v = ctx.read<float>(one)[0];
        ctx.write(one, std::vector<float>{static_cast<float>(v + o.step)});
        const double up = loss();
        ctx.write(one, std::vector<float>{static_cast<float>(v - o.step)});
        const double down = loss();
        ctx.write(one, std::vector<float>{v});
        // The step actually taken in f32.
        const double h = (static_cast<double>(static_cast<float>(v + o.step)) -
                          static_cast<double>(static_cast<float>(v - o.step)));
        return (up - down) / h;
    };

    const std::size_t base = store.params_flat().offset();
    for (std::size_t p = 0; p < store.parameters().size(); ++p) {
        const Tensor t = store.param(nn::Store::Slot{p});
        const std::vector<std::size_t> idx =
            sample(t.numel(), o.samples, o.seed + 3u * static_cast<std::uint32_t>(p));
        std::vector<double> fd;
        for (std::size_t i : idx)
            fd.push_back(probe(t, i));
        std::vector<float> analytic(grads.begin() + (t.offset() - base),
                                    grads.begin() + (t.offset() - base) + t.numel());
        compare(store.parameters()[p].name, analytic, idx, fd, o);
    }
    for (std::size_t k = 0; k < inputs.size(); ++k) {
        if (!inputs[k].d_x)
            continue;
        // The analytic input gradient from one more clean forward + backward.
        forward();
        ops::fill(ctx, store.grads_flat(), 0.f);
        backward(d_y);
        const std::vector<float> analytic = ctx.read<float>(inputs[k].d_x);
        const std::vector<std::size_t> idx =
            sample(inputs[k].x.numel(), o.samples, o.seed + 101u + static_cast<std::uint32_t>(k));
        std::vector<double> fd;
        for (std::size_t i : idx)
            fd.push_back(probe(inputs[k].x, i));
        compare("input " + inputs[k].name, analytic, idx, fd, o);
    }
}

} // namespace gcray::test
