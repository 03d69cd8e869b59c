// Renderer kernels (DESIGN.md section 7): one work-item per pixel of N views at W x H, writing
// RGB (albedo * (ambient + diffuse * max(0, n . l))), mask, camera-space depth (z of the hit, 0 for
// background) and world normals. render_sdf sphere-traces the flat CSG layout of
// model/scenes/procedural.hpp; render_mesh casts rays through a flattened BVH of triangles. Both
// colour hits with the solid textures of model/scenes/solid_texture.hpp (solid_albedo).
//
// Work-item g covers view g / (W * H), pixel (i, j) = (g % W, (g / W) % H), whose centre is
// (i + 0.5, j + 0.5). Outputs: rgb, normal [N, H, W, 3]; mask, depth [N, H, W].
// Camera c at cams + 16 c: [0..2] centre, [3..11] M = R^T K^-1 row-major (ray direction =
// normalise(M (u, v, 1))), [12..14] third row of R (camera-space z = r3 . (x - centre)), [15] 0.
// No barriers, so the early returns of out-of-range work-items are safe everywhere.

#define CAM_FLOATS 16
#define HEADER_FLOATS 16
#define PART_FLOATS 28

#ifndef RENDER_STACK
#define RENDER_STACK 64 // BVH traversal stack entries; the host rejects deeper trees
#endif

typedef struct {
    float3 origin, dir;
    float z_per_t; // camera-space depth per unit of t along the unit direction
} Ray;

Ray camera_ray(__global const float* cams, const int view, const int i, const int j) {
    __global const float* c = cams + CAM_FLOATS * view;
    const float u = (float)i + 0.5f, v = (float)j + 0.5f;
    const float3 d = (float3)(c[3] * u + c[4] * v + c[5], c[6] * u + c[7] * v + c[8],
                              c[9] * u + c[10] * v + c[11]);
    Ray r;
    r.origin = (float3)(c[0], c[1], c[2]);
    r.dir = normalize(d);
    r.z_per_t = c[12] * r.dir.x + c[13] * r.dir.y + c[14] * r.dir.z;
    return r;
}

// Lambertian + ambient; light_dir points towards the light (unit).
void write_pixel(__global float* rgb, __global float* mask, __global float* depth,
                 __global float* normal, const int g, const int hit, const float z, const float3 n,
                 const float3 albedo, const float3 light_dir, const float ambient,
                 const float diffuse, const float3 background) {
    float3 colour = background;
    float3 nn = (float3)(0.f, 0.f, 0.f);
    if (hit) {
        nn = n;
        colour = albedo * (ambient + diffuse * fmax(dot(n, light_dir), 0.f));
    }
    rgb[3 * g] = colour.x;
    rgb[3 * g + 1] = colour.y;
    rgb[3 * g + 2] = colour.z;
    normal[3 * g] = nn.x;
    normal[3 * g + 1] = nn.y;
    normal[3 * g + 2] = nn.z;
    mask[g] = hit ? 1.f : 0.f;
    depth[g] = hit ? z : 0.f;
}

// ---------------------------------------------------------------------------------------------
// Solid textures: the float twin of SolidTexture::albedo (model/scenes/solid_texture.cpp), step
// for step, on the flat layout documented in solid_texture.hpp. The lattice hashes are 32-bit
// unsigned integer arithmetic on floor() cells, so they match the host's exactly.

#define TEXTURE_PATTERN_STREAM 64u

uint mix32(uint h) {
    h ^= h >> 16;
    h *= 0x7feb352du;
    h ^= h >> 15;
    h *= 0x846ca68bu;
    h ^= h >> 16;
    return h;
}

uint lattice_hash(const int ix, const int iy, const int iz, const uint seed) {
    uint h = mix32(seed ^ 0x9e3779b9u);
    h = mix32(h ^ (uint)ix);
    h = mix32(h ^ (uint)iy);
    return mix32(h ^ (uint)iz);
}

float hash_unit(const uint h) {
    return (float)(h >> 8) * (1.f / 16777216.f);
}

float gradient_dot(const uint h, const float dx, const float dy, const float dz) {
    const uint b = h & 15u;
    const float u = b < 8u ? dx : dy;
    const float v = b < 4u ? dy : (b == 12u || b == 14u ? dx : dz);
    return ((b & 1u) ? -u : u) + ((b & 2u) ? -v : v);
}

float fade(const float t) {
    return t * t * t * (t * (t * 6.f - 15.f) + 10.f);
}

