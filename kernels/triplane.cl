// Triplane bilinear lookup (runtime/ops/triplane.hpp): forward gather, and a backward whose
// plane gradients are accumulated without float atomics, in an order fixed by the inputs alone.
//
// Layout: a batch of B scenes, planes [B, 3, R, R, C] channel-last, points [B, P, 3], features
// and d_features [B, P, W], all tight: global point q = b P + p belongs to scene b = q / P and
// reads planes + b * 3 R^2 C. Plane 0 = xy, 1 = xz, 2 = yz; for plane (a, b) the texel is
// [row = b][col = a]. Coordinates map to u = a * scale + offset (scale = (R-1)/(2B),
// offset = (R-1)/2), clamped to [0, R-1]; the lower corner is min(floor(u), R-2).
// Work-items that fall past the end of the problem (global sizes are rounded up) return early.

#ifndef TRI_VEC
#define TRI_VEC 4 // channels per vector access: 4 needs C % 4 == 0, 1 serves any C
#endif

#if TRI_VEC == 4
typedef float4 vec_t;
#define LOADV(ptr, i) vload4(0, (ptr) + (i))
#define STOREV(v, ptr, i) vstore4((v), 0, (ptr) + (i))
#define HSUM(v) (((v).x + (v).y) + ((v).z + (v).w))
#elif TRI_VEC == 1
typedef float vec_t;
#define LOADV(ptr, i) ((ptr)[i])
#define STOREV(v, ptr, i) ((ptr)[i] = (v))
#define HSUM(v) (v)
#else
#error "TRI_VEC must be 1 or 4"
#endif

// One axis of a point: lower corner index i0, fraction f in [0, 1], and du/da (0 where the
// coordinate was clamped, because the lookup is constant there). NaN maps to u = 0, so it can
// never index outside the plane.
inline void tri_axis(const float a, const float scale, const float offset, const int R, int* i0,
                     float* f, float* du) {
    const float hi = (float)(R - 1);
    const float u_raw = a * scale + offset;
    const float u = fmin(fmax(u_raw, 0.f), hi);
    const int i = min((int)u, R - 2);
    *i0 = i;
    *f = u - (float)i;
    *du = (u_raw >= 0.f && u_raw <= hi) ? scale : 0.f;
}

// Element offset of texel [row][col] of plane k.
inline int tri_texel(const int k, const int row, const int col, const int R, const int C) {
    return ((k * R + row) * R + col) * C;
}

// The four corners of plane k around (ia, ib) with fractions (fa, fb): offsets of corner 00
// (row ib, col ia); the others are +C (col + 1), +R*C (row + 1), +R*C+C. Weights in that order.
#define TRI_WEIGHTS(fa, fb, w)                                                                     \
    do {                                                                                           \
        (w)[0] = (1.f - (fa)) * (1.f - (fb));                                                      \
        (w)[1] = (fa) * (1.f - (fb));                                                              \
        (w)[2] = (1.f - (fa)) * (fb);                                                              \
        (w)[3] = (fa) * (fb);                                                                      \
    } while (0)

// Per point: the corner-00 offset and four weights of each plane.
inline void tri_point(__global const float* restrict points, const int p, const int R, const int C,
                      const float scale, const float offset, int* o, float* w) {
    int ix, iy, iz;
    float fx, fy, fz, dx, dy, dz;
    tri_axis(points[3 * p + 0], scale, offset, R, &ix, &fx, &dx);
    tri_axis(points[3 * p + 1], scale, offset, R, &iy, &fy, &dy);
    tri_axis(points[3 * p + 2], scale, offset, R, &iz, &fz, &dz);
    o[0] = tri_texel(0, iy, ix, R, C); // xy: col = x, row = y
    o[1] = tri_texel(1, iz, ix, R, C); // xz: col = x, row = z
    o[2] = tri_texel(2, iz, iy, R, C); // yz: col = y, row = z
    TRI_WEIGHTS(fx, fy, w);
    TRI_WEIGHTS(fx, fz, w + 4);
    TRI_WEIGHTS(fy, fz, w + 8);
}

