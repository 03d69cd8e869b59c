// Self-check of kernels/reduce.cl: column sums of 257 x 129, the sum and sum of squares of
// 100003 values, and the clipping factor, against double-precision host sums (relative error).
#include "examples/gcray/selfcheck.hpp"
#include "runtime/ops/reduce.hpp"

#include <cmath>
#include <vector>

namespace gcray::cli {
namespace {

SelfCheckResult check_reduce(Context& ctx) {
    const int R = 257, C = 129, n = 100003;
    std::vector<float> x(n);
    for (int i = 0; i < n; ++i)
        x[i] = std::sin(0.37f * static_cast<float>(i)) + 0.25f;
    Tensor tx = ctx.tensor({n}), cols = ctx.tensor({C}), s = ctx.tensor({1});
    Tensor ss = ctx.tensor({1}), factor = ctx.tensor({1});
    Tensor ws = ctx.tensor({static_cast<std::int64_t>(ops::reduce_workspace(ctx.device()))});
    ctx.write(tx, x);
    ctx.write(cols, std::vector<float>(C, 1.f));
    ops::column_sum(ctx, cols, tx, R, C);
    ops::sum(ctx, s, ws, tx);
    ops::sum_squares(ctx, ss, ws, tx);
    ops::clip_factor(ctx, factor, ss, 10.f);

    std::vector<double> ref_cols(C, 1.0);
    double ref_s = 0, ref_ss = 0;
    for (int i = 0; i < R * C; ++i)
        ref_cols[i % C] += x[i];
    for (const float v : x) {
        ref_s += v;
        ref_ss += double(v) * v;
    }
    const double ref_f = std::fmin(1.0, 10.0 / (std::sqrt(ref_ss) + 1e-6));
    const auto got_cols = ctx.read<float>(cols);
    SelfCheckResult r;
    for (int c = 0; c < C; ++c)
        r.error = std::fmax(r.error, std::fabs(got_cols[c] - ref_cols[c]) / std::fabs(ref_cols[c]));
    r.error = std::fmax(r.error, std::fabs(ctx.read<float>(s)[0] - ref_s) / std::fabs(ref_s));
    r.error = std::fmax(r.error, std::fabs(ctx.read<float>(ss)[0] - ref_ss) / ref_ss);
    r.error = std::fmax(r.error, std::fabs(ctx.read<float>(factor)[0] - ref_f) / ref_f);
    r.tolerance = 1e-5;
    r.detail = "colsum 257x129, sum, sumsq, clip; max rel err";
    return r;
}

const bool registered = register_selfcheck({"reduce", check_reduce});

} // namespace
} // namespace gcray::cli