float gradient_noise(const float3 p, const uint seed) {
    const float3 c = floor(p);
    const int ix = (int)c.x, iy = (int)c.y, iz = (int)c.z;
    const float3 f = p - c;
    const float3 w = (float3)(fade(f.x), fade(f.y), fade(f.z));
#define CORNER(i, j, k)                                                                            \
    gradient_dot(lattice_hash(ix + i, iy + j, iz + k, seed), f.x - i, f.y - j, f.z - k)
    const float x00 = mix(CORNER(0, 0, 0), CORNER(1, 0, 0), w.x);
    const float x10 = mix(CORNER(0, 1, 0), CORNER(1, 1, 0), w.x);
    const float x01 = mix(CORNER(0, 0, 1), CORNER(1, 0, 1), w.x);
    const float x11 = mix(CORNER(0, 1, 1), CORNER(1, 1, 1), w.x);
#undef CORNER
    return mix(mix(x00, x10, w.y), mix(x01, x11, w.y), w.z);
}

float fbm(float3 p, const int octaves, const float gain, const uint seed) {
    float sum = 0.f, norm = 0.f, amplitude = 1.f;
    for (int k = 0; k < octaves; ++k) {
        sum += amplitude * gradient_noise(p, seed + (uint)k);
        norm += amplitude;
        amplitude *= gain;
        p = 2.f * p + (float3)(0.31f, 0.53f, 0.71f);
    }
    return sum / norm;
}

// Cells, dots or grid lines at pattern coordinate q (kinds 3, 4, 5).
float texture_pattern(const int kind, const float3 q, const float feature, const uint seed) {
    const float3 c = floor(q);
    const float3 f = q - c;
    const uint h = lattice_hash((int)c.x, (int)c.y, (int)c.z, seed + TEXTURE_PATTERN_STREAM);
    if (kind == 3)
        return hash_unit(h);
    if (kind == 4) {
        const float reach = 0.5f - feature;
        const float3 u =
            (float3)((float)(h & 1023u), (float)((h >> 10) & 1023u), (float)((h >> 20) & 1023u)) /
            1023.f;
        const float3 d = f - (0.5f + reach * (2.f * u - 1.f));
        const float radius = feature * (0.7f + 0.1f * (float)(h >> 30));
        return d.x * d.x + d.y * d.y + d.z * d.z < radius * radius
                   ? 0.55f + 0.45f * hash_unit(mix32(h))
                   : 0.f;
    }
    const float3 e = fmin(f, 1.f - f);
    return fmin(e.x, fmin(e.y, e.z)) < feature ? 1.f : 0.f;
}

float3 solid_albedo(__constant const float* t, const float3 x) {
    const int kind = (int)t[0];
    const float3 c0 = (float3)(t[12], t[13], t[14]);
    if (kind == 0)
        return c0;
    const float3 c1 = (float3)(t[16], t[17], t[18]), c2 = (float3)(t[20], t[21], t[22]);
    const float3 u =
        (float3)(t[24] * x.x + t[25] * x.y + t[26] * x.z, t[28] * x.x + t[29] * x.y + t[30] * x.z,
                 t[32] * x.x + t[33] * x.y + t[34] * x.z);
    const float3 offset = (float3)(t[36], t[37], t[38]);
    const uint seed = (uint)t[9];
    const float detail = t[7];
    const float n_raw = fbm(t[2] * u + offset, (int)t[1], t[4], seed);
    const float n = 0.5f + 0.5f * t[5] * n_raw;
    const float3 q = t[3] * u + offset + t[6] * n_raw;
    float s = n;
    if (kind == 2)
        s = (1.f - detail) * (0.5f + 0.5f * sin(M_PI_F * q.x)) + detail * n;
    else if (kind != 1)
        s = (1.f - detail) * texture_pattern(kind, q, t[8], seed) + detail * n;
    s = clamp(s, 0.f, 1.f);
    return s < 0.5f ? c0 + (c1 - c0) * (2.f * s) : c1 + (c2 - c1) * (2.f * s - 1.f);
}

// ---------------------------------------------------------------------------------------------
// Procedural SDFs. The formulas are those of model/scenes/primitives.cpp, in float.

float seg_dist(const float2 p, const float2 a, const float2 b) {
    const float2 ab = b - a;
    const float len2 = dot(ab, ab);
    const float s = len2 > 0.f ? clamp(dot(p - a, ab) / len2, 0.f, 1.f) : 0.f;
    return length(p - (a + s * ab));
}