// Bilinear value of plane k at channel c (weights w[4 * k ...]).
#define TRI_LERP(planes, o, w, k, c, RC, C)                                                        \
    ((((w)[4 * (k)] * LOADV(planes, (o)[k] + (c)) +                                                \
       (w)[4 * (k) + 1] * LOADV(planes, (o)[k] + (C) + (c))) +                                     \
      (w)[4 * (k) + 2] * LOADV(planes, (o)[k] + (RC) + (c))) +                                     \
     (w)[4 * (k) + 3] * LOADV(planes, (o)[k] + (RC) + (C) + (c)))

// Forward. Work-item gid handles point gid / groups, channel vectors [g * vpi, g * vpi + vpi) of
// it, g = gid % groups: groups = 1 on CPUs (one item walks a whole texel row), more on GPUs so
// neighbouring items read neighbouring channels.
__kernel void
triplane_forward(__global float* restrict features, const uint features_off,   // [N, C|3C]
                 __global const float* restrict points, const uint points_off, // [N, 3]
                 __global const float* restrict planes, const uint planes_off, // [B, 3, R, R, C]
                 const int P, const int R, const int C, const float scale, const float offset,
                 const int concat, const int vpi, const int groups) {
    planes += planes_off;
    points += points_off;
    features += features_off;
    // Dimension 1 is the scene, so that no work-item divides to find it (an integer division
    // costs a fair share of a lookup on CPUs).
    const int gid = get_global_id(0);
    const int pl = gid / groups; // point within the scene
    if (pl >= P)
        return;
    const int g = gid - pl * groups;
    const int scene = get_global_id(1);
    const int p = scene * P + pl; // point of the batch
    planes += (size_t)scene * (size_t)(3 * R * R * C);
    int o[3];
    float w[12];
    tri_point(points, p, R, C, scale, offset, o, w);
    const int RC = R * C;
    const int nv = C / TRI_VEC;
    const int v_end = min(nv, (g + 1) * vpi);
    if (concat) {
        __global float* out = features + 3 * p * C;
        for (int v = g * vpi; v < v_end; ++v) {
            const int c = v * TRI_VEC;
            STOREV(TRI_LERP(planes, o, w, 0, c, RC, C), out, c);
            STOREV(TRI_LERP(planes, o, w, 1, c, RC, C), out, C + c);
            STOREV(TRI_LERP(planes, o, w, 2, c, RC, C), out, 2 * C + c);
        }
    } else {
        __global float* out = features + p * C;
        for (int v = g * vpi; v < v_end; ++v) {
            const int c = v * TRI_VEC;
            const vec_t s =
                (TRI_LERP(planes, o, w, 0, c, RC, C) + TRI_LERP(planes, o, w, 1, c, RC, C)) +
                TRI_LERP(planes, o, w, 2, c, RC, C);
            STOREV(s, out, c);
        }
    }
}

