// Pointwise activations over flat f32 arrays, forward and backward (the backward takes the
// pre-activation input and assigns d_in = d_out * f'(in)): GELU with the tanh approximation,
// SiLU, and softplus with a sharpness beta. Each work-item handles ACT_VEC consecutive elements
// with vector math; the last partial vector is padded through a private array. Outputs may alias
// inputs (each element is read and written by the same work-item).

#ifndef ACT_VEC
#define ACT_VEC 8 // floats per work-item (vector math): 1, 2, 4, 8 or 16
#endif

#define ACT_CAT_(a, b) a##b
#define ACT_CAT(a, b) ACT_CAT_(a, b)
#if ACT_VEC == 1
typedef float floatv;
#define LOADV(p) (*(p))
#define STOREV(v, p) (*(p) = (v))
#else
typedef ACT_CAT(float, ACT_VEC) floatv;
#define LOADV(p) ACT_CAT(vload, ACT_VEC)(0, (p))
#define STOREV(v, p) ACT_CAT(vstore, ACT_VEC)((v), 0, (p))
#endif

// GELU, tanh approximation: 0.5 x (1 + tanh(u)), u = sqrt(2/pi) (x + 0.044715 x^3), with u formed
// as in the GEMM epilogue (gemm.cl: the cube term as one fma). It is evaluated through the identity
// 0.5 (1 + tanh(u)) = sigmoid(2u) = 1 / (1 + exp(-2u)): the tanh form cancels in 1 + tanh(u) for
// x << 0, and PoCL's tanh saturates at -0.99999994 (even for -inf), which would give
// GELU(-100) = -3e-6 and GELU(-1e30) = -3e22 instead of -0.
#define GELU_K0 0.7978845608028654f // sqrt(2 / pi)
#define GELU_K1 0.044715f

floatv gelu(const floatv x) {
    const floatv u = GELU_K0 * fma(GELU_K1 * x, x * x, x);
    return x / (1.f + exp(-2.f * u));
}
// d/dx = s + 2 x s (1 - s) u'(x), s = sigmoid(2u), u' = sqrt(2/pi) (1 + 3 * 0.044715 x^2). The
// s (1 - s) factor is exactly 0 in float beyond |x| = 10 while the polynomial overflows for huge
// |x| (0 * inf = NaN), so the polynomial sees x clamped to [-10, 10].
floatv gelu_grad(const floatv x) {
    const floatv u = GELU_K0 * fma(GELU_K1 * x, x * x, x);
    const floatv s = 1.f / (1.f + exp(-2.f * u));
    const floatv xc = clamp(x, -10.f, 10.f);
    return s + 2.f * xc * s * (1.f - s) * GELU_K0 * (1.f + 3.f * GELU_K1 * xc * xc);
}

// SiLU x * sigmoid(x). For x -> -inf, exp(-x) overflows to inf and x / inf gives -0, not NaN.
floatv silu(const floatv x) {
    return x / (1.f + exp(-x));
}
floatv silu_grad(const floatv x) {
    const floatv s = 1.f / (1.f + exp(-x));
    return s * (1.f + x * (1.f - s));
}

// softplus(x) = log(1 + exp(beta x)) / beta, as max(z, 0) + log1p(exp(-|z|)) with z = beta x, which
// neither overflows for large z nor loses log1p's precision for very negative z.
floatv softplus(const floatv x, const float beta) {
    const floatv z = beta * x;
    return (fmax(z, 0.f) + log1p(exp(-fabs(z)))) / beta;
}
floatv softplus_grad(const floatv x, const float beta) {
    return 1.f / (1.f + exp(-beta * x));
}

// The count < ACT_VEC valid elements at p as a vector padded with zeros, and the way back.
floatv load_tail(__global const float* p, const int count) {
    float b[ACT_VEC];
    for (int j = 0; j < ACT_VEC; ++j)
        b[j] = j < count ? p[j] : 0.f;
    return LOADV(b);
}
void store_tail(const floatv x, __global float* p, const int count) {
    float b[ACT_VEC];
    STOREV(x, b);
    for (int j = 0; j < count; ++j)
        p[j] = b[j];
}

#define ACT_LOAD(p) (count == ACT_VEC ? LOADV((p) + i0) : load_tail((p) + i0, count))
#define ACT_STORE(x, p)                                                                            \
    if (count == ACT_VEC)                                                                          \
        STOREV((x), (p) + i0);                                                                     \
    else                                                                                           \
        store_tail((x), (p) + i0, count)

// Forward: out = f(in). Backward: d_in = d_out * f'(in).
#define FORWARD_KERNEL(name, EXPR)                                                                 \
    __kernel void name(__global float* out, const uint out_off,     /* [n] */                      \
                       __global const float* in, const uint in_off, /* [n] */                      \
                       const int n, const float beta) {                                            \
        out += out_off;                                                                            \
        in += in_off;                                                                              \
        const int i0 = get_global_id(0) * ACT_VEC;                                                 \
        if (i0 >= n)                                                                               \
            return;                                                                                \
        const int count = min(ACT_VEC, n - i0);                                                    \
        const floatv x = ACT_LOAD(in);                                                             \
        ACT_STORE(EXPR, out);                                                                      \
    }
#define BACKWARD_KERNEL(name, EXPR)                                                                \
    __kernel void name(__global float* d_in, const uint d_in_off,         /* [n] assigned */       \
                       __global const float* d_out, const uint d_out_off, /* [n] */                \
                       __global const float* in, const uint in_off, /* [n] pre-activation input */ \
                       const int n, const float beta) {                                            \
        d_in += d_in_off;                                                                          \
        d_out += d_out_off;                                                                        \
        in += in_off;                                                                              \
        const int i0 = get_global_id(0) * ACT_VEC;                                                 \
        if (i0 >= n)                                                                               \
            return;                                                                                \
        const int count = min(ACT_VEC, n - i0);                                                    \
        const floatv x = ACT_LOAD(in);                                                             \
        const floatv dy = ACT_LOAD(d_out);                                                         \
        ACT_STORE(dy*(EXPR), d_in);                                                                \
    }

// beta is used by softplus only; the other kernels take it so all six share one launcher.
FORWARD_KERNEL(gelu_forward, gelu(x))
BACKWARD_KERNEL(gelu_backward, gelu_grad(x))
FORWARD_KERNEL(silu_forward, silu(x))
BACKWARD_KERNEL(silu_backward, silu_grad(x))
FORWARD_KERNEL(softplus_forward, softplus(x, beta))
BACKWARD_KERNEL(softplus_backward, softplus_grad(x, beta))
