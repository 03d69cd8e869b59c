// bench_attention: the fused attention kernels (forward and backward) beside the composition
// GEMM + softmax + GEMM made of our own kernels and the same composition on the host with
// OpenBLAS sgemm and a host softmax, all measured in one run. Self-attention, batch 1, 4 heads,
// head dim 32 and 64, sequence 64..2048. Forward FLOPs are counted as 4*B*H*T^2*D (the two
// GEMMs), backward as 8*B*H*T^2*D (the four GEMMs of the composition; the fused backward also
// recomputes the scores, which is not counted). Before anything is timed, every implementation
// (the OpenBLAS one included) is checked against a double-precision host attention on as many
// heads as a fixed budget allows (all of them up to T = 1024 at D = 64), and the device ones also
// against the OpenBLAS result on every head; one that fails is reported and not timed, and the
// program exits with 2.
#include "runtime/ops/attention.hpp"
#include "bench/support/bench_util.hpp"

#if __has_include("runtime/ops/gemm.hpp") && __has_include("runtime/ops/softmax.hpp")
#define GCRAY_BENCH_OUR_COMPOSITION 1
#include "runtime/ops/gemm.hpp"
#include "runtime/ops/softmax.hpp"
#else
#define GCRAY_BENCH_OUR_COMPOSITION 0
#endif

#include <cblas.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <vector>

using namespace gcray;

namespace {

const char* kUsage = "usage: bench_attention [--heads N] [--seqs 64,128,...] [--dims 32,64]\n"
                     "                       [--rounds N] [--no-backward] [--fused-only]\n"
                     "                       [common options]\n"
                     "       --params rows,keys,key_rows,queries,work_group,use_local,d_unroll,\n"
                     "                row_vecs,key_vecs   (kernel tunables, see attention.hpp)\n"
                     "Fused attention vs GEMM+softmax+GEMM (ours and OpenBLAS), one run. Each\n"
                     "implementation is timed in N interleaved rounds (default 3) of --reps\n"
                     "repetitions; the best round's median is reported.\n";

struct BenchShape {
    int B = 1, H = 4, T = 0, D = 0;
    int width() const { return H * D; }
    std::size_t tokens() const { return static_cast<std::size_t>(B) * T; }
    double fwd_flops() const { return 4.0 * B * H * double(T) * T * D; }
};

// Host rows split over as many threads as the device has (bench::host_threads()), like
// OpenBLAS's GEMM threads.
template <class RowFn>
void host_rows(int rows, const RowFn& fn) {
    if (rows < 64) {
        for (int r = 0; r < rows; ++r)
            fn(r);
        return;
    }
    bench::parallel_for(static_cast<std::size_t>(rows), [&](std::size_t r0, std::size_t r1) {
        for (std::size_t r = r0; r < r1; ++r)
            fn(static_cast<int>(r));
    });
}

// The host softmax must be a fair peer: the build targets baseline x86-64 and libm's expf is
// scalar, so the row loops below use lane-wise arithmetic only (a polynomial exp and per-lane
// partial max/sum) and are compiled for AVX-512 / AVX2 as well, picked at run time.
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define HOST_SIMD_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define HOST_SIMD_CLONES
#endif
constexpr int kLanes = 16;

// e^x for x <= 0 (relative error ~2e-7): x = n ln2 + r, |r| <= ln2/2, degree-6 Taylor for e^r.
inline float exp_nonpositive(float x) {
    x = x < -87.f ? -87.f : x;
    const float n = (x * 1.44269504f + 12582912.f) - 12582912.f; // round to nearest
    const float r = (x - n * 0.693145751953125f) - n * 1.428606765330187e-6f;
    float p = 1.f / 720.f;
    p = p * r + 1.f / 120.f;
    p = p * r + 1.f / 24.f;
    p = p * r + 1.f / 6.f;
    p = p * r + 0.5f;
    p = p * r + 1.f;
    p = p * r + 1.f;
    const std::int32_t bits = (static_cast<std::int32_t>(n) + 127) * (1 << 23);
    float two_n;
    std::memcpy(&two_n, &bits, sizeof two_n);
    return p * two_n;
}

HOST_SIMD_CLONES void softmax_row(float* row, int n) {
    float part[kLanes];
    for (float& m : part)
        m = -INFINITY;
    int j = 0;
    for (; j + kLanes <= n; j += kLanes)
        for (int l = 0; l < kLanes; ++l)
            part[l] = row[j + l] > part[l] ? row[j + l] : part[l];
    float mx = -INFINITY;
    for (; j < n; ++j)
        mx = std::max(mx, row[j]);
    for (float m : part)
        mx = std::max(mx, m);
    for (float& m : part)
        m = 0.f;
    for (j = 0; j + kLanes <= n; j += kLanes)
        for (int l = 0; l < kLanes; ++l) {
            const float e = exp_nonpositive(row[j + l] - mx);
            row[j + l] = e;
            part[l] += e;
        }
    float sum = 0;
    for (; j < n; ++j)
        sum += row[j] = exp_nonpositive(row[j] - mx);
    for (float x : part)
        sum += x;
    const float inv = 1.f / sum;
    for (j = 0; j < n; ++j)
        row[j] *= inv;
}

// g = scale * p * (g - sum(p * g)).
HOST_SIMD_CLONES void softmax_backward_row(const float* p, float* g, int n, float scale) {
    float part[kLanes] = {};
    int j = 0;
    for (; j + kLanes <= n; j += kLanes)
        for (int l = 0; l < kLanes; ++l)
            part[l] += p[j + l] * g[j + l];
    float dot = 0;
    for (; j < n; ++j)
        dot += p[j] * g[j];
    for (float x : part)
        dot += x;
    for (j = 0; j < n; ++j)
        g[j] = scale * p[j] * (g[j] - dot);
}

// The OpenBLAS composition: S_h = scale Q_h K_h^T, P = softmax(S), O_h = P_h V_h (forward) and
// dV = P^T dO, dP = dO V^T, dS = scale P (dP - rowsum(P dP)), dQ = dS K, dK = dS^T Q (backward).
struct HostComposition {
    BenchShape s;
    float scale;
    std::vector<float> P, dP; // [H, T, T]

