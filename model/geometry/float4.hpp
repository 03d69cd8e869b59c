// Four float lanes: SSE2 where the compiler targets it (every x86-64), plain arrays elsewhere
// (or with GCRAY_F4_PORTABLE defined, which a test uses to check that path on x86). The BVH's
// float bound tests are written once against this and vectorise where they can. Each variant
// lives in its own inline namespace, so a program may hold both without mixing them up.
#pragma once

#include <algorithm>
#include <cmath>
#include <utility>

#if defined(__SSE2__) && !defined(GCRAY_F4_PORTABLE)
#include <emmintrin.h>
#include <xmmintrin.h>
#endif

#if defined(__SSE2__) && !defined(GCRAY_F4_PORTABLE)
#define GCRAY_F4_SSE2 1
#endif

// For the hottest float-lane functions: a second copy compiled for AVX2 (VEX encoding, three
// operand forms; ~5-9% on the distance walks), picked at load time when the CPU has it. GCC on
// x86-64 Linux (it needs ifunc); elsewhere a no-op.
#if defined(GCRAY_F4_SSE2) && defined(__GNUC__) && !defined(__clang__) && defined(__linux__)
#define GCRAY_LANES_AVX2_CLONE __attribute__((target_clones("avx2", "default")))
#else
#define GCRAY_LANES_AVX2_CLONE
#endif

namespace gcray::geom {

#if defined(GCRAY_F4_SSE2)
inline namespace lanes_sse2 {

struct F4 {
    __m128 v;

    static F4 broadcast(float x) { return {_mm_set1_ps(x)}; }
    static F4 load(const float* p) { return {_mm_loadu_ps(p)}; }
    static F4 zero() { return {_mm_setzero_ps()}; }
    void store(float* p) const { _mm_storeu_ps(p, v); }
};

inline F4 operator+(F4 a, F4 b) {
    return {_mm_add_ps(a.v, b.v)};
}
inline F4 operator-(F4 a, F4 b) {
    return {_mm_sub_ps(a.v, b.v)};
}
inline F4 operator*(F4 a, F4 b) {
    return {_mm_mul_ps(a.v, b.v)};
}
inline F4 max(F4 a, F4 b) {
    return {_mm_max_ps(a.v, b.v)};
}
inline F4 min(F4 a, F4 b) {
    return {_mm_min_ps(a.v, b.v)};
}
inline F4 abs(F4 a) {
    return {_mm_and_ps(a.v, _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff)))};
}
// x where a < b, else 0.
inline F4 where_less(F4 a, F4 b, F4 x) {
    return {_mm_and_ps(_mm_cmplt_ps(a.v, b.v), x.v)};
}
// x where a < b, else y.
inline F4 select_less(F4 a, F4 b, F4 x, F4 y) {
    const __m128 m = _mm_cmplt_ps(a.v, b.v);
    return {_mm_or_ps(_mm_and_ps(m, x.v), _mm_andnot_ps(m, y.v))};
}
// Rows become columns: m[i] lane k <-> m[k] lane i.
inline void transpose(F4 (&m)[4]) {
    _MM_TRANSPOSE4_PS(m[0].v, m[1].v, m[2].v, m[3].v);
}
// Bit k set where a[k] < b[k] (false for NaN).
inline int less_mask(F4 a, F4 b) {
    return _mm_movemask_ps(_mm_cmplt_ps(a.v, b.v));
}

} // namespace lanes_sse2
#else
inline namespace lanes_portable {

struct F4 {
    float v[4];

    static F4 broadcast(float x) { return {{x, x, x, x}}; }
    static F4 load(const float* p) { return {{p[0], p[1], p[2], p[3]}}; }
    static F4 zero() { return broadcast(0.0f); }
    void store(float* p) const { std::copy(v, v + 4, p); }
};

template <typename Op>
F4 lanewise(F4 a, F4 b, Op op) {
    F4 r;
    for (int k = 0; k < 4; ++k)
        r.v[k] = op(a.v[k], b.v[k]);
    return r;
}
inline F4 operator+(F4 a, F4 b) {
    return lanewise(a, b, [](float x, float y) { return x + y; });
}
inline F4 operator-(F4 a, F4 b) {
    return lanewise(a, b, [](float x, float y) { return x - y; });
}
inline F4 operator*(F4 a, F4 b) {
    return lanewise(a, b, [](float x, float y) { return x * y; });
}
// As _mm_max_ps: the second operand where either is NaN.
inline F4 max(F4 a, F4 b) {
    return lanewise(a, b, [](float x, float y) { return x > y ? x : y; });
}
inline F4 min(F4 a, F4 b) {
    return lanewise(a, b, [](float x, float y) { return x < y ? x : y; });
}
inline F4 abs(F4 a) {
    return lanewise(a, a, [](float x, float) { return std::fabs(x); });
}
inline F4 where_less(F4 a, F4 b, F4 x) {
    F4 r;
    for (int k = 0; k < 4; ++k)
        r.v[k] = a.v[k] < b.v[k] ? x.v[k] : 0.0f;
    return r;
}
inline F4 select_less(F4 a, F4 b, F4 x, F4 y) {
    F4 r;
    for (int k = 0; k < 4; ++k)
        r.v[k] = a.v[k] < b.v[k] ? x.v[k] : y.v[k];
    return r;
}
inline void transpose(F4 (&m)[4]) {
    for (int i = 0; i < 4; ++i)
        for (int k = i + 1; k < 4; ++k)
            std::swap(m[i].v[k], m[k].v[i]);
}
inline int less_mask(F4 a, F4 b) {
    int bits = 0;
    for (int k = 0; k < 4; ++k)
        bits |= a.v[k] < b.v[k] ? 1 << k : 0;
    return bits;
}

} // namespace lanes_portable
#endif

} // namespace gcray::geom
