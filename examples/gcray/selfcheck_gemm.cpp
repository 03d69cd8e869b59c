// Self-check of kernels/gemm.cl: an odd-sized NN product and a TN product with the bias+GELU
// epilogue against a double-precision host loop; error max|got-ref| / max(1, max|ref|).
#include "examples/gcray/selfcheck.hpp"
#include "runtime/ops/gemm.hpp"

#include <algorithm>
#include <cmath>

namespace gcray::cli {
namespace {

std::vector<float> pattern(std::size_t n, float f) {
    std::vector<float> v(n);
    for (std::size_t i = 0; i < n; ++i)
        v[i] = std::sin(f * static_cast<float>(i) + 0.3f);
    return v;
}

double gelu(double x) {
    return 0.5 * x * (1.0 + std::tanh(0.7978845608028654 * (x + 0.044715 * x * x * x)));
}

// Runs one product and returns its normalised error.
double run_case(Context& ctx, const ops::GemmDesc& d) {
    const std::size_t na = static_cast<std::size_t>(d.M) * d.K;
    const std::size_t nb = static_cast<std::size_t>(d.K) * d.N;
    const std::size_t nc = static_cast<std::size_t>(d.M) * d.N;
    const std::vector<float> a = pattern(na, 0.37f), b = pattern(nb, 0.11f);
    const std::vector<float> bias = pattern(static_cast<std::size_t>(d.N), 0.7f);
    Tensor ta = ctx.tensor({static_cast<std::int64_t>(na)});
    Tensor tb = ctx.tensor({static_cast<std::int64_t>(nb)});
    Tensor tc = ctx.tensor({static_cast<std::int64_t>(nc)});
    Tensor tbias = ctx.tensor({d.N});
    ctx.write(ta, a);
    ctx.write(tb, b);
    ctx.write(tbias, bias);
    const bool with_bias = d.epilogue != ops::GemmEpilogue::none;
    ops::gemm(ctx, d, tc, nullptr, nullptr, ta, tb, with_bias ? &tbias : nullptr);
    const std::vector<float> got = ctx.read<float>(tc);

    double err = 0, scale = 1;
    for (int m = 0; m < d.M; ++m)
        for (int n = 0; n < d.N; ++n) {
            double s = 0;
            for (int k = 0; k < d.K; ++k) {
                const double av = d.trans_a ? a[static_cast<std::size_t>(k) * d.M + m]
                                            : a[static_cast<std::size_t>(m) * d.K + k];
                s += av * b[static_cast<std::size_t>(k) * d.N + n];
            }
            if (with_bias)
                s += bias[n];
            if (d.epilogue == ops::GemmEpilogue::bias_gelu)
                s = gelu(s);
            err = std::max(err, std::fabs(got[static_cast<std::size_t>(m) * d.N + n] - s));
            scale = std::max(scale, std::fabs(s));
        }
    return err / scale;
}

SelfCheckResult check_gemm(Context& ctx) {
    ops::GemmDesc nn;
    nn.M = 77;
    nn.N = 53;
    nn.K = 131;
    ops::GemmDesc tn;
    tn.M = 45;
    tn.N = 70;
    tn.K = 29;
    tn.trans_a = true;
    tn.epilogue = ops::GemmEpilogue::bias_gelu;
    SelfCheckResult r;
    r.error = std::max(run_case(ctx, nn), run_case(ctx, tn));
    r.tolerance = 1e-5;
    r.detail = "NN 77x53x131, TN 45x70x29 bias_gelu; max|got-ref| / max(1, max|ref|)";
    return r;
}

const bool registered = register_selfcheck({"gemm", check_gemm});

} // namespace
} // namespace gcray::cli