    void forward(const float* q, const float* k, const float* v, float* out) {
        const int T = s.T, D = s.D, W = s.width();
        P.resize(static_cast<std::size_t>(s.H) * T * T);
        for (int h = 0; h < s.H; ++h)
            cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, T, T, D, scale, q + h * D, W,
                        k + h * D, W, 0.f, &P[static_cast<std::size_t>(h) * T * T], T);
        host_rows(s.H * T, [&](int r) { softmax_row(&P[static_cast<std::size_t>(r) * T], T); });
        for (int h = 0; h < s.H; ++h)
            cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, T, D, T, 1.f,
                        &P[static_cast<std::size_t>(h) * T * T], T, v + h * D, W, 0.f, out + h * D,
                        W);
    }

    // Uses P from forward().
    void backward(const float* q, const float* k, const float* v, const float* d_out, float* d_q,
                  float* d_k, float* d_v) {
        const int T = s.T, D = s.D, W = s.width();
        dP.resize(P.size());
        for (int h = 0; h < s.H; ++h) {
            const float* Ph = &P[static_cast<std::size_t>(h) * T * T];
            cblas_sgemm(CblasRowMajor, CblasTrans, CblasNoTrans, T, D, T, 1.f, Ph, T, d_out + h * D,
                        W, 0.f, d_v + h * D, W);
            cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, T, T, D, 1.f, d_out + h * D, W,
                        v + h * D, W, 0.f, &dP[static_cast<std::size_t>(h) * T * T], T);
        }
        host_rows(s.H * T, [&](int r) {
            const std::size_t off = static_cast<std::size_t>(r) * T;
            softmax_backward_row(&P[off], &dP[off], T, scale);
        });
        for (int h = 0; h < s.H; ++h) {
            const float* dS = &dP[static_cast<std::size_t>(h) * T * T];
            cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, T, D, T, 1.f, dS, T, k + h * D,
                        W, 0.f, d_q + h * D, W);
            cblas_sgemm(CblasRowMajor, CblasTrans, CblasNoTrans, T, D, T, 1.f, dS, T, q + h * D, W,
                        0.f, d_k + h * D, W);
        }
    }
};