// d_points[p] = d<features[p], d_features[p]>/d points[p], assigned. One work-item per point.
// For plane (a, b): d value / d fa = (1-fb)(t01 - t00) + fb (t11 - t10),
//                   d value / d fb = (1-fa)(t10 - t00) + fa (t11 - t01).
__kernel void triplane_backward_points(
    __global float* restrict d_points, const uint d_points_off,           // [N, 3]
    __global const float* restrict d_features, const uint d_features_off, // [N, C|3C]
    __global const float* restrict points, const uint points_off,         // [N, 3]
    __global const float* restrict planes, const uint planes_off,         // [B, 3, R, R, C]
    const int P, const int R, const int C, const float scale, const float offset,
    const int concat) {
    planes += planes_off;
    points += points_off;
    d_features += d_features_off;
    d_points += d_points_off;
    const int pl = get_global_id(0); // point within the scene; dimension 1 is the scene
    if (pl >= P)
        return;
    const int scene = get_global_id(1);
    const int p = scene * P + pl; // point of the batch
    planes += (size_t)scene * (size_t)(3 * R * R * C);
    int ia[3], ib[3];
    float fa[3], fb[3], dx, dy, dz;
    int ix, iy, iz;
    float fx, fy, fz;
    tri_axis(points[3 * p + 0], scale, offset, R, &ix, &fx, &dx);
    tri_axis(points[3 * p + 1], scale, offset, R, &iy, &fy, &dy);
    tri_axis(points[3 * p + 2], scale, offset, R, &iz, &fz, &dz);
    ia[0] = ix, ib[0] = iy, fa[0] = fx, fb[0] = fy;
    ia[1] = ix, ib[1] = iz, fa[1] = fx, fb[1] = fz;
    ia[2] = iy, ib[2] = iz, fa[2] = fy, fb[2] = fz;
    const int W = concat ? 3 * C : C;
    const int RC = R * C;
    float ga[3], gb[3];
    for (int k = 0; k < 3; ++k) {
        const int o = tri_texel(k, ib[k], ia[k], R, C);
        __global const float* df = d_features + p * W + (concat ? k * C : 0);
        vec_t sa = 0.f, sb = 0.f;
        for (int c = 0; c < C; c += TRI_VEC) {
            const vec_t t00 = LOADV(planes, o + c), t01 = LOADV(planes, o + C + c);
            const vec_t t10 = LOADV(planes, o + RC + c), t11 = LOADV(planes, o + RC + C + c);
            const vec_t g = LOADV(df, c);
            sa += g * ((1.f - fb[k]) * (t01 - t00) + fb[k] * (t11 - t10));
            sb += g * ((1.f - fa[k]) * (t10 - t00) + fa[k] * (t11 - t01));
        }
        ga[k] = HSUM(sa);
        gb[k] = HSUM(sb);
    }
    d_points[3 * p + 0] = (ga[0] + ga[1]) * dx;
    d_points[3 * p + 1] = (gb[0] + ga[2]) * dy;
    d_points[3 * p + 2] = (gb[1] + gb[2]) * dz;
}

