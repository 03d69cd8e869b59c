// Ray ops (kernels/rays.cl, DESIGN.md §1): rays are [n, 7] rows (v[3] unit direction, m[3]
// Plücker moment m = p x v, d depth). The endpoint e = v x m + d v where the ray meets the surface
// (L_surf evaluates the SDF there), its backward, and the fix-up after each reverse diffusion step.
#pragma once

#include "runtime/context.hpp"

namespace gcray::ops {

// endpoints[i] = v_i x m_i + d_i v_i. endpoints must not overlap rays.
void ray_endpoints(Context& ctx, const Tensor& endpoints, // [n, 3]
                   const Tensor& rays,                    // [n, 7]
                   int n);

// d_rays = d(L)/d(rays) for d_endpoints = dL/de (activation gradient: ASSIGNED):
// dv = m x g + d g, dm = g x v, dd = g . v with g = d_endpoints[i]. d_rays must not overlap the
// inputs.
void ray_endpoints_backward(Context& ctx, const Tensor& d_rays, // [n, 7] assigned
                            const Tensor& d_endpoints,          // [n, 3]
                            const Tensor& rays,                 // [n, 7] forward input
                            int n);

// Fix-up after a reverse diffusion step: v <- v / |v|, m <- m - (m . v) v (with the unit v), d
// unchanged. v = (0, 0, 0) becomes (0, 0, 1) (the camera-0 optical axis of the normalised frame)
// and its moment is projected against that; a NaN or infinite direction component gives NaN
// directions and moments. out may be rays itself (in place) but must not partly overlap it.
void ray_fixup(Context& ctx, const Tensor& out, // [n, 7]
               const Tensor& rays,              // [n, 7]
               int n);

} // namespace gcray::ops