#if GCRAY_BENCH_OUR_COMPOSITION
// The same composition on the device with our GEMM and softmax: per-head matrices are strided
// batches (stride D between heads inside a token row). Our GEMM rejects batch items of C that
// interleave (ldc = H*D with stride D), so its outputs O, dQ, dK, dV are head-major [H, T, D]
// here; a model would still need a transpose back to tokens, which is not counted.
struct DeviceComposition {
    BenchShape s;
    float scale;
    Tensor P, dP;                       // [H, T, T]
    Tensor out_hm, dq_hm, dk_hm, dv_hm; // [H, T, D]

    ops::GemmDesc head_gemm(int M, int N, int K, bool ta, bool tb, int lda, int ldb, int ldc,
                            long sa, long sb, long sc, float alpha) const {
        ops::GemmDesc g;
        g.M = M;
        g.N = N;
        g.K = K;
        g.trans_a = ta;
        g.trans_b = tb;
        g.lda = lda;
        g.ldb = ldb;
        g.ldc = ldc;
        g.batch = s.H;
        g.stride_a = sa;
        g.stride_b = sb;
        g.stride_c = sc;
        g.alpha = alpha;
        return g;
    }

    void forward(Context& ctx, const Tensor& q, const Tensor& k, const Tensor& v) {
        const int T = s.T, D = s.D, W = s.width();
        const long TT = static_cast<long>(T) * T, TD = static_cast<long>(T) * D;
        ops::gemm(ctx, head_gemm(T, T, D, false, true, W, W, T, D, D, TT, scale), P, q, k);
        ops::softmax_forward(ctx, P, P, s.H * T, T);
        ops::gemm(ctx, head_gemm(T, D, T, false, false, T, W, D, TT, D, TD, 1.f), out_hm, P, v);
    }

    // Uses P from forward().
    void backward(Context& ctx, const Tensor& q, const Tensor& k, const Tensor& v,
                  const Tensor& d_out) {
        const int T = s.T, D = s.D, W = s.width();
        const long TT = static_cast<long>(T) * T, TD = static_cast<long>(T) * D;
        ops::gemm(ctx, head_gemm(T, D, T, true, false, T, W, D, TT, D, TD, 1.f), dv_hm, P, d_out);
        ops::gemm(ctx, head_gemm(T, T, D, false, true, W, W, T, D, D, TT, 1.f), dP, d_out, v);
        ops::softmax_backward(ctx, dP, dP, P, s.H * T, T, scale);
        ops::gemm(ctx, head_gemm(T, D, T, false, false, T, W, D, TT, D, TD, 1.f), dq_hm, dP, k);
        ops::gemm(ctx, head_gemm(T, D, T, true, false, T, W, D, TT, D, TD, 1.f), dk_hm, dP, q);
    }
};

// A head-major [H, T, D] result as token-major [T, H * D].
std::vector<float> tokens_from_heads(const std::vector<float>& hm, const BenchShape& s) {
    std::vector<float> t(hm.size());
    for (int h = 0; h < s.H; ++h)
        for (int i = 0; i < s.T; ++i)
            for (int d = 0; d < s.D; ++d)
                t[(static_cast<std::size_t>(i) * s.H + h) * s.D + d] =
                    hm[(static_cast<std::size_t>(h) * s.T + i) * s.D + d];
    return t;
}
#endif

// Double-precision attention of the first `heads` heads (naive softmax per row), forward and
// backward, in the token-major layout cut down to those heads: [T, heads * D]; lse is
// [heads, T]. Independent of both compositions and of the fused kernels.
struct DoubleReference {
    int heads = 0;
    std::vector<double> out, lse, dq, dk, dv;
};

