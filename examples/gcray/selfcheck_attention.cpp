// Self-check of kernels/attention.cl: one odd-shaped, key-masked cross-attention forward and
// backward against a double-precision host reference; the error is the largest absolute
// difference over out, lse, d_q, d_k and d_v, divided by the largest reference magnitude of
// the same quantity (at least 1).
#include "examples/gcray/selfcheck.hpp"
#include "runtime/ops/attention.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

namespace gcray::cli {
namespace {

constexpr int B = 2, H = 3, Tq = 13, Tk = 37, D = 32, W = H * D;

std::size_t at(int b, int t, int T, int h, int d) {
    return ((static_cast<std::size_t>(b) * T + t) * H + h) * D + d;
}

double normalised_error(const std::vector<float>& got, const std::vector<double>& ref) {
    double err = 0, scale = 1;
    for (std::size_t i = 0; i < ref.size(); ++i) {
        err = std::max(err, std::fabs(got[i] - ref[i]));
        scale = std::max(scale, std::fabs(ref[i]));
    }
    return err / scale;
}

SelfCheckResult check_attention(Context& ctx) {
    const std::size_t nq = static_cast<std::size_t>(B) * Tq * W;
    const std::size_t nk = static_cast<std::size_t>(B) * Tk * W;
    std::vector<float> q(nq), k(nk), v(nk), w(nq);
    for (std::size_t i = 0; i < nq; ++i) {
        q[i] = std::sin(0.37f * static_cast<float>(i));
        w[i] = std::cos(0.11f * static_cast<float>(i));
    }
    for (std::size_t i = 0; i < nk; ++i) {
        k[i] = std::cos(0.23f * static_cast<float>(i) + 1.f);
        v[i] = std::sin(0.05f * static_cast<float>(i) - 2.f);
    }
    std::vector<int> mask(static_cast<std::size_t>(B) * Tk);
    for (std::size_t j = 0; j < mask.size(); ++j)
        mask[j] = (j * 7) % 5 != 0; // every fifth key or so is masked

    // Host reference: naive softmax attention and its analytic backward with dO = w.
    const double scale = 1.0 / std::sqrt(double(D));
    std::vector<double> out(nq, 0.0), lse(static_cast<std::size_t>(B) * H * Tq), dq(nq, 0.0),
        dk(nk, 0.0), dv(nk, 0.0);
    std::vector<double> p(Tk), dp(Tk);
    for (int b = 0; b < B; ++b)
        for (int h = 0; h < H; ++h)
            for (int i = 0; i < Tq; ++i) {
                double mx = -INFINITY;
                for (int j = 0; j < Tk; ++j) {
                    double s = 0;
                    for (int d = 0; d < D; ++d)
                        s += double(q[at(b, i, Tq, h, d)]) * k[at(b, j, Tk, h, d)];
                    p[j] = s * scale;
                    if (mask[static_cast<std::size_t>(b) * Tk + j])
                        mx = std::max(mx, p[j]);
                }
                double sum = 0;
                for (int j = 0; j < Tk; ++j) {
                    p[j] = mask[static_cast<std::size_t>(b) * Tk + j] ? std::exp(p[j] - mx) : 0.0;
                    sum += p[j];
                }
                lse[(static_cast<std::size_t>(b) * H + h) * Tq + i] = mx + std::log(sum);
                double delta = 0;
                for (int j = 0; j < Tk; ++j) {
                    p[j] /= sum;
                    dp[j] = 0;
                    for (int d = 0; d < D; ++d) {
                        out[at(b, i, Tq, h, d)] += p[j] * v[at(b, j, Tk, h, d)];
                        dp[j] += double(w[at(b, i, Tq, h, d)]) * v[at(b, j, Tk, h, d)];
                    }
                    delta += p[j] * dp[j];
                }
                for (int j = 0; j < Tk; ++j) {
                    const double ds = p[j] * (dp[j] - delta) * scale;
                    for (int d = 0; d < D; ++d) {
                        dq[at(b, i, Tq, h, d)] += ds * k[at(b, j, Tk, h, d)];
                        dk[at(b, j, Tk, h, d)] += ds * q[at(b, i, Tq, h, d)];
                        dv[at(b, j, Tk, h, d)] += p[j] * w[at(b, i, Tq, h, d)];
                    }
                }
            }

    ops::AttentionDesc desc;
    desc.batch = B;
    desc.heads = H;
    desc.q_len = Tq;
    desc.kv_len = Tk;
    desc.head_dim = D;
    Tensor tq = ctx.tensor({B, Tq, W}), tk = ctx.tensor({B, Tk, W}), tv = ctx.tensor({B, Tk, W});
    Tensor tw = ctx.tensor({B, Tq, W}), tout = ctx.tensor({B, Tq, W}),
           tlse = ctx.tensor({B, H, Tq});
    Tensor tmask = ctx.tensor({B, Tk}, DType::i32);
    Tensor tdq = ctx.tensor({B, Tq, W}), tdk = ctx.tensor({B, Tk, W}), tdv = ctx.tensor({B, Tk, W});
    ctx.write(tq, q);
    ctx.write(tk, k);
    ctx.write(tv, v);
    ctx.write(tw, w);
    ctx.write(tmask, mask);
    ops::AttentionWorkspace ws;
    ops::attention_forward(ctx, desc, tout, tlse, tq, tk, tv, &tmask);
    ops::attention_backward(ctx, desc, tdq, tdk, tdv, ws, tw, tq, tk, tv, &tmask, tout, tlse);

    SelfCheckResult r;
    r.error = std::max(
        {normalised_error(ctx.read<float>(tout), out), normalised_error(ctx.read<float>(tlse), lse),
         normalised_error(ctx.read<float>(tdq), dq), normalised_error(ctx.read<float>(tdk), dk),
         normalised_error(ctx.read<float>(tdv), dv)});
    r.tolerance = 1e-5;
    r.detail = "masked cross B2 H3 Tq13 Tk37 D32 fwd+bwd; err / max|ref|";
    return r;
}

const bool registered = register_selfcheck({"attention", check_attention});

} // namespace
} // namespace gcray::cli
