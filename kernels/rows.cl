// Row ops of the model: gathering table rows by index (the view-0 marker embedding, the diffusion
// schedule's coefficients of each sample's timestep) with its deterministic scatter-add backward,
// and per-row scaling by a device vector (per-sample diffusion coefficients when a batch mixes
// timesteps) with its backward, plus out = a[r] x + b[r] y (the forward noising in one launch).
// Range (cols, rows) with one work-item per element unless stated; work-items past the end (global
// sizes are rounded up) return early.

#ifndef RW_LOCAL
#define RW_LOCAL 1 // scale_rows_backward: work-items per row (1, or a power of two: tree reduction)
#endif
#ifndef RW_BLOCK
#define RW_BLOCK 64 // scale_rows_backward: terms per work-item summed into a block sum first
#endif

// out[i, c] = table[idx[i], c], or 0 when idx[i] is outside [0, rows): a bad index never reads
// outside the table.
__kernel void gather_rows(__global float* restrict out, const uint out_off,     // [n, cols]
                          __global const int* restrict idx, const uint idx_off, // [n]
                          __global const float* restrict table,
                          const uint table_off, // [rows, cols]
                          const int n, const int rows, const int cols) {
    out += out_off;
    idx += idx_off;
    table += table_off;
    const int c = get_global_id(0), i = get_global_id(1);
    if (c >= cols || i >= n)
        return;
    const int r = idx[i];
    out[(size_t)i * cols + c] = (r >= 0 && r < rows) ? table[(size_t)r * cols + c] : 0.f;
}

// d_table[r, c] += sum over i with idx[i] == r of d_out[i, c], the terms added in ascending i
// (parameter gradient: accumulates). One work-item per table element scans all n indices:
// O(rows * cols * n) index reads, meant for small tables (a 2-row marker embedding, a schedule of
// T = 100 steps); out-of-range indices contribute nothing, matching gather_rows.
__kernel void scatter_add_rows(__global float* restrict d_table,
                               const uint d_table_off, // [rows, cols]
                               __global const float* restrict d_out,
                               const uint d_out_off,                                 // [n, cols]
                               __global const int* restrict idx, const uint idx_off, // [n]
                               const int n, const int rows, const int cols) {
    d_table += d_table_off;
    d_out += d_out_off;
    idx += idx_off;
    const int c = get_global_id(0), r = get_global_id(1);
    if (c >= cols || r >= rows)
        return;
    float acc = 0.f;
    for (int i = 0; i < n; ++i)
        if (idx[i] == r)
            acc += d_out[(size_t)i * cols + c];
    d_table[(size_t)r * cols + c] += acc;
}

// out[r, c] = s[r] x[r, c] (out may alias x).
__kernel void scale_rows(__global float* out, const uint out_off,            // [rows, cols]
                         __global const float* x, const uint x_off,          // [rows, cols]
                         __global const float* restrict s, const uint s_off, // [rows]
                         const int rows, const int cols) {
    out += out_off;
    x += x_off;
    s += s_off;
    const int c = get_global_id(0), r = get_global_id(1);
    if (c >= cols || r >= rows)
        return;
    const size_t i = (size_t)r * cols + c;
    out[i] = s[r] * x[i];
}

// Backward of scale_rows, one work-group of RW_LOCAL work-items per row (range rows * RW_LOCAL):
// d_x[r, c] = s[r] d_out[r, c] and d_s[r] = sum_c d_out[r, c] x[r, c] (both assigned). Work-item t
// takes columns t, t + RW_LOCAL, ... in order (in blocks), then a fixed tree adds the work-items'
// sums. d_x may alias d_out: each element is read before the same work-item writes it.
__kernel void scale_rows_backward(__global float* d_x, const uint d_x_off,           // [rows, cols]
                                  __global float* restrict d_s, const uint d_s_off,  // [rows]
                                  __global const float* d_out, const uint d_out_off, // [rows, cols]
                                  __global const float* restrict x,
                                  const uint x_off, // [rows, cols]
                                  __global const float* restrict s, const uint s_off, // [rows]
                                  const int rows, const int cols) {
    d_x += d_x_off;
    d_s += d_s_off;
    d_out += d_out_off;
    x += x_off;
    s += s_off;
#if RW_LOCAL > 1
    __local float red[RW_LOCAL];
#endif
    // The launch has exactly `rows` work-groups: no early return ahead of the barriers.
    const int r = get_group_id(0), t = get_local_id(0);
    const float sr = s[r];
    const size_t base = (size_t)r * cols;
    // Block sums of RW_BLOCK terms keep the rounding error near that of a pairwise sum for the
    // long rows of per-sample scaling (a sample's N S^2 7 ray values).
    float acc = 0.f;
    for (int c0 = t; c0 < cols; c0 += RW_BLOCK * RW_LOCAL) {
        const int c1 = min(cols, c0 + RW_BLOCK * RW_LOCAL);
        float block = 0.f;
        for (int c = c0; c < c1; c += RW_LOCAL) {
            const float g = d_out[base + c];
            block += g * x[base + c];
            d_x[base + c] = sr * g;
        }
        acc += block;
    }
#if RW_LOCAL > 1
    red[t] = acc;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (int h = RW_LOCAL / 2; h > 0; h >>= 1) {
        if (t < h)
            red[t] += red[t + h];
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    acc = red[0];
#endif
    if (t == 0)
        d_s[r] = acc;
}

// out[r, c] = a[r] x[r, c] + b[r] y[r, c]: R_t = sqrt(abar_t) R_0 + sqrt(1 - abar_t) eps with
// per-sample coefficients. out may alias x or y.
__kernel void axpby_rows(__global float* out, const uint out_off,            // [rows, cols]
                         __global const float* restrict a, const uint a_off, // [rows]
                         __global const float* x, const uint x_off,          // [rows, cols]
                         __global const float* restrict b, const uint b_off, // [rows]
                         __global const float* y, const uint y_off,          // [rows, cols]
                         const int rows, const int cols) {
    out += out_off;
    a += a_off;
    x += x_off;
    b += b_off;
    y += y_off;
    const int c = get_global_id(0), r = get_global_id(1);
    if (c >= cols || r >= rows)
        return;
    const size_t i = (size_t)r * cols + c;
    out[i] = a[r] * x[i] + b[r] * y[i];
}