DoubleReference double_reference(const BenchShape& s, int heads, double scale, const float* q,
                                 const float* k, const float* v, const float* d_out) {
    const int T = s.T, D = s.D, W = s.width(), w = heads * D;
    DoubleReference r;
    r.heads = heads;
    const std::size_t n = static_cast<std::size_t>(T) * static_cast<std::size_t>(w);
    r.out.assign(n, 0.0);
    r.dq.assign(n, 0.0);
    r.dk.assign(n, 0.0);
    r.dv.assign(n, 0.0);
    r.lse.assign(static_cast<std::size_t>(heads) * static_cast<std::size_t>(T), 0.0);
    auto at = [](int token, int width, int col) {
        return static_cast<std::size_t>(token) * static_cast<std::size_t>(width) +
               static_cast<std::size_t>(col);
    };
    // Heads are independent and write disjoint columns: one range of heads per thread.
    bench::parallel_for(static_cast<std::size_t>(heads), [&](std::size_t h0, std::size_t h1) {
        std::vector<double> p(static_cast<std::size_t>(T)), dp(p.size());
        for (int h = static_cast<int>(h0); h < static_cast<int>(h1); ++h)
            for (int i = 0; i < T; ++i) {
                const float* qi = q + at(i, W, h * D);
                const float* doi = d_out + at(i, W, h * D);
                double mx = -INFINITY;
                for (int j = 0; j < T; ++j) {
                    const float* kj = k + at(j, W, h * D);
                    double dot = 0;
                    for (int d = 0; d < D; ++d)
                        dot += double(qi[d]) * double(kj[d]);
                    p[j] = dot * scale;
                    mx = std::max(mx, p[j]);
                }
                double sum = 0;
                for (int j = 0; j < T; ++j)
                    sum += p[j] = std::exp(p[j] - mx);
                r.lse[static_cast<std::size_t>(h) * T + i] = mx + std::log(sum);
                double* oi = &r.out[at(i, w, h * D)];
                double delta = 0;
                for (int j = 0; j < T; ++j) {
                    p[j] /= sum;
                    const float* vj = v + at(j, W, h * D);
                    double dot = 0;
                    for (int d = 0; d < D; ++d) {
                        oi[d] += p[j] * double(vj[d]);
                        dot += double(doi[d]) * double(vj[d]);
                    }
                    dp[j] = dot;
                    delta += p[j] * dot;
                }
                double* dqi = &r.dq[at(i, w, h * D)];
                for (int j = 0; j < T; ++j) {
                    const double ds = p[j] * (dp[j] - delta) * scale;
                    const float* kj = k + at(j, W, h * D);
                    double* dkj = &r.dk[at(j, w, h * D)];
                    double* dvj = &r.dv[at(j, w, h * D)];
                    for (int d = 0; d < D; ++d) {
                        dqi[d] += ds * double(kj[d]);
                        dkj[d] += ds * double(qi[d]);
                        dvj[d] += p[j] * double(doi[d]);
                    }
                }
            }
    });
    return r;
}

// Heads the double reference covers: all of them while H * T^2 * D stays within 2^28 (about a
// second of double loops on two cores), else as many as fit, at least one. The OpenBLAS check
// covers every head.
int heads_to_check(const BenchShape& s) {
    const double per_head = double(s.T) * s.T * s.D;
    return std::max(1, std::min(s.H, static_cast<int>(double(1 << 28) / per_head)));
}

// The first `heads` heads of a token-major [T, H * D] tensor: [T, heads * D].
std::vector<float> first_heads(const std::vector<float>& x, const BenchShape& s, int heads) {
    const std::size_t w = static_cast<std::size_t>(heads) * static_cast<std::size_t>(s.D);
    std::vector<float> out(static_cast<std::size_t>(s.T) * w);
    for (int i = 0; i < s.T; ++i)
        std::copy_n(&x[static_cast<std::size_t>(i) * static_cast<std::size_t>(s.width())], w,
                    &out[static_cast<std::size_t>(i) * w]);
    return out;
}

// Tolerance of a float attention against the double one, relative to the largest magnitude of
// the tensor (gradients of long sequences are small everywhere). The outputs sum T weighted
// terms, and the errors seen on PoCL grow like sqrt(T): ~5e-8 sqrt(T) of the largest value for
// every implementation here at D 32 and 64. The bound leaves a factor 10 for other devices' exp
// and summation orders; a wrong mask, scale or tile edge is off by far more.
double attention_tolerance(const BenchShape& s) {
    return 5e-7 * std::sqrt(double(s.T));
}

template <class Ref>
bench::Check check_scaled(const std::vector<float>& got, const std::vector<Ref>& ref, double tol) {
    double scale = 0;
    for (const Ref& x : ref)
        scale = std::max(scale, std::fabs(double(x)));
    return bench::check_close(got, ref, tol * std::max(scale, 1e-30), tol);
}