// ---- Backward into the planes, scheme "stream" (CPUs) ----
// Work-item gid = (s * blocks + b) * groups + g streams the points of block b of scene s in
// ascending order and adds their contributions to channel vectors [g * vpi, g * vpi + vpi) of its
// own target: scene s of d_planes for block 0, partial copy s * (blocks - 1) + b - 1 otherwise.
// Every target element has exactly one writer, which visits its points in a fixed order, so the
// sums are bit-identical run to run. With with_points (only when groups == 1, so the item sees
// every channel) it also assigns d_points of its points, reusing the weights and d_features it has
// loaded anyway.
__kernel void triplane_backward_stream(
    __global float* restrict d_points, const uint d_points_off, // [N, 3] or unused
    __global float* d_planes, const uint d_planes_off,          // [B, 3, R, R, C]
    __global float* partial, const uint partial_off,            // [B, blocks - 1, 3, R, R, C]
    __global const float* restrict d_features, const uint d_features_off, // [N, C|3C]
    __global const float* restrict points, const uint points_off,         // [N, 3]
    __global const float* restrict planes, const uint planes_off,         // [B, 3, R, R, C]
    const int B, const int P, const int R, const int C, const float scale, const float offset,
    const int concat, const int vpi, const int groups, const int points_per_block, const int blocks,
    const int with_points) {
    planes += planes_off;
    points += points_off;
    d_features += d_features_off;
    d_planes += d_planes_off;
    partial += partial_off;
    d_points += d_points_off;
    const int gid = get_global_id(0);
    const int sb = gid / groups; // s * blocks + b
    if (sb >= B * blocks)
        return;
    const int g = gid - sb * groups;
    const int s = sb / blocks, b = sb - s * blocks;
    const size_t n = (size_t)(3 * R * R * C);
    planes += (size_t)s * n;
    __global float* target =
        b == 0 ? d_planes + (size_t)s * n
               : partial + ((size_t)s * (size_t)(blocks - 1) + (size_t)(b - 1)) * n;
    const int RC = R * C;
    const int W = concat ? 3 * C : C;
    const int v_begin = g * vpi, v_end = min(C / TRI_VEC, (g + 1) * vpi);
    const int p_end = s * P + min(P, (b + 1) * points_per_block);
    for (int p = s * P + b * points_per_block; p < p_end; ++p) {
        int ix, iy, iz;
        float fx, fy, fz, dx, dy, dz;
        tri_axis(points[3 * p + 0], scale, offset, R, &ix, &fx, &dx);
        tri_axis(points[3 * p + 1], scale, offset, R, &iy, &fy, &dy);
        tri_axis(points[3 * p + 2], scale, offset, R, &iz, &fz, &dz);
        const int o[3] = {tri_texel(0, iy, ix, R, C), tri_texel(1, iz, ix, R, C),
                          tri_texel(2, iz, iy, R, C)};
        const float fa[3] = {fx, fx, fy}, fb[3] = {fy, fz, fz};
        float w[12];
        TRI_WEIGHTS(fx, fy, w);
        TRI_WEIGHTS(fx, fz, w + 4);
        TRI_WEIGHTS(fy, fz, w + 8);
        __global const float* df = d_features + p * W;
        vec_t sa[3] = {0.f, 0.f, 0.f}, sb[3] = {0.f, 0.f, 0.f};
        for (int v = v_begin; v < v_end; ++v) {
            const int c = v * TRI_VEC;
            for (int k = 0; k < 3; ++k) {
                const vec_t d = LOADV(df, (concat ? k * C : 0) + c);
                const int t = o[k] + c;
                STOREV(LOADV(target, t) + w[4 * k] * d, target, t);
                STOREV(LOADV(target, t + C) + w[4 * k + 1] * d, target, t + C);
                STOREV(LOADV(target, t + RC) + w[4 * k + 2] * d, target, t + RC);
                STOREV(LOADV(target, t + RC + C) + w[4 * k + 3] * d, target, t + RC + C);
                if (with_points) {
                    const vec_t t00 = LOADV(planes, t), t01 = LOADV(planes, t + C);
                    const vec_t t10 = LOADV(planes, t + RC), t11 = LOADV(planes, t + RC + C);
                    sa[k] += d * ((1.f - fb[k]) * (t01 - t00) + fb[k] * (t11 - t10));
                    sb[k] += d * ((1.f - fa[k]) * (t10 - t00) + fa[k] * (t11 - t01));
                }
            }
        }
        if (with_points) {
            d_points[3 * p + 0] = (HSUM(sa[0]) + HSUM(sa[1])) * dx;
            d_points[3 * p + 1] = (HSUM(sb[0]) + HSUM(sa[2])) * dy;
            d_points[3 * p + 2] = (HSUM(sb[1]) + HSUM(sb[2])) * dz;
        }
    }
}

// d_planes[s][i] += partial[s][0][i] + partial[s][1][i] + ... in copy order (n = 3 R R C). The
// scene is dimension 1 of the range, so no work-item divides (an integer division per element
// costs as much as the sum itself on CPUs).
__kernel void triplane_reduce_partials(__global float* restrict d_planes,
                                       const uint d_planes_off, // [B, n]
                                       __global const float* restrict partial,
                                       const uint partial_off, // [B, copies, n]
                                       const int n, const int copies) {
    d_planes += d_planes_off;
    partial += partial_off;
    const int i = get_global_id(0);
    if (i >= n)
        return;
    const size_t scene = get_global_id(1);
    __global const float* src = partial + scene * (size_t)copies * (size_t)n + (size_t)i;
    float s = 0.f;
    for (int b = 0; b < copies; ++b)
        s += src[(size_t)b * (size_t)n];
    d_planes[scene * (size_t)n + (size_t)i] += s;
}