float primitive_sdf(const int type, const float4 a, const float3 p) {
    switch (type) {
    case 0: // sphere
        return length(p) - a.x;
    case 1: { // box
        const float3 q = fabs(p) - a.xyz;
        return length(fmax(q, (float3)(0.f))) + fmin(fmax(q.x, fmax(q.y, q.z)), 0.f);
    }
    case 2: { // capsule
        const float z = clamp(p.z, -a.x, a.x);
        return length((float3)(p.x, p.y, p.z - z)) - a.y;
    }
    case 3: { // cylinder
        const float2 d = (float2)(length(p.xy) - a.x, fabs(p.z) - a.y);
        return fmin(fmax(d.x, d.y), 0.f) + length(fmax(d, (float2)(0.f)));
    }
    case 4: // torus
        return length((float2)(length(p.xy) - a.x, p.z)) - a.y;
    default: { // cone: meridian triangle (0,-h), (r,-h), (0,h)
        const float r = a.x, h = a.y;
        const float2 q = (float2)(length(p.xy), p.z);
        const float dist = fmin(seg_dist(q, (float2)(0.f, -h), (float2)(r, -h)),
                                seg_dist(q, (float2)(r, -h), (float2)(0.f, h)));
        const int inside = fabs(q.y) <= h && q.x <= r * (h - q.y) / (2.f * h);
        return inside ? -dist : dist;
    }
    }
}

// The CSG distance (left to right: union = min, subtract = max(d, -d_i)) and the part whose
// surface it is, as ProceduralObject::evaluate_with_part.
float scene_sdf(__constant const float* scene, const int parts, const float3 x, int* part) {
    float d = 0.f;
    int best = 0;
    for (int k = 0; k < parts; ++k) {
        __constant const float* q = scene + HEADER_FLOATS + PART_FLOATS * k;
        const float3 rel = x - (float3)(q[8], q[9], q[10]);
        const float3 p = (float3)(q[12] * rel.x + q[13] * rel.y + q[14] * rel.z,
                                  q[16] * rel.x + q[17] * rel.y + q[18] * rel.z,
                                  q[20] * rel.x + q[21] * rel.y + q[22] * rel.z);
        const float dk = primitive_sdf((int)q[0], (float4)(q[4], q[5], q[6], q[7]), p);
        if (k == 0) {
            d = dk;
        } else if ((int)q[1] == 0) {
            if (dk < d) {
                d = dk;
                best = k;
            }
        } else if (-dk > d) {
            d = -dk;
            best = k;
        }
    }
    *part = best;
    return d;
}

float3 scene_albedo(__constant const float* scene, const int parts, const int part,
                    const float3 x) {
    const int mode = (int)scene[1];
    if (mode == 4)
        return solid_albedo(scene + HEADER_FLOATS + PART_FLOATS * parts, x);
    const float freq = scene[2];
    const float3 a = (float3)(scene[4], scene[5], scene[6]);
    const float3 b = (float3)(scene[8], scene[9], scene[10]);
    if (mode == 1) {
        __constant const float* q = scene + HEADER_FLOATS + PART_FLOATS * part;
        return (float3)(q[24], q[25], q[26]);
    }
    if (mode == 2) {
        const float3 cell = floor(freq * x);
        const long parity = ((long)cell.x + (long)cell.y + (long)cell.z) & 1;
        return parity ? b : a;
    }
    if (mode == 3) {
        const float3 s = (float3)(scene[12], scene[13], scene[14]);
        const long band = (long)floor(freq * dot(s, x));
        return (band & 1) ? b : a;
    }
    return a;
}