// One implementation's checks for one pass: against the double reference (checked heads) and,
// for device implementations, against the OpenBLAS composition (every head).
struct Verdict {
    bench::Check vs_f64, vs_openblas;
    bool against_openblas = false;
    bool ok() const { return vs_f64.ok() && (!against_openblas || vs_openblas.ok()); }
};

std::vector<int> parse_list(const std::string& s) {
    std::vector<int> v;
    std::size_t pos = 0;
    while (pos < s.size()) {
        const std::size_t comma = s.find(',', pos);
        v.push_back(std::atoi(s.substr(pos, comma - pos).c_str()));
        if (comma == std::string::npos)
            break;
        pos = comma + 1;
    }
    return v;
}

struct Row {
    const char* pass;
    const char* impl;
    bench::Timing t;
    double flops;
    double fused_ms; // the fused kernel's time for the same pass (NaN when it was not timed)
    Verdict verdict;
    double others; // percent of the machine other processes used while the case was timed
};

void report(bench::Csv& csv, const BenchShape& s, const Row& r) {
    const Verdict& v = r.verdict;
    if (!v.ok()) {
        std::printf("%-4s T=%-5d D=%-3d %-17s MISMATCH, not timed: vs f64 %s", r.pass, s.T, s.D,
                    r.impl, v.vs_f64.describe().c_str());
        if (v.against_openblas)
            std::printf("; vs OpenBLAS %s", v.vs_openblas.describe().c_str());
        std::printf("\n");
        csv.row({r.pass, std::to_string(s.B), std::to_string(s.H), std::to_string(s.T),
                 std::to_string(s.D), r.impl, "", "", "", bench::fmt(v.vs_f64.max_abs, 8),
                 bench::fmt(v.vs_f64.worst, 3),
                 v.against_openblas ? bench::fmt(v.vs_openblas.worst, 3) : "", "0", ""});
        return;
    }
    const double gflops = r.flops / (r.t.median_ms * 1e6);
    const double ratio = r.t.median_ms / r.fused_ms; // > 1: the fused kernel is faster
    char speedup[32] = "     -";                     // the fused kernel failed its check: no ratio
    if (std::isfinite(ratio))
        std::snprintf(speedup, sizeof(speedup), "%6.2fx", ratio);
    std::printf("%-4s T=%-5d D=%-3d %-17s %9.3f ms %8.2f GFLOP/s  fused speedup %s  "
                "check f64 %.2f",
                r.pass, s.T, s.D, r.impl, r.t.median_ms, gflops, speedup, v.vs_f64.worst);
    if (v.against_openblas)
        std::printf(" oblas %.2f", v.vs_openblas.worst);
    std::printf("  others %3.0f%%\n", r.others);
    std::fflush(stdout);
    csv.row({r.pass, std::to_string(s.B), std::to_string(s.H), std::to_string(s.T),
             std::to_string(s.D), r.impl, bench::fmt(r.t.median_ms, 4), bench::fmt(gflops, 2),
             std::isfinite(ratio) ? bench::fmt(ratio, 3) : "", bench::fmt(v.vs_f64.max_abs, 8),
             bench::fmt(v.vs_f64.worst, 3),
             v.against_openblas ? bench::fmt(v.vs_openblas.worst, 3) : "", "1",
             bench::fmt(r.others, 0)});
}

} // namespace

