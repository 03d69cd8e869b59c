// Ray kernels (DESIGN.md §1): a ray is 7 floats (v[3] unit direction, m[3] Plücker moment
// m = p x v, d depth), stored [n, 7]. The endpoint e = v x m + d v (p⊥ = v x m is the point of the
// ray nearest the origin) forward and backward, and the fix-up applied after each reverse
// diffusion step (unit directions, moments orthogonal to them). One work-item per ray; n is
// bound-checked because the global size is rounded up.

// e[i] = v x m + d v.
__kernel void ray_endpoints(__global float* restrict e, const uint e_off,             // [n, 3]
                            __global const float* restrict rays, const uint rays_off, // [n, 7]
                            const int n) {
    e += e_off;
    rays += rays_off;
    const int i = get_global_id(0);
    if (i >= n)
        return;
    __global const float* r = rays + (size_t)i * 7;
    const float3 v = (float3)(r[0], r[1], r[2]), m = (float3)(r[3], r[4], r[5]);
    const float3 p = cross(v, m) + r[6] * v;
    __global float* o = e + (size_t)i * 3;
    o[0] = p.x;
    o[1] = p.y;
    o[2] = p.z;
}

// For L(e) with g = dL/de: dL/dv = m x g + d g, dL/dm = g x v, dL/dd = g . v (assigned).
__kernel void ray_endpoints_backward(__global float* restrict d_rays,
                                     const uint d_rays_off, // [n, 7]
                                     __global const float* restrict d_e,
                                     const uint d_e_off, // [n, 3]
                                     __global const float* restrict rays,
                                     const uint rays_off, // [n, 7]
                                     const int n) {
    d_rays += d_rays_off;
    d_e += d_e_off;
    rays += rays_off;
    const int i = get_global_id(0);
    if (i >= n)
        return;
    __global const float* r = rays + (size_t)i * 7;
    const float3 v = (float3)(r[0], r[1], r[2]), m = (float3)(r[3], r[4], r[5]);
    const float d = r[6];
    __global const float* gp = d_e + (size_t)i * 3;
    const float3 g = (float3)(gp[0], gp[1], gp[2]);
    const float3 dv = cross(m, g) + d * g, dm = cross(g, v);
    __global float* o = d_rays + (size_t)i * 7;
    o[0] = dv.x;
    o[1] = dv.y;
    o[2] = dv.z;
    o[3] = dm.x;
    o[4] = dm.y;
    o[5] = dm.z;
    o[6] = dot(g, v);
}

// Reverse-step fix-up: v <- v / |v|, m <- m - (m . v) v with the unit v, d kept. The direction is
// scaled by its largest component before the norm, so tiny (even subnormal) directions neither
// underflow nor lose precision; v = 0 exactly becomes (0, 0, 1), the camera-0 optical axis of the
// normalised frame (DESIGN.md §4), and its moment is projected against that. A NaN or infinite
// component gives NaN directions and moments, so a broken step stays visible. out may alias rays
// exactly: each work-item reads its whole ray before writing it.
__kernel void ray_fixup(__global float* out, const uint out_off,         // [n, 7]
                        __global const float* rays, const uint rays_off, // [n, 7]
                        const int n) {
    out += out_off;
    rays += rays_off;
    const int i = get_global_id(0);
    if (i >= n)
        return;
    __global const float* r = rays + (size_t)i * 7;
    float3 v = (float3)(r[0], r[1], r[2]);
    const float3 m = (float3)(r[3], r[4], r[5]);
    const float d = r[6];
    const float3 a = fabs(v);
    // fmax drops a NaN operand; a NaN component still reaches v through v / big below.
    const float big = fmax(fmax(a.x, a.y), a.z);
    if (big == 0.f) {
        v = (float3)(0.f, 0.f, 1.f);
    } else {
        v = v / big;
        v = v / sqrt(dot(v, v));
    }
    const float3 mp = m - dot(m, v) * v;
    __global float* o = out + (size_t)i * 7;
    o[0] = v.x;
    o[1] = v.y;
    o[2] = v.z;
    o[3] = mp.x;
    o[4] = mp.y;
    o[5] = mp.z;
    o[6] = d;
}