// ---- Backward into the planes, scheme "sort" (GPUs) ----
// Each (global point p of scene s = p / P, plane k) falls in one bilinear cell, keyed by its
// corner-00 texel key = ((s * 3 + k) * R + ib) * R + ia (ia, ib <= R - 2) among K = 3 B R R keys
// (a texel's index in d_planes [B, 3, R, R] is its key's form). A stable counting sort
// lists, per cell, the points in ascending order; a texel then gathers from its (up to) four
// cells in fixed order. Integer counts are exact in any order; only the float sums need the
// fixed order, and they get it from the sort.

// The cell key of plane k of global point p (P points per scene).
inline int tri_cell(__global const float* restrict points, const int p, const int k, const int P,
                    const int R, const float scale, const float offset) {
    const int a_axis = k == 2 ? 1 : 0, b_axis = k == 0 ? 1 : 2;
    int ia, ib;
    float f, du;
    tri_axis(points[3 * p + a_axis], scale, offset, R, &ia, &f, &du);
    tri_axis(points[3 * p + b_axis], scale, offset, R, &ib, &f, &du);
    return ((p / P * 3 + k) * R + ib) * R + ia;
}

__kernel void triplane_zero_i32(__global int* restrict out, const uint out_off, // [n]
                                const int n) {
    out += out_off;
    const int i = get_global_id(0);
    if (i < n)
        out[i] = 0;
}

// counts[b, key] = number of (p, k) of block b in cell key. One work-item per block.
// Blocks cut the N = B P points of the whole batch.
__kernel void triplane_sort_count(__global int* restrict counts,
                                  const uint counts_off, // [blocks, K], zeroed
                                  __global const float* restrict points,
                                  const uint points_off, // [N, 3]
                                  const int N, const int P, const int R, const float scale,
                                  const float offset, const int points_per_block,
                                  const int blocks) {
    points += points_off;
    counts += counts_off;
    const int b = get_global_id(0);
    if (b >= blocks)
        return;
    __global int* row = counts + (size_t)b * (size_t)(3 * (N / P) * R * R);
    const int p_end = min(N, (b + 1) * points_per_block);
    for (int p = b * points_per_block; p < p_end; ++p)
        for (int k = 0; k < 3; ++k)
            ++row[tri_cell(points, p, k, P, R, scale, offset)];
}

// Per key, down the blocks: counts[b, key] becomes the number of entries of key in blocks < b,
// totals[key] the number in all blocks. One work-item per key.
__kernel void triplane_sort_column_scan(__global int* restrict counts,
                                        const uint counts_off, // [blocks, K]
                                        __global int* restrict totals, const uint totals_off, // [K]
                                        const int K, const int blocks) {
    counts += counts_off;
    totals += totals_off;
    const int key = get_global_id(0);
    if (key >= K)
        return;
    int run = 0;
    for (int b = 0; b < blocks; ++b) {
        const size_t i = (size_t)b * (size_t)K + (size_t)key;
        const int c = counts[i];
        counts[i] = run;
        run += c;
    }
    totals[key] = run;
}