// Sphere tracing clipped to the sphere |x| <= bound: march t += d(x) from where the ray enters
// it until d < hit_eps (hit), t leaves the sphere or max_steps pass (miss). Normals are the
// normalised tetrahedral differences of d with step normal_eps.
__kernel void render_sdf(__global float* restrict rgb, const uint rgb_off,         // [N, H, W, 3]
                         __global float* restrict mask, const uint mask_off,       // [N, H, W]
                         __global float* restrict depth, const uint depth_off,     // [N, H, W]
                         __global float* restrict normal, const uint normal_off,   // [N, H, W, 3]
                         __global const float* restrict cams, const uint cams_off, // [N, 16]
                         __constant const float* scene, const uint scene_off,      // flat layout
                         const int parts, const int W, const int H, const int N,
                         const int max_steps, const float hit_eps, const float normal_eps,
                         const float bound, const float lx, const float ly, const float lz,
                         const float ambient, const float diffuse, const float bg_r,
                         const float bg_g, const float bg_b) {
    rgb += rgb_off;
    mask += mask_off;
    depth += depth_off;
    normal += normal_off;
    cams += cams_off;
    scene += scene_off;
    const int g = get_global_id(0);
    if (g >= W * H * N)
        return;
    const int view = g / (W * H), pix = g % (W * H);
    const Ray r = camera_ray(cams, view, pix % W, pix / W);

    int hit = 0, part = 0;
    float t = 0.f;
    const float b = dot(r.origin, r.dir);
    const float disc = b * b - (dot(r.origin, r.origin) - bound * bound);
    if (disc > 0.f) {
        const float s = sqrt(disc);
        const float t_exit = -b + s;
        t = fmax(-b - s, 0.f);
        for (int step = 0; step < max_steps && t <= t_exit; ++step) {
            const float d = scene_sdf(scene, parts, r.origin + t * r.dir, &part);
            if (d < hit_eps) {
                hit = 1;
                break;
            }
            t += d;
        }
    }
    float3 n = (float3)(0.f);
    float3 albedo = (float3)(0.f);
    if (hit) {
        const float3 x = r.origin + t * r.dir;
        const float e = normal_eps;
        int ignored;
        const float3 k0 = (float3)(1.f, -1.f, -1.f), k1 = (float3)(-1.f, -1.f, 1.f),
                     k2 = (float3)(-1.f, 1.f, -1.f), k3 = (float3)(1.f, 1.f, 1.f);
        const float3 grad = k0 * scene_sdf(scene, parts, x + e * k0, &ignored) +
                            k1 * scene_sdf(scene, parts, x + e * k1, &ignored) +
                            k2 * scene_sdf(scene, parts, x + e * k2, &ignored) +
                            k3 * scene_sdf(scene, parts, x + e * k3, &ignored);
        const float len = length(grad);
        n = len > 0.f ? grad / len : (float3)(0.f);
        albedo = scene_albedo(scene, parts, part, x);
    }
    write_pixel(rgb, mask, depth, normal, g, hit, t * r.z_per_t, n, albedo, (float3)(lx, ly, lz),
                ambient, diffuse, (float3)(bg_r, bg_g, bg_b));
}

// ---------------------------------------------------------------------------------------------
// Triangle meshes. Node k: boxes[8k..8k+2] lo, [8k+4..8k+6] hi; refs[2k] first, refs[2k+1] count.
// A leaf (count > 0) holds triangle slots [first, first + count); an inner node has its left child
// at k + 1 and its right child at first (depth-first order, as model/geometry/bvh.hpp).
// Triangle slot s: tris[12s..] = a, e1 = b - a, e2 = c - a (float4 each, w unused);
// vnormals[12s..] = the unit normals at a, b, c (used when smooth != 0; else the face normal).
// texture: a solid texture (40 floats) evaluated at the world hit point.

// Entry distance of the ray into a box, or INFINITY when it misses or enters beyond t_max.
float box_entry(__global const float* box, const float3 o, const float3 inv, const float t_max) {
    const float3 lo = ((float3)(box[0], box[1], box[2]) - o) * inv;
    const float3 hi = ((float3)(box[4], box[5], box[6]) - o) * inv;
    const float3 tmin = fmin(lo, hi), tmax = fmax(lo, hi);
    const float t0 = fmax(fmax(tmin.x, tmin.y), fmax(tmin.z, 0.f));
    const float t1 = fmin(fmin(tmax.x, tmax.y), fmin(tmax.z, t_max));
    return t0 <= t1 ? t0 : INFINITY;
}