int main(int argc, char** argv) {
    bench::BenchOptions o = bench::parse_options(argc, argv, kUsage);
    std::vector<int> seqs = {64, 128, 256, 512, 1024, 2048}, dims = {32, 64};
    if (o.quick)
        seqs = {128, 512};
    int heads = 4;
    bool backward = true, peers = true;
    int rounds = 3;
    std::optional<ops::AttentionParams> custom;
    for (std::size_t i = 0; i < o.rest.size(); ++i) {
        const std::string& a = o.rest[i];
        const bool has_value = i + 1 < o.rest.size();
        if (a == "--heads" && has_value)
            heads = std::max(1, std::atoi(o.rest[++i].c_str()));
        else if (a == "--seqs" && has_value)
            seqs = parse_list(o.rest[++i]);
        else if (a == "--dims" && has_value)
            dims = parse_list(o.rest[++i]);
        else if (a == "--params" && has_value) {
            const std::vector<int> v = parse_list(o.rest[++i]);
            if (v.size() != 9) {
                std::fprintf(stderr, "--params needs 9 values\n%s", kUsage);
                return 1;
            }
            custom = ops::AttentionParams{v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8]};
        } else if (a == "--no-backward") {
            backward = false;
        } else if (a == "--rounds" && has_value) {
            rounds = std::max(1, std::atoi(o.rest[++i].c_str()));
        } else if (a == "--fused-only") {
            peers = false;
        } else {
            std::fprintf(stderr, "unknown option %s\n%s", a.c_str(), kUsage);
            return 1;
        }
    }

    int mismatches = 0;
    try {
        Context ctx(o.device);
        bench::print_banner(ctx, "attention: fused vs GEMM+softmax+GEMM (ours, OpenBLAS)");
#if !GCRAY_BENCH_OUR_COMPOSITION
        std::printf("# our composition: not built (runtime/ops/gemm.hpp or softmax.hpp missing)\n");
#endif
        const ops::AttentionParams params =
            custom ? *custom : ops::attention_default_params(ctx.device());
        std::printf(
            "# fused params: rows %d keys %d key_rows %d queries %d work_group %d "
            "local %d d_unroll %d row_vecs %d key_vecs %d; best of %d rounds of the median of "
            "%d reps, warmup %d\n",
            params.rows, params.keys, params.key_rows, params.queries, params.work_group,
            params.use_local, params.d_unroll, params.row_vecs, params.key_vecs, rounds, o.reps,
            o.warmup);
        std::printf("# checks before timing: every implementation vs a double-precision host "
                    "attention (out, lse, d_q, d_k, d_v; 'f64'), device ones also vs the OpenBLAS "
                    "composition on every head ('oblas'); numbers are the worst error as a "
                    "fraction of the tolerance (pass <= 1); a failing one is not timed\n");
        bench::Csv csv(o.csv, "pass,batch,heads,seq,head_dim,impl,median_ms,gflops,"
                              "fused_speedup,max_abs_diff_vs_f64,worst_of_tol_vs_f64,"
                              "worst_of_tol_vs_openblas,verified,others_cpu_pct");

        for (int D : dims)
            for (int T : seqs) {
                BenchShape s{1, heads, T, D};
                const std::size_t n = s.tokens() * static_cast<std::size_t>(s.width());
                const float scale = static_cast<float>(1.0 / std::sqrt(double(D)));
                std::mt19937 rng(1234u + static_cast<unsigned>(T * 131 + D));
                std::uniform_real_distribution<float> u(-1.f, 1.f);
                std::vector<float> hq(n), hk(n), hv(n), hdo(n);
                for (auto* vec : {&hq, &hk, &hv, &hdo})
                    for (float& x : *vec)
                        x = u(rng);
                const std::int64_t tok = static_cast<std::int64_t>(s.tokens()), W = s.width();
                Tensor q = ctx.tensor({tok, W}), k = ctx.tensor({tok, W}), v = ctx.tensor({tok, W}),
                       d_out = ctx.tensor({tok, W});
                Tensor out = ctx.tensor({tok, W});
                Tensor lse = ctx.tensor({std::int64_t{s.H}, std::int64_t{T}});
                Tensor dq = ctx.tensor({tok, W}), dk = ctx.tensor({tok, W}),
                       dv = ctx.tensor({tok, W});
                ctx.write(q, hq);
                ctx.write(k, hk);
                ctx.write(v, hv);
                ctx.write(d_out, hdo);
                ops::AttentionDesc desc;
                desc.batch = 1;
                desc.heads = heads;
                desc.q_len = desc.kv_len = T;
                desc.head_dim = D;

                // References first: the double one on the checked heads, the OpenBLAS
                // composition (float, every head) that the device results are also held to.
                const int checked = heads_to_check(s);
                const double tol = attention_tolerance(s);
                const DoubleReference dref = double_reference(s, checked, scale, hq.data(),
                                                              hk.data(), hv.data(), hdo.data());
                std::printf("# T=%d D=%d: f64 reference on %d of %d heads, tolerance %.2e x "
                            "max|ref| + %.2e x |ref|\n",
                            T, D, checked, s.H, tol, tol);
                HostComposition host{s, scale, {}, {}};
                std::vector<float> ob_out(n), ob_dq(n), ob_dk(n), ob_dv(n);
                host.forward(hq.data(), hk.data(), hv.data(), ob_out.data());
                host.backward(hq.data(), hk.data(), hv.data(), hdo.data(), ob_dq.data(),
                              ob_dk.data(), ob_dv.data());

                auto forward_verdict = [&](const std::vector<float>& o_tok,
                                           const std::vector<float>* lse_hm, bool vs_ob) {
                    Verdict r;
                    r.vs_f64 = check_scaled(first_heads(o_tok, s, checked), dref.out, tol);
                    if (lse_hm) {
                        const std::vector<float> l(
                            lse_hm->begin(),
                            lse_hm->begin() + static_cast<std::ptrdiff_t>(dref.lse.size()));
                        r.vs_f64 = bench::worse(r.vs_f64, check_scaled(l, dref.lse, tol));
                    }
                    r.against_openblas = vs_ob;
                    if (vs_ob)
                        r.vs_openblas = check_scaled(o_tok, ob_out, 2 * tol);
                    return r;
                };
                auto backward_verdict = [&](const std::vector<float>& gq,
                                            const std::vector<float>& gk,
                                            const std::vector<float>& gv, bool vs_ob) {
                    Verdict r;
                    r.vs_f64 = bench::worse(
                        bench::worse(check_scaled(first_heads(gq, s, checked), dref.dq, tol),
                                     check_scaled(first_heads(gk, s, checked), dref.dk, tol)),
                        check_scaled(first_heads(gv, s, checked), dref.dv, tol));
                    r.against_openblas = vs_ob;
                    if (vs_ob)
                        r.vs_openblas = bench::worse(bench::worse(check_scaled(gq, ob_dq, 2 * tol),
                                                                  check_scaled(gk, ob_dk, 2 * tol)),
                                                     check_scaled(gv, ob_dv, 2 * tol));
                    return r;
                };

                auto fused_forward = [&] {
                    ops::attention_forward(ctx, desc, out, lse, q, k, v, nullptr, &params);
                };
                ops::AttentionWorkspace ws;
                auto fused_backward = [&] {
                    ops::attention_backward(ctx, desc, dq, dk, dv, ws, d_out, q, k, v, nullptr, out,
                                            lse, &params);
                };
                // Verdicts [pass][impl]: pass 0 forward, 1 backward; impl 0 fused, 1 ours
                // composed, 2 OpenBLAS composed.
                Verdict verdict[2][3];
                fused_forward();
                const std::vector<float> fused_lse = ctx.read<float>(lse);
                verdict[0][0] = forward_verdict(ctx.read<float>(out), &fused_lse, true);
                fused_backward();
                verdict[1][0] = backward_verdict(ctx.read<float>(dq), ctx.read<float>(dk),
                                                 ctx.read<float>(dv), true);
                verdict[0][2] = forward_verdict(ob_out, nullptr, false);
                verdict[1][2] = backward_verdict(ob_dq, ob_dk, ob_dv, false);
#if GCRAY_BENCH_OUR_COMPOSITION
                const std::int64_t H64 = s.H, T64 = T, D64 = D;
                DeviceComposition comp{s,
                                       scale,
                                       ctx.tensor({H64, T64, T64}),
                                       ctx.tensor({H64, T64, T64}),
                                       ctx.tensor({H64, T64, D64}),
                                       ctx.tensor({H64, T64, D64}),
                                       ctx.tensor({H64, T64, D64}),
                                       ctx.tensor({H64, T64, D64})};
                auto comp_read = [&](const Tensor& t) {
                    return tokens_from_heads(ctx.read<float>(t), s);
                };
                if (peers) {
                    comp.forward(ctx, q, k, v);
                    verdict[0][1] = forward_verdict(comp_read(comp.out_hm), nullptr, true);
                    comp.backward(ctx, q, k, v, d_out);
                    verdict[1][1] = backward_verdict(comp_read(comp.dq_hm), comp_read(comp.dk_hm),
                                                     comp_read(comp.dv_hm), true);
                }
#endif
                // A backward is timed only when its own forward passed too (it reuses what that
                // forward saved).
                bool run[2][3];
                for (int i = 0; i < 3; ++i) {
                    run[0][i] = verdict[0][i].ok() && (i == 0 || peers);
                    run[1][i] = backward && run[0][i] && verdict[1][i].ok();
                }
#if !GCRAY_BENCH_OUR_COMPOSITION
                run[0][1] = run[1][1] = false;
#endif

                // Rounds of all implementations back to back, keeping each one's best median:
                // the machine is shared, and interleaving exposes all of them to the same load.
                // Each backward reuses what its own forward saved (lse; P for the compositions).
                bench::Timing fwd[3], bwd[3]; // fused, ours, OpenBLAS
                for (bench::Timing* t : {fwd, bwd})
                    for (int i = 0; i < 3; ++i)
                        t[i].median_ms = INFINITY;
                auto keep_best = [](bench::Timing& best, const bench::Timing& t) {
                    if (t.median_ms < best.median_ms)
                        best = t;
                };
                const bench::CpuSnapshot before = bench::cpu_snapshot();
                for (int round = 0; round < rounds; ++round) {
                    if (run[0][0])
                        keep_best(fwd[0], bench::time_device(ctx, fused_forward, o.warmup, o.reps));
                    if (run[1][0])
                        keep_best(bwd[0],
                                  bench::time_device(ctx, fused_backward, o.warmup, o.reps));
#if GCRAY_BENCH_OUR_COMPOSITION
                    if (run[0][1])
                        keep_best(fwd[1],
                                  bench::time_device(
                                      ctx, [&] { comp.forward(ctx, q, k, v); }, o.warmup, o.reps));
                    if (run[1][1])
                        keep_best(bwd[1], bench::time_device(
                                              ctx, [&] { comp.backward(ctx, q, k, v, d_out); },
                                              o.warmup, o.reps));
#endif
                    if (run[0][2])
                        keep_best(fwd[2], bench::time_host(
                                              [&] {
                                                  host.forward(hq.data(), hk.data(), hv.data(),
                                                               ob_out.data());
                                              },
                                              o.warmup, o.reps));
                    if (run[1][2])
                        keep_best(bwd[2], bench::time_host(
                                              [&] {
                                                  host.backward(hq.data(), hk.data(), hv.data(),
                                                                hdo.data(), ob_dq.data(),
                                                                ob_dk.data(), ob_dv.data());
                                              },
                                              o.warmup, o.reps));
                }
                const double others = bench::others_percent(before, bench::cpu_snapshot());

                const char* names[3] = {"fused", "ours_composed", "openblas_composed"};
                for (int pass = 0; pass < 2; ++pass) {
                    if (pass == 1 && !backward)
                        continue;
                    const bench::Timing* t = pass == 0 ? fwd : bwd;
                    const double flops = pass == 0 ? s.fwd_flops() : 2.0 * s.fwd_flops();
                    for (int i = 0; i < 3; ++i) {
                        if (i > 0 && !peers)
                            continue;
#if !GCRAY_BENCH_OUR_COMPOSITION
                        if (i == 1)
                            continue;
#endif
                        const Verdict& vd = verdict[pass][i];
                        if (!vd.ok())
                            ++mismatches;
                        if (vd.ok() && !run[pass][i]) { // its forward failed
                            std::printf("%-4s T=%-5d D=%-3d %-17s not timed: its forward failed "
                                        "the check\n",
                                        pass == 0 ? "fwd" : "bwd", T, D, names[i]);
                            continue;
                        }
                        report(csv, s,
                               {pass == 0 ? "fwd" : "bwd", names[i], t[i], flops,
                                run[pass][0] ? t[0].median_ms : NAN, vd, others});
                    }
                }
            }
    } catch (const std::exception& e) {
        std::fprintf(stderr, "bench_attention: %s\n", e.what());
        return 3;
    }
    if (mismatches > 0) {
        std::fprintf(stderr,
                     "bench_attention: %d result(s) failed the check before timing and were not "
                     "timed\n",
                     mismatches);
        return 2;
    }
    return 0;
}
