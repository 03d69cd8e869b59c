// Elementwise kernels over flat f32 arrays: fill, copy, scaled add, multiply.
// One work-item per element; n is bound-checked because the global size is rounded up.

__kernel void fill_f32(__global float* restrict out, // [n]
                       const float value, const int n) {
    const int i = get_global_id(0);
    if (i < n)
        out[i] = value;
}

__kernel void copy_f32(__global float* restrict out,      // [n]
                       __global const float* restrict in, // [n]
                       const int n) {
    const int i = get_global_id(0);
    if (i < n)
        out[i] = in[i];
}

// out = alpha * a + beta * b (out may alias a or b).
__kernel void axpby_f32(__global float* out,     // [n]
                        __global const float* a, // [n]
                        __global const float* b, // [n]
                        const float alpha, const float beta, const int n) {
    const int i = get_global_id(0);
    if (i < n)
        out[i] = alpha * a[i] + beta * b[i];
}

// out = a * b (out may alias a or b).
__kernel void mul_f32(__global float* out,     // [n]
                      __global const float* a, // [n]
                      __global const float* b, // [n]
                      const int n) {
    const int i = get_global_id(0);
    if (i < n)
        out[i] = a[i] * b[i];
}

// out = alpha * in (out may alias in).
__kernel void scale_f32(__global float* out,      // [n]
                        __global const float* in, // [n]
                        const float alpha, const int n) {
    const int i = get_global_id(0);
    if (i < n)
        out[i] = alpha * in[i];
}