__kernel void render_mesh(__global float* restrict rgb, const uint rgb_off,         // [N, H, W, 3]
                          __global float* restrict mask, const uint mask_off,       // [N, H, W]
                          __global float* restrict depth, const uint depth_off,     // [N, H, W]
                          __global float* restrict normal, const uint normal_off,   // [N, H, W, 3]
                          __global const float* restrict cams, const uint cams_off, // [N, 16]
                          __global const float* restrict boxes, const uint boxes_off, // [nodes, 8]
                          __global const int* restrict refs, const uint refs_off,     // [nodes, 2]
                          __global const float* restrict tris, const uint tris_off,   // [slots, 12]
                          __global const float* restrict vnormals,
                          const uint vnormals_off,                                 // [slots, 12]
                          __constant const float* texture, const uint texture_off, // [40]
                          const int W, const int H, const int N, const int smooth, const float lx,
                          const float ly, const float lz, const float ambient, const float diffuse,
                          const float bg_r, const float bg_g, const float bg_b) {
    rgb += rgb_off;
    mask += mask_off;
    depth += depth_off;
    normal += normal_off;
    cams += cams_off;
    boxes += boxes_off;
    refs += refs_off;
    tris += tris_off;
    vnormals += vnormals_off;
    texture += texture_off;
    const int g = get_global_id(0);
    if (g >= W * H * N)
        return;
    const int view = g / (W * H), pix = g % (W * H);
    const Ray r = camera_ray(cams, view, pix % W, pix / W);
    // Zero components give +-INFINITY, which the slab test handles (NaN only for a ray lying
    // exactly in a slab plane, where fmin/fmax pick the other operand).
    const float3 inv = (float3)(1.f) / r.dir;

    float t_best = INFINITY, u_best = 0.f, v_best = 0.f;
    int slot_best = -1;
    int stack[RENDER_STACK];
    int top = 0;
    int node = box_entry(boxes, r.origin, inv, INFINITY) < INFINITY ? 0 : -1;
    while (true) {
        if (node < 0) {
            // Pop; a node whose box lies beyond a hit found since it was pushed is skipped.
            if (top == 0)
                break;
            node = stack[--top];
            if (box_entry(boxes + 8 * node, r.origin, inv, t_best) == INFINITY) {
                node = -1;
                continue;
            }
        }
        const int first = refs[2 * node], count = refs[2 * node + 1];
        if (count > 0) {
            for (int s = first; s < first + count; ++s) { // Moller-Trumbore, both sides
                __global const float* tr = tris + 12 * s;
                const float3 a = (float3)(tr[0], tr[1], tr[2]);
                const float3 e1 = (float3)(tr[4], tr[5], tr[6]);
                const float3 e2 = (float3)(tr[8], tr[9], tr[10]);
                const float3 pv = cross(r.dir, e2);
                const float det = dot(e1, pv);
                if (det == 0.f)
                    continue;
                const float inv_det = 1.f / det;
                const float3 tv = r.origin - a;
                const float u = dot(tv, pv) * inv_det;
                if (u < 0.f || u > 1.f)
                    continue;
                const float3 qv = cross(tv, e1);
                const float v = dot(r.dir, qv) * inv_det;
                if (v < 0.f || u + v > 1.f)
                    continue;
                const float tt = dot(e2, qv) * inv_det;
                if (tt > 0.f && tt < t_best) {
                    t_best = tt;
                    u_best = u;
                    v_best = v;
                    slot_best = s;
                }
            }
            node = -1;
        } else {
            // Visit the nearer child first; the farther one waits on the stack. An ordered walk
            // holds at most depth - 1 entries, and the host rejects trees deeper than the stack.
            const int left = node + 1, right = first;
            const float tl = box_entry(boxes + 8 * left, r.origin, inv, t_best);
            const float tr = box_entry(boxes + 8 * right, r.origin, inv, t_best);
            const int hit_l = tl < INFINITY, hit_r = tr < INFINITY;
            if (hit_l && hit_r) {
                if (top < RENDER_STACK)
                    stack[top++] = tl <= tr ? right : left;
                node = tl <= tr ? left : right;
            } else {
                node = hit_l ? left : hit_r ? right : -1;
            }
        }
    }

    const int hit = slot_best >= 0;
    float3 n = (float3)(0.f);
    float3 albedo = (float3)(0.f);
    if (hit) {
        albedo = solid_albedo(texture, r.origin + t_best * r.dir);
        __global const float* tr = tris + 12 * slot_best;
        if (smooth) {
            __global const float* vn = vnormals + 12 * slot_best;
            const float w = 1.f - u_best - v_best;
            n = normalize(w * (float3)(vn[0], vn[1], vn[2]) +
                          u_best * (float3)(vn[4], vn[5], vn[6]) +
                          v_best * (float3)(vn[8], vn[9], vn[10]));
        } else {
            n = normalize(cross((float3)(tr[4], tr[5], tr[6]), (float3)(tr[8], tr[9], tr[10])));
        }
    }
    write_pixel(rgb, mask, depth, normal, g, hit, t_best * r.z_per_t, n, albedo,
                (float3)(lx, ly, lz), ambient, diffuse, (float3)(bg_r, bg_g, bg_b));
}