// In place: start[0..K) becomes the exclusive prefix sum of the totals it holds, start[K] the
// total. One work-group; item i scans a contiguous chunk, the chunk sums are scanned in local
// memory by item 0.
__kernel void triplane_sort_key_scan(__global int* restrict start, const uint start_off, // [K + 1]
                                     __local int* chunk_sums, // [local size]
                                     const int K) {
    start += start_off;
    const int lid = get_local_id(0), L = get_local_size(0);
    const int per = (K + L - 1) / L;
    const int lo = min(K, lid * per), hi = min(K, lo + per);
    int s = 0;
    for (int i = lo; i < hi; ++i)
        s += start[i];
    chunk_sums[lid] = s;
    barrier(CLK_LOCAL_MEM_FENCE);
    if (lid == 0) {
        int run = 0;
        for (int i = 0; i < L; ++i) {
            const int c = chunk_sums[i];
            chunk_sums[i] = run;
            run += c;
        }
        start[K] = run;
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    int run = chunk_sums[lid];
    for (int i = lo; i < hi; ++i) {
        const int c = start[i];
        start[i] = run;
        run += c;
    }
}

// sorted[start[key] + (entries of key in earlier blocks) + rank in block] = p: a stable scatter,
// points in ascending order inside every cell. One work-item per block, walking it in order.
__kernel void
triplane_sort_scatter(__global int* restrict sorted, const uint sorted_off, // [3 N]
                      __global int* restrict counts, const uint counts_off, // [blocks, K] cursors
                      __global const int* restrict start, const uint start_off,     // [K + 1]
                      __global const float* restrict points, const uint points_off, // [N, 3]
                      const int N, const int P, const int R, const float scale, const float offset,
                      const int points_per_block, const int blocks) {
    points += points_off;
    counts += counts_off;
    start += start_off;
    sorted += sorted_off;
    const int b = get_global_id(0);
    if (b >= blocks)
        return;
    __global int* row = counts + (size_t)b * (size_t)(3 * (N / P) * R * R);
    const int p_end = min(N, (b + 1) * points_per_block);
    for (int p = b * points_per_block; p < p_end; ++p)
        for (int k = 0; k < 3; ++k) {
            const int key = tri_cell(points, p, k, P, R, scale, offset);
            sorted[start[key] + row[key]++] = p;
        }
}

// d_planes[t, c..c+TRI_VEC) += sum of w * d_features over the points of the cells that have t as
// a corner, cells in fixed order and points ascending. gid = t * nv + v (nv = C / TRI_VEC), so
// neighbouring work-items read neighbouring channels of the same texel.
__kernel void
triplane_sort_gather(__global float* restrict d_planes, const uint d_planes_off, // [B, 3, R, R, C]
                     __global const int* restrict start, const uint start_off,   // [K + 1]
                     __global const int* restrict sorted, const uint sorted_off, // [3 N]
                     __global const float* restrict d_features,
                     const uint d_features_off,                                    // [N, C|3C]
                     __global const float* restrict points, const uint points_off, // [N, 3]
                     const int B, const int R, const int C, const float scale, const float offset,
                     const int concat) {
    points += points_off;
    d_features += d_features_off;
    start += start_off;
    sorted += sorted_off;
    d_planes += d_planes_off;
    const int nv = C / TRI_VEC;
    const int gid = get_global_id(0);
    const int t = gid / nv; // texel of the batch: (s * 3 + k) R R + row R + col
    if (t >= 3 * B * R * R)
        return;
    const int c = (gid - t * nv) * TRI_VEC;
    const int sk = t / (R * R); // s * 3 + k
    const int k = sk % 3;
    const int row = (t - sk * R * R) / R, col = t - sk * R * R - row * R;
    const int a_axis = k == 2 ? 1 : 0, b_axis = k == 0 ? 1 : 2;
    const int W = concat ? 3 * C : C;
    const int ch = (concat ? k * C : 0) + c;
    vec_t acc = 0.f;
    // The texel is corner (dr, dc) of cell (row - dr, col - dc): weight fa^dc (1-fa)^(1-dc) ...
    for (int dr = 0; dr < 2; ++dr) {
        const int cr = row - dr;
        if (cr < 0 || cr > R - 2)
            continue;
        for (int dc = 0; dc < 2; ++dc) {
            const int cc = col - dc;
            if (cc < 0 || cc > R - 2)
                continue;
            const int key = (sk * R + cr) * R + cc;
            const int e_end = start[key + 1];
            for (int e = start[key]; e < e_end; ++e) {
                const int p = sorted[e];
                int i;
                float fa, fb, du;
                tri_axis(points[3 * p + a_axis], scale, offset, R, &i, &fa, &du);
                tri_axis(points[3 * p + b_axis], scale, offset, R, &i, &fb, &du);
                const float wa = dc ? fa : 1.f - fa, wb = dr ? fb : 1.f - fb;
                acc += (wa * wb) * LOADV(d_features, p * W + ch);
            }
        }
    }
    const int o = t * C + c;
    STOREV(LOADV(d_planes, o) + acc, d_planes, o);
}
