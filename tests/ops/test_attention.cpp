// Fused attention against double-precision host references: the forward (out and lse) over odd
// shapes and every supported head dim (16, 32, 64, 128), cross attention, key masks (random, and a
// batch item with every key masked), padded and fused-QKV layouts, with guarded outputs and
// bit-identical repeats; the backward against an analytic double backward and against central
// finite differences of L = sum(out * W) taken on the double host forward; and the error paths.
#include "runtime/ops/attention.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <ostream>
#include <random>
#include <string>
#include <vector>

using namespace gcray;

namespace {

using Vec = std::vector<double>;
constexpr double kNegInf = -std::numeric_limits<double>::infinity();

enum class Layout { tight, padded, fused };
enum class Mask { none, random, empty_item };

struct Case {
    const char* name;
    int B, H, Tq, Tk, D;
    Layout layout;
    Mask mask;
    float scale; // 0 = the default 1/sqrt(D)
};

void PrintTo(const Case& c, std::ostream* os) {
    *os << c.name;
}

// Where one tensor's elements live (the host mirror of the kernel's layout).
struct Lay {
    long off = 0, ts = 0, bs = 0;
    long at(int b, int t, int h, int D, int d) const { return off + b * bs + t * ts + h * D + d; }
};

// One problem: the descriptor, the host buffers it describes and their logical [B, T, H, D]
// double copies for the references.
struct Problem {
    Case c;
    ops::AttentionDesc desc;
    Lay q, k, v, o;
    std::vector<float> q_buf, k_buf, v_buf; // fused: k_buf and v_buf stay empty, q_buf holds all
    std::size_t o_size = 0;
    std::vector<int> mask; // [B, Tk]; empty = no mask
    Vec Q, K, V;           // logical copies
    double scale = 0;

