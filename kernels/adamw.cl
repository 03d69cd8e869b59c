// AdamW update over a flat parameter arena (Loshchilov & Hutter: decoupled weight decay), one
// pass reading param, grad, m, v and writing param, m, v. The gradient can be scaled by a device
// scalar (the clipping factor from reduce.cl), so a training step needs no host round trip.

#ifndef AW_VEC
#define AW_VEC 8 // floats per work-item (vector loads): 1, 2, 4, 8 or 16
#endif

#define AW_CAT_(a, b) a##b
#define AW_CAT(a, b) AW_CAT_(a, b)
#if AW_VEC == 1
typedef float floatv;
#define LOADV(p) (*(p))
#define STOREV(v, p) (*(p) = (v))
#else
typedef AW_CAT(float, AW_VEC) floatv;
#define LOADV(p) AW_CAT(vload, AW_VEC)(0, (p))
#define STOREV(v, p) AW_CAT(vstore, AW_VEC)((v), 0, (p))
#endif

// Loads the count < AW_VEC valid elements at p into a vector padded with zeros, and stores them
// back: the tail of the arena then runs the same vector code (zeros are harmless in the update).
floatv load_tail(__global const float* p, const int count) {
    float b[AW_VEC];
    for (int j = 0; j < AW_VEC; ++j)
        b[j] = j < count ? p[j] : 0.f;
    return LOADV(b);
}
void store_tail(const floatv x, __global float* p, const int count) {
    float b[AW_VEC];
    STOREV(x, b);
    for (int j = 0; j < count; ++j)
        p[j] = b[j];
}

// g = grad * gscale; m = b1 m + (1 - b1) g; v = b2 v + (1 - b2) g^2;
// param -= lr * ((m / bc1) / (sqrt(v / bc2) + eps) + weight_decay * param), bc = 1 - beta^step.
// inv_bc1 = 1 / bc1 and inv_bc2 = 1 / bc2 come from the host, which knows the step number.
__kernel void adamw_step(__global float* restrict param,
                         const uint param_off,                         // [n] updated in place
                         __global float* restrict m, const uint m_off, // [n] first moment
                         __global float* restrict v, const uint v_off, // [n] second moment
                         __global const float* restrict grad, const uint grad_off, // [n]
                         __global const float* restrict grad_scale,
                         const uint grad_scale_off, // [1], read if use_scale
                         const int n, const float lr, const float beta1, const float beta2,
                         const float eps, const float weight_decay, const float inv_bc1,
                         const float inv_bc2, const int use_scale) {
    param += param_off;
    m += m_off;
    v += v_off;
    grad += grad_off;
    grad_scale += grad_scale_off;
    const int i0 = get_global_id(0) * AW_VEC;
    if (i0 >= n)
        return;
    const float gscale = use_scale ? grad_scale[0] : 1.f;
    const int count = min(AW_VEC, n - i0);
    const int full = count == AW_VEC;
    const floatv p = full ? LOADV(param + i0) : load_tail(param + i0, count);
    const floatv g = (full ? LOADV(grad + i0) : load_tail(grad + i0, count)) * gscale;
    const floatv mo = full ? LOADV(m + i0) : load_tail(m + i0, count);
    const floatv ve = full ? LOADV(v + i0) : load_tail(v + i0, count);

    const floatv m_new = beta1 * mo + (1.f - beta1) * g;
    const floatv v_new = beta2 * ve + (1.f - beta2) * g * g;
    const floatv p_new =
        p - lr * ((m_new * inv_bc1) / (sqrt(v_new * inv_bc2) + eps) + weight_decay * p);
    if (full) {
        STOREV(p_new, param + i0);
        STOREV(m_new, m + i0);
        STOREV(v_new, v + i0);
    } else {
        store_tail(p_new, param + i0, count);
        store_tail(m_new, m + i0, count);
        store_tail(v_new, v + i0, count);
    }
}