    bool fused() const { return c.layout == Layout::fused; }
    const std::vector<float>& kb() const { return fused() ? q_buf : k_buf; }
    const std::vector<float>& vb() const { return fused() ? q_buf : v_buf; }
};

long span(const Lay& l, int B, int T, int width) {
    return l.off + (B - 1) * l.bs + (T - 1) * l.ts + width;
}

Vec logical(const std::vector<float>& buf, const Lay& l, int B, int T, int H, int D) {
    Vec out(static_cast<std::size_t>(B) * T * H * D);
    std::size_t n = 0;
    for (int b = 0; b < B; ++b)
        for (int t = 0; t < T; ++t)
            for (int h = 0; h < H; ++h)
                for (int d = 0; d < D; ++d)
                    out[n++] = buf[static_cast<std::size_t>(l.at(b, t, h, D, d))];
    return out;
}

std::vector<float> as_float(const Vec& x) {
    return std::vector<float>(x.begin(), x.end());
}

Problem make_problem(const Case& c, std::uint32_t seed) {
    Problem p;
    p.c = c;
    const int W = c.H * c.D;
    ops::AttentionDesc& d = p.desc;
    d.batch = c.B;
    d.heads = c.H;
    d.q_len = c.Tq;
    d.kv_len = c.Tk;
    d.head_dim = c.D;
    d.scale = c.scale;
    p.scale = c.scale != 0 ? c.scale : 1.0 / std::sqrt(double(c.D));
    auto tight = [&](int T) { return Lay{0, W, static_cast<long>(T) * W}; };
    p.q = tight(c.Tq);
    p.k = p.v = tight(c.Tk);
    p.o = tight(c.Tq);
    if (c.layout == Layout::padded) {
        // Odd token strides, batch gaps and offsets everywhere (out's stride differs from q's).
        p.q = {2, W + 3, static_cast<long>(c.Tq) * (W + 3) + 11};
        p.k = {1, W + 5, static_cast<long>(c.Tk) * (W + 5) + 4};
        p.v = {0, W + 1, static_cast<long>(c.Tk) * (W + 1) + 9};
        p.o = {5, W + 7, static_cast<long>(c.Tq) * (W + 7) + 3};
    } else if (c.layout == Layout::fused) {
        // Q, K, V side by side in each token of one [B, T, 3W] buffer, as a fused projection
        // writes them; out uses a batch stride with a gap.
        p.q = {0, 3 * W, static_cast<long>(c.Tq) * 3 * W};
        p.k = {W, 3 * W, p.q.bs};
        p.v = {2 * W, 3 * W, p.q.bs};
        p.o = {0, W, static_cast<long>(c.Tq) * W + 6};
    }
    if (c.layout != Layout::tight) {
        d.q_token_stride = static_cast<int>(p.q.ts);
        d.k_token_stride = static_cast<int>(p.k.ts);
        d.v_token_stride = static_cast<int>(p.v.ts);
        d.o_token_stride = static_cast<int>(p.o.ts);
        d.q_batch_stride = p.q.bs;
        d.k_batch_stride = p.k.bs;
        d.v_batch_stride = p.v.bs;
        d.o_batch_stride = p.o.bs;
        d.q_offset = p.q.off;
        d.k_offset = p.k.off;
        d.v_offset = p.v.off;
        d.o_offset = p.o.off;
    }
    const float lim = 1.5f;
    if (p.fused()) {
        p.q_buf =
            test::random_floats(static_cast<std::size_t>(span(p.v, c.B, c.Tq, W)), seed, -lim, lim);
    } else {
        p.q_buf =
            test::random_floats(static_cast<std::size_t>(span(p.q, c.B, c.Tq, W)), seed, -lim, lim);
        p.k_buf = test::random_floats(static_cast<std::size_t>(span(p.k, c.B, c.Tk, W)), seed + 1,
                                      -lim, lim);
        p.v_buf = test::random_floats(static_cast<std::size_t>(span(p.v, c.B, c.Tk, W)), seed + 2,
                                      -lim, lim);
    }
    p.o_size = static_cast<std::size_t>(span(p.o, c.B, c.Tq, W));
    if (c.mask != Mask::none) {
        std::mt19937 rng(seed + 3);
        p.mask.resize(static_cast<std::size_t>(c.B) * c.Tk);
        for (int& m : p.mask)
            m = (rng() % 10) < 7 ? static_cast<int>(rng() % 5) + 1 : 0; // any nonzero keeps
        if (c.mask == Mask::empty_item)
            for (int j = 0; j < c.Tk; ++j)
                p.mask[static_cast<std::size_t>(c.B - 1) * c.Tk + j] = 0;
    }
    p.Q = logical(p.q_buf, p.q, c.B, c.Tq, c.H, c.D);
    p.K = logical(p.kb(), p.k, c.B, c.Tk, c.H, c.D);
    p.V = logical(p.vb(), p.v, c.B, c.Tk, c.H, c.D);
    return p;
}

bool kept(const Problem& p, int b, int j) {
    return p.mask.empty() || p.mask[static_cast<std::size_t>(b) * p.c.Tk + j] != 0;
}

std::size_t li(const Case& c, int b, int t, int T, int h, int d) {
    return ((static_cast<std::size_t>(b) * T + t) * c.H + h) * c.D + d;
}

// Probabilities of one query row (naive softmax in double); returns false when every key is
// masked (then the row outputs 0).
bool host_row(const Problem& p, const Vec& Q, const Vec& K, int b, int h, int i, Vec& prob,
              double* lse) {
    const Case& c = p.c;
    prob.assign(c.Tk, 0.0);
    double mx = kNegInf;
    for (int j = 0; j < c.Tk; ++j) {
        if (!kept(p, b, j))
            continue;
        double s = 0;
        for (int d = 0; d < c.D; ++d)
            s += Q[li(c, b, i, c.Tq, h, d)] * K[li(c, b, j, c.Tk, h, d)];
        prob[j] = s * p.scale;
        mx = std::max(mx, prob[j]);
    }
    if (mx == kNegInf) {
        *lse = kNegInf;
        return false;
    }
    double sum = 0;
    for (int j = 0; j < c.Tk; ++j)
        if (kept(p, b, j))
            sum += std::exp(prob[j] - mx);
    for (int j = 0; j < c.Tk; ++j)
        prob[j] = kept(p, b, j) ? std::exp(prob[j] - mx) / sum : 0.0;
    *lse = mx + std::log(sum);
    return true;
}

struct HostForward {
    Vec out; // [B, Tq, H, D]
    Vec lse; // [B, H, Tq]
};

HostForward host_forward(const Problem& p, const Vec& Q, const Vec& K, const Vec& V) {
    const Case& c = p.c;
    HostForward r;
    r.out.assign(static_cast<std::size_t>(c.B) * c.Tq * c.H * c.D, 0.0);
    r.lse.assign(static_cast<std::size_t>(c.B) * c.H * c.Tq, 0.0);
    Vec prob;
    for (int b = 0; b < c.B; ++b)
        for (int h = 0; h < c.H; ++h)
            for (int i = 0; i < c.Tq; ++i) {
                double lse = 0;
                host_row(p, Q, K, b, h, i, prob, &lse);
                r.lse[(static_cast<std::size_t>(b) * c.H + h) * c.Tq + i] = lse;
                for (int j = 0; j < c.Tk; ++j)
                    if (prob[j] != 0)
                        for (int d = 0; d < c.D; ++d)
                            r.out[li(c, b, i, c.Tq, h, d)] += prob[j] * V[li(c, b, j, c.Tk, h, d)];
            }
    return r;
}

// L = sum over head (b, h) of out * W, for finite differences (only that head depends on an
// element of Q, K or V of head h of item b).
double host_head_loss(const Problem& p, const Vec& Q, const Vec& K, const Vec& V, const Vec& W,
                      int b, int h) {
    const Case& c = p.c;
    Vec prob;
    double loss = 0, lse = 0;
    for (int i = 0; i < c.Tq; ++i) {
        host_row(p, Q, K, b, h, i, prob, &lse);
        for (int j = 0; j < c.Tk; ++j)
            if (prob[j] != 0)
                for (int d = 0; d < c.D; ++d)
                    loss += prob[j] * V[li(c, b, j, c.Tk, h, d)] * W[li(c, b, i, c.Tq, h, d)];
    }
    return loss;
}

struct HostGrads {
    Vec dQ, dK, dV; // logical
};

// Analytic backward in double: dP = dO V^T, dS = P (dP - rowsum(P dP)), dQ = scale dS K,
// dK = scale dS^T Q, dV = P^T dO.
HostGrads host_backward(const Problem& p, const Vec& dO) {
    const Case& c = p.c;
    HostGrads g;
    g.dQ.assign(p.Q.size(), 0.0);
    g.dK.assign(p.K.size(), 0.0);
    g.dV.assign(p.V.size(), 0.0);
    Vec prob, dp(c.Tk);
    for (int b = 0; b < c.B; ++b)
        for (int h = 0; h < c.H; ++h)
            for (int i = 0; i < c.Tq; ++i) {
                double lse = 0;
                if (!host_row(p, p.Q, p.K, b, h, i, prob, &lse))
                    continue;
                double delta = 0;
                for (int j = 0; j < c.Tk; ++j) {
                    dp[j] = 0;
                    for (int d = 0; d < c.D; ++d)
                        dp[j] += dO[li(c, b, i, c.Tq, h, d)] * p.V[li(c, b, j, c.Tk, h, d)];
                    delta += prob[j] * dp[j];
                }
                for (int j = 0; j < c.Tk; ++j) {
                    if (prob[j] == 0)
                        continue;
                    const double ds = prob[j] * (dp[j] - delta) * p.scale;
                    for (int d = 0; d < c.D; ++d) {
                        const std::size_t qi = li(c, b, i, c.Tq, h, d),
                                          kj = li(c, b, j, c.Tk, h, d);
                        g.dQ[qi] += ds * p.K[kj];
                        g.dK[kj] += ds * p.Q[qi];
                        g.dV[kj] += prob[j] * dO[qi];
                    }
                }
            }
    return g;
}

// Checks that nothing outside the head slices of `l` changed.
::testing::AssertionResult untouched_outside(const std::vector<float>& got,
                                             const std::vector<float>& before, const Lay& l, int B,
                                             int T, int H, int D) {
    std::vector<char> slice(got.size(), 0);
    for (int b = 0; b < B; ++b)
        for (int t = 0; t < T; ++t)
            for (int e = 0; e < H * D; ++e)
                slice[static_cast<std::size_t>(l.at(b, t, 0, D, e))] = 1;
    for (std::size_t i = 0; i < got.size(); ++i)
        if (!slice[i] && std::memcmp(&got[i], &before[i], sizeof(float)) != 0)
            return ::testing::AssertionFailure()
                   << "element " << i << " outside the head slices changed: " << before[i] << " -> "
                   << got[i];
    return ::testing::AssertionSuccess();
}

// Device tensors of a problem; the fused layout passes one tensor as q, k and v.
struct DeviceProblem {
    Tensor q, k, v, mask;
    bool has_mask = false;
    const Tensor* mask_ptr() const { return has_mask ? &mask : nullptr; }
};

DeviceProblem upload(Context& ctx, const Problem& p) {
    DeviceProblem t;
    t.q = test::upload(ctx, p.q_buf);
    t.k = p.fused() ? t.q : test::upload(ctx, p.k_buf);
    t.v = p.fused() ? t.q : test::upload(ctx, p.v_buf);
    if (!p.mask.empty()) {
        t.mask = ctx.tensor({p.c.B, p.c.Tk}, DType::i32, "key_mask");
        ctx.write(t.mask, p.mask);
        t.has_mask = true;
    }
    return t;
}

struct ForwardRun {
    std::vector<float> out_buf, lse;
};

ForwardRun device_forward(Context& ctx, const Problem& p, const DeviceProblem& t,
                          const std::vector<float>& out_init, const ops::AttentionParams* params,
                          Tensor* out_keep = nullptr, Tensor* lse_keep = nullptr) {
    const std::size_t rows = static_cast<std::size_t>(p.c.B) * p.c.H * p.c.Tq;
    test::Guarded out = test::guarded(ctx, p.o_size), lse = test::guarded(ctx, rows);
    test::upload_guarded(ctx, out, out_init);
    test::upload_guarded(ctx, lse, {});
    ops::attention_forward(ctx, p.desc, out.view, lse.view, t.q, t.k, t.v, t.mask_ptr(), params);
    ForwardRun r;
    r.out_buf = test::download_guarded(ctx, out);
    r.lse = test::download_guarded(ctx, lse);
    if (out_keep)
        *out_keep = out.view;
    if (lse_keep)
        *lse_keep = lse.view;
    return r;
}

// Compares lse, where rows with every key masked must be exactly -inf.
::testing::AssertionResult lse_close(std::vector<float> got, Vec ref) {
    for (std::size_t i = 0; i < ref.size(); ++i)
        if (ref[i] == kNegInf) {
            if (!(std::isinf(got[i]) && got[i] < 0))
                return ::testing::AssertionFailure()
                       << "lse[" << i << "] of a fully masked row is " << got[i] << ", not -inf";
            got[i] = 0;
            ref[i] = 0;
        }
    return test::all_close(got, ref, 2e-5, 2e-5);
}

// Every gradient/output value of the last batch item (all keys masked) must be exactly 0.
::testing::AssertionResult item_is_zero(const Vec& got, const Case& c, int T) {
    const std::size_t per_item = static_cast<std::size_t>(T) * c.H * c.D;
    for (std::size_t i = (c.B - 1) * per_item; i < c.B * per_item; ++i)
        if (got[i] != 0.0)
            return ::testing::AssertionFailure()
                   << "fully masked item has value " << got[i] << " at logical " << i;
    return ::testing::AssertionSuccess();
}

std::string case_name(const ::testing::TestParamInfo<Case>& info) {
    return info.param.name;
}

const Case kCases[] = {
    {"B1H1_T1_D16", 1, 1, 1, 1, 16, Layout::tight, Mask::none, 0},
    {"B2H2_T7_D32", 2, 2, 7, 7, 32, Layout::tight, Mask::none, 0},
    {"B1H4_T63_D32_scale1", 1, 4, 63, 63, 32, Layout::tight, Mask::none, 1.f},
    {"B3H3_Tq65_Tk130_D64_mask", 3, 3, 65, 130, 64, Layout::tight, Mask::random, 0},
    {"B2H1_Tq130_Tk7_D16_emptyitem", 2, 1, 130, 7, 16, Layout::tight, Mask::empty_item, 0},
    {"B1H2_Tq130_Tk65_D64_padded", 1, 2, 130, 65, 64, Layout::padded, Mask::none, 0.3f},
    {"B3H2_Tq7_Tk130_D32_padded_mask", 3, 2, 7, 130, 32, Layout::padded, Mask::random, 0},
    {"B2H4_T65_D32_fused", 2, 4, 65, 65, 32, Layout::fused, Mask::none, 0},
    {"B2H2_T130_D64_fused_emptyitem", 2, 2, 130, 130, 64, Layout::fused, Mask::empty_item, 0},
    {"B1H3_Tq1_Tk63_D16_mask", 1, 3, 1, 63, 16, Layout::tight, Mask::random, 0},
    // Head dim 128, the widest supported: per-row accumulators and tiles twice those of D64.
    {"B1H1_T1_D128", 1, 1, 1, 1, 128, Layout::tight, Mask::none, 0},
    {"B2H2_Tq37_Tk70_D128_mask", 2, 2, 37, 70, 128, Layout::tight, Mask::random, 0},
    {"B1H2_Tq65_Tk33_D128_padded", 1, 2, 65, 33, 128, Layout::padded, Mask::none, 0.2f},
    {"B2H1_T33_D128_fused_emptyitem", 2, 1, 33, 33, 128, Layout::fused, Mask::empty_item, 0},
};

class AttentionCase : public ::testing::TestWithParam<Case> {};

void check_forward(const Case& c, const ops::AttentionParams* params) {
    Context& ctx = test::context();
    const Problem p = make_problem(c, 101);
    const DeviceProblem t = upload(ctx, p);
    const std::vector<float> out_init = test::random_floats(p.o_size, 7);
    const ForwardRun r = device_forward(ctx, p, t, out_init, params);
    const HostForward ref = host_forward(p, p.Q, p.K, p.V);
    const Vec got = logical(r.out_buf, p.o, c.B, c.Tq, c.H, c.D);
    EXPECT_TRUE(test::all_close(as_float(got), ref.out, 5e-6, 2e-5)) << "out";
    EXPECT_TRUE(lse_close(r.lse, ref.lse));
    EXPECT_TRUE(untouched_outside(r.out_buf, out_init, p.o, c.B, c.Tq, c.H, c.D));
    if (c.mask == Mask::empty_item) {
        EXPECT_TRUE(item_is_zero(got, c, c.Tq));
    }

    const ForwardRun again = device_forward(ctx, p, t, out_init, params);
    EXPECT_TRUE(test::bit_identical(again.out_buf, r.out_buf)) << "repeat differs (out)";
    EXPECT_TRUE(test::bit_identical(again.lse, r.lse)) << "repeat differs (lse)";
}

struct BackwardRun {
    std::vector<float> dq, dk, dv; // buffers (fused: all three are the same d_qkv buffer)
};

// Forward then backward on the device with d_out taken from `do_buf` (in out's layout).
BackwardRun device_backward(Context& ctx, const Problem& p, const DeviceProblem& t,
                            const std::vector<float>& do_buf, const ops::AttentionParams* params,
                            const std::vector<float>& grad_init_q,
                            const std::vector<float>& grad_init_k,
                            const std::vector<float>& grad_init_v) {
    Tensor out, lse;
    device_forward(ctx, p, t, std::vector<float>(p.o_size, 0.f), params, &out, &lse);
    Tensor d_out = test::upload(ctx, do_buf);
    test::Guarded gq = test::guarded(ctx, grad_init_q.size());
    test::upload_guarded(ctx, gq, grad_init_q);
    test::Guarded gk = gq, gv = gq;
    if (!p.fused()) {
        gk = test::guarded(ctx, grad_init_k.size());
        gv = test::guarded(ctx, grad_init_v.size());
        test::upload_guarded(ctx, gk, grad_init_k);
        test::upload_guarded(ctx, gv, grad_init_v);
    }
    ops::AttentionWorkspace ws;
    ops::attention_backward(ctx, p.desc, gq.view, gk.view, gv.view, ws, d_out, t.q, t.k, t.v,
                            t.mask_ptr(), out, lse, params);
    BackwardRun r;
    r.dq = test::download_guarded(ctx, gq);
    r.dk = p.fused() ? r.dq : test::download_guarded(ctx, gk);
    r.dv = p.fused() ? r.dq : test::download_guarded(ctx, gv);
    return r;
}

void check_backward(const Case& c, const ops::AttentionParams* params) {
    Context& ctx = test::context();
    const Problem p = make_problem(c, 202);
    const DeviceProblem t = upload(ctx, p);
    const std::vector<float> do_buf = test::random_floats(p.o_size, 9);
    const Vec dO = logical(do_buf, p.o, c.B, c.Tq, c.H, c.D);
    const std::vector<float> init_q = test::random_floats(p.q_buf.size(), 21);
    const std::vector<float> init_k = test::random_floats(p.k_buf.size(), 22);
    const std::vector<float> init_v = test::random_floats(p.v_buf.size(), 23);
    const BackwardRun r = device_backward(ctx, p, t, do_buf, params, init_q, init_k, init_v);
    const HostGrads g = host_backward(p, dO);

    const Vec dQ = logical(r.dq, p.q, c.B, c.Tq, c.H, c.D);
    const Vec dK = logical(r.dk, p.k, c.B, c.Tk, c.H, c.D);
    const Vec dV = logical(r.dv, p.v, c.B, c.Tk, c.H, c.D);
    EXPECT_TRUE(test::all_close(as_float(dQ), g.dQ, 1e-5, 5e-5)) << "d_q";
    EXPECT_TRUE(test::all_close(as_float(dK), g.dK, 1e-5, 5e-5)) << "d_k";
    EXPECT_TRUE(test::all_close(as_float(dV), g.dV, 1e-5, 5e-5)) << "d_v";
    if (!p.fused()) { // (a fused token has no gaps: its q, k and v slices cover it)
        EXPECT_TRUE(untouched_outside(r.dq, init_q, p.q, c.B, c.Tq, c.H, c.D)) << "d_q";
        EXPECT_TRUE(untouched_outside(r.dk, init_k, p.k, c.B, c.Tk, c.H, c.D)) << "d_k";
        EXPECT_TRUE(untouched_outside(r.dv, init_v, p.v, c.B, c.Tk, c.H, c.D)) << "d_v";
    }
    if (c.mask == Mask::empty_item) {
        EXPECT_TRUE(item_is_zero(dQ, c, c.Tq)) << "d_q";
        EXPECT_TRUE(item_is_zero(dK, c, c.Tk)) << "d_k";
        EXPECT_TRUE(item_is_zero(dV, c, c.Tk)) << "d_v";
    }
    if (!p.mask.empty()) // masked keys get exactly zero gradients
        for (int b = 0; b < c.B; ++b)
            for (int j = 0; j < c.Tk; ++j)
                if (!kept(p, b, j))
                    for (int e = 0; e < c.H * c.D; ++e) {
                        const std::size_t i = li(c, b, j, c.Tk, 0, e);
                        ASSERT_EQ(dK[i], 0.0) << "masked key " << j << " of item " << b;
                        ASSERT_EQ(dV[i], 0.0) << "masked key " << j << " of item " << b;
                    }

    const BackwardRun again = device_backward(ctx, p, t, do_buf, params, init_q, init_k, init_v);
    EXPECT_TRUE(test::bit_identical(again.dq, r.dq)) << "repeat differs (d_q)";
    EXPECT_TRUE(test::bit_identical(again.dk, r.dk)) << "repeat differs (d_k)";
    EXPECT_TRUE(test::bit_identical(again.dv, r.dv)) << "repeat differs (d_v)";
}

TEST_P(AttentionCase, ForwardMatchesHost) {
    check_forward(GetParam(), nullptr);
}
TEST_P(AttentionCase, BackwardMatchesAnalyticHost) {
    check_backward(GetParam(), nullptr);
}

INSTANTIATE_TEST_SUITE_P(Shapes, AttentionCase, ::testing::ValuesIn(kCases), case_name);

// The GPU defaults (one row per work-item, local-memory tiles, barriers) run on this device too,
// so the path GPUs take is checked here as well.
ops::AttentionParams gpu_params() {
    DeviceInfo nvidia;
    nvidia.platform_name = "NVIDIA CUDA";
    nvidia.vendor = "NVIDIA Corporation";
    nvidia.name = "NVIDIA H100";
    nvidia.type = CL_DEVICE_TYPE_GPU;
    return ops::attention_default_params(nvidia);
}

const Case kGpuCases[] = {
    {"B3H2_Tq7_Tk130_D32_padded_mask", 3, 2, 7, 130, 32, Layout::padded, Mask::random, 0},
    {"B2H2_T130_D64_fused_emptyitem", 2, 2, 130, 130, 64, Layout::fused, Mask::empty_item, 0},
    {"B2H2_Tq37_Tk70_D128_mask", 2, 2, 37, 70, 128, Layout::tight, Mask::random, 0},
};

class AttentionGpuParams : public ::testing::TestWithParam<Case> {};

TEST_P(AttentionGpuParams, ForwardMatchesHost) {
    const ops::AttentionParams params = gpu_params();
    ASSERT_EQ(params.use_local, 1);
    check_forward(GetParam(), &params);
}
TEST_P(AttentionGpuParams, BackwardMatchesAnalyticHost) {
    const ops::AttentionParams params = gpu_params();
    check_backward(GetParam(), &params);
}

INSTANTIATE_TEST_SUITE_P(LocalTiles, AttentionGpuParams, ::testing::ValuesIn(kGpuCases), case_name);

// The CPU tunables (the struct's defaults: vector tiles, the one-pass backward whose dK/dV kernel
// forms dQ) by name, so that a GPU-like device (oclgrind) checks that path too: dQ written in
// place (8 or more (batch, head) pairs) and through workspace slices summed afterwards (fewer).
const Case kCpuCases[] = {
    {"B3H3_T20_D32_fused_emptyitem", 3, 3, 20, 20, 32, Layout::fused, Mask::empty_item, 0},
    {"B1H2_Tq13_Tk37_D32_padded_mask", 1, 2, 13, 37, 32, Layout::padded, Mask::random, 0},
    {"B2H1_Tq5_Tk3_D64_mask", 2, 1, 5, 3, 64, Layout::tight, Mask::random, 0},
};

class AttentionCpuParams : public ::testing::TestWithParam<Case> {};

TEST_P(AttentionCpuParams, ForwardMatchesHost) {
    const ops::AttentionParams params;
    ASSERT_EQ(params.use_local, 0);
    check_forward(GetParam(), &params);
}
TEST_P(AttentionCpuParams, BackwardMatchesAnalyticHost) {
    const ops::AttentionParams params;
    check_backward(GetParam(), &params);
}

INSTANTIATE_TEST_SUITE_P(VectorTiles, AttentionCpuParams, ::testing::ValuesIn(kCpuCases),
                         case_name);

// Device backward vs central differences of L = sum(out * W) on the double host forward
// (step 1e-3, truncation error ~1e-7): checks the gradient definition itself, masks included.
void check_finite_differences(const Case& c) {
    Context& ctx = test::context();
    const Problem p = make_problem(c, 303);
    const DeviceProblem t = upload(ctx, p);
    const std::vector<float> w_buf = test::random_floats(p.o_size, 31);
    const Vec W = logical(w_buf, p.o, c.B, c.Tq, c.H, c.D);
    const BackwardRun r = device_backward(
        ctx, p, t, w_buf, nullptr, std::vector<float>(p.q_buf.size(), 0.f),
        std::vector<float>(p.k_buf.size(), 0.f), std::vector<float>(p.v_buf.size(), 0.f));
    const double eps = 1e-3;
    Vec Q = p.Q, K = p.K, V = p.V;
    auto fd = [&](Vec& X, int T) {
        Vec grad(X.size());
        for (int b = 0; b < c.B; ++b)
            for (int tok = 0; tok < T; ++tok)
                for (int h = 0; h < c.H; ++h)
                    for (int d = 0; d < c.D; ++d) {
                        const std::size_t i = li(c, b, tok, T, h, d);
                        const double x = X[i];
                        X[i] = x + eps;
                        const double up = host_head_loss(p, Q, K, V, W, b, h);
                        X[i] = x - eps;
                        const double down = host_head_loss(p, Q, K, V, W, b, h);
                        X[i] = x;
                        grad[i] = (up - down) / (2 * eps);
                    }
        return grad;
    };
    const Vec gQ = fd(Q, c.Tq), gK = fd(K, c.Tk), gV = fd(V, c.Tk);
    EXPECT_TRUE(test::all_close(as_float(logical(r.dq, p.q, c.B, c.Tq, c.H, c.D)), gQ, 1e-5, 1e-4))
        << "d_q";
    EXPECT_TRUE(test::all_close(as_float(logical(r.dk, p.k, c.B, c.Tk, c.H, c.D)), gK, 1e-5, 1e-4))
        << "d_k";
    EXPECT_TRUE(test::all_close(as_float(logical(r.dv, p.v, c.B, c.Tk, c.H, c.D)), gV, 1e-5, 1e-4))
        << "d_v";
}

TEST(AttentionFiniteDifferences, SelfAttentionMaskedEmptyItem) {
    check_finite_differences({"fd_self", 2, 2, 13, 13, 16, Layout::tight, Mask::empty_item, 1.f});
}
TEST(AttentionFiniteDifferences, CrossAttentionPaddedMasked) {
    check_finite_differences({"fd_cross", 1, 2, 19, 37, 32, Layout::padded, Mask::random, 0});
}
TEST(AttentionFiniteDifferences, HeadDim128CrossMasked) {
    check_finite_differences({"fd_d128", 1, 1, 5, 9, 128, Layout::padded, Mask::random, 0});
}

// Error paths: every bad argument is rejected before anything reaches the driver.
std::string error_of(const std::function<void()>& f) {
    try {
        f();
    } catch (const InvalidArgument& e) {
        return e.what();
    }
    return "(no InvalidArgument thrown)";
}

struct SmallProblem {
    ops::AttentionDesc d;
    Tensor q, k, v, out, lse, mask;
    SmallProblem(Context& ctx, int head_dim = 32) {
        d.batch = 2;
        d.heads = 2;
        d.q_len = 5;
        d.kv_len = 9;
        d.head_dim = head_dim;
        const int W = d.heads * head_dim;
        q = ctx.tensor({2, 5, W});
        k = ctx.tensor({2, 9, W});
        v = ctx.tensor({2, 9, W});
        out = ctx.tensor({2, 5, W});
        lse = ctx.tensor({2, 2, 5});
        mask = ctx.tensor({2, 9}, DType::i32);
    }
};

TEST(AttentionErrors, UndersizedTensorsAreRejected) {
    Context& ctx = test::context();
    SmallProblem s(ctx);
    Tensor small_q = ctx.tensor({2 * 5 * 64 - 1});
    EXPECT_NE(error_of([&] {
                  ops::attention_forward(ctx, s.d, s.out, s.lse, small_q, s.k, s.v, nullptr);
              }).find("'q'"),
              std::string::npos);
    Tensor small_lse = ctx.tensor({19});
    EXPECT_NE(error_of([&] {
                  ops::attention_forward(ctx, s.d, s.out, small_lse, s.q, s.k, s.v, nullptr);
              }).find("'lse'"),
              std::string::npos);
    Tensor float_mask = ctx.tensor({2, 9});
    EXPECT_NE(error_of([&] {
                  ops::attention_forward(ctx, s.d, s.out, s.lse, s.q, s.k, s.v, &float_mask);
              }).find("'key_mask'"),
              std::string::npos);
    // A token stride with room for the layout of q but a buffer that is one batch item short.
    ops::AttentionDesc strided = s.d;
    strided.q_token_stride = 80;
    EXPECT_NE(error_of([&] {
                  ops::attention_forward(ctx, strided, s.out, s.lse, s.q, s.k, s.v, nullptr);
              }).find("'q'"),
              std::string::npos);
    ops::AttentionWorkspace ws;
    Tensor small_dv = ctx.tensor({2 * 9 * 64 - 3});
    EXPECT_NE(error_of([&] {
                  ops::attention_backward(ctx, s.d, s.q, s.k, small_dv, ws, s.out, s.q, s.k, s.v,
                                          &s.mask, s.out, s.lse);
              }).find("'d_v'"),
              std::string::npos);
}

TEST(AttentionErrors, BadDescriptorsAreRejected) {
    Context& ctx = test::context();
    SmallProblem s(ctx);
    ops::AttentionDesc d = s.d;
    d.head_dim = 48;
    EXPECT_NE(error_of([&] {
                  ops::attention_forward(ctx, d, s.out, s.lse, s.q, s.k, s.v, nullptr);
              }).find("head_dim 48 is unsupported"),
              std::string::npos);
    d = s.d;
    d.k_token_stride = 63;
    EXPECT_NE(error_of([&] {
                  ops::attention_forward(ctx, d, s.out, s.lse, s.q, s.k, s.v, nullptr);
              }).find("k token stride 63"),
              std::string::npos);
    d = s.d;
    d.kv_len = 0;
    EXPECT_NE(error_of([&] {
                  ops::attention_forward(ctx, d, s.out, s.lse, s.q, s.k, s.v, nullptr);
              }).find("must be >= 1"),
              std::string::npos);
    d = s.d;
    d.o_batch_stride = 10;
    EXPECT_NE(error_of([&] {
                  ops::attention_forward(ctx, d, s.out, s.lse, s.q, s.k, s.v, nullptr);
              }).find("overlap"),
              std::string::npos);
    ops::AttentionParams bad;
    bad.rows = 3;
    EXPECT_NE(error_of([&] {
                  ops::attention_forward(ctx, s.d, s.out, s.lse, s.q, s.k, s.v, nullptr, &bad);
              }).find("params.rows"),
              std::string::npos);
}

} // namespace
