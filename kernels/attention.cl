// Fused multi-head attention with online softmax (flash-attention style), forward and backward.
// No Tq x Tk matrix is ever stored: the forward makes one pass over key blocks keeping a running
// max and sum per query row; the backward recomputes the probabilities from the saved
// log-sum-exp. The backward is deterministic without atomics: a pre-pass computes
// delta_i = rowsum(dO_i * O_i), one kernel owns query rows (dQ, loops over keys) and one owns key
// rows (dK and dV, loops over queries), so every gradient element has exactly one writer. On
// CPUs (ATT_FUSED_DQ) the key-row kernel forms dQ too, in one pass: each work-item owns a slice
// of dQ partial sums over the key blocks it walks, summed in a fixed order afterwards.
//
// Layout (token-major, so Q/K/V can be read straight out of a fused QKV projection): element d
// of head h of token t of batch item b of tensor X lives at
//   X[x_off + b * x_bs + t * x_ts + h * ATT_HEAD_DIM + d]
// with x_off, x_bs (batch stride) and x_ts (token stride) given per tensor. Gradients use the
// layout of the tensor they belong to (dQ like Q, dO like O, ...). lse and delta are [B, H, Tq].
//
// Vectorisation: a work-item owns ATT_ROW_VECS vectors of ATT_ROWS query rows (forward, dQ) or
// ATT_KEY_VECS vectors of ATT_KROWS key rows (dK/dV), the rows being the lanes; the other side
// (keys, resp. queries) is walked in blocks and broadcast, so every row-wise softmax step is a
// vertical vector operation and the dot products are register-blocked FMAs (each broadcast value
// feeds one FMA per row vector). On CPUs (PoCL) this beats local-memory tiling; GPUs use one row
// per work-item (vector width 1) and stage each block in local memory (ATT_LOCAL).
// Scores are kept in base 2 (scaled by scale * log2(e)) so that exp2 can be used.

#ifndef ATT_HEAD_DIM
#define ATT_HEAD_DIM 32 // D: elements per head; compile-time so the per-row loops unroll
#endif
#ifndef ATT_ROWS
#define ATT_ROWS 16 // query rows per work-item in forward and dQ (vector width: 1, 2, 4, 8, 16)
#endif
#ifndef ATT_KEYS
#define ATT_KEYS 8 // keys per inner block in forward and dQ
#endif
#ifndef ATT_ROW_VECS
#define ATT_ROW_VECS 1 // query-row vectors per work-item in forward and dQ (ATT_ROWS rows each)
#endif
#ifndef ATT_KROWS
#define ATT_KROWS 16 // key rows per work-item in dK/dV (vector width: 1, 2, 4, 8, 16)
#endif
#ifndef ATT_KEY_VECS
#define ATT_KEY_VECS 1 // key-row vectors per work-item in dK/dV (ATT_KROWS rows each)
#endif
#ifndef ATT_QUERIES
#define ATT_QUERIES 8 // queries per inner block in dK/dV
#endif
#ifndef ATT_WG
#define ATT_WG 2 // work-items per work-group along dimension 0 (all kernels)
#endif
#ifndef ATT_D_UNROLL
#define ATT_D_UNROLL 2 // unroll factor of the loops over the head dim (full unrolling bloats code)
#endif
#ifndef ATT_LOCAL
#define ATT_LOCAL 0 // 1: the work-group stages each key (resp. query) block in local memory
#endif
#ifndef ATT_FUSED_DQ
#define ATT_FUSED_DQ 0 // 1: attention_backward_dkv also forms dQ (one backward pass, CPUs)
#endif
#if ATT_FUSED_DQ && ATT_LOCAL
#error "ATT_FUSED_DQ needs ATT_LOCAL 0 (a work-item walks several key blocks on its own)"
#endif

#define D ATT_HEAD_DIM
#define ATT_NK (ATT_KROWS * ATT_KEY_VECS) // keys per work-item (block) in dK/dV
#define ATT_CAT_(a, b) a##b
#define ATT_CAT(a, b) ATT_CAT_(a, b)
#define ATT_LOG2E 1.4426950408889634f
#define ATT_LN2 0.6931471805599453f
// Full unrolling keeps the per-block score and accumulator vectors in registers (compilers do
// not always do it on their own for these nested loops); unknown pragmas are ignored.
#define ATT_UNROLL _Pragma("unroll")
#define ATT_PRAGMA_(x) _Pragma(#x)
#define ATT_PRAGMA(x) ATT_PRAGMA_(x)
#define ATT_UNROLL_D ATT_PRAGMA(unroll ATT_D_UNROLL)

// qvec: ATT_ROWS query rows; kvec: ATT_KROWS key rows. Loads/stores go through private arrays.
#if ATT_ROWS == 1
typedef float qvec;
#define QLOAD(p) (*(p))
#define QSTORE(x, p) (*(p) = (x))
#else
typedef ATT_CAT(float, ATT_ROWS) qvec;
#define QLOAD(p) ATT_CAT(vload, ATT_ROWS)(0, p)
#define QSTORE(x, p) ATT_CAT(vstore, ATT_ROWS)(x, 0, p)
#endif
#if ATT_KROWS == 1
typedef float kvec;
typedef int kivec;
#define KLOAD(p) (*(p))
#define KSTORE(x, p) (*(p) = (x))
#else
typedef ATT_CAT(float, ATT_KROWS) kvec;
typedef ATT_CAT(int, ATT_KROWS) kivec;
#define KLOAD(p) ATT_CAT(vload, ATT_KROWS)(0, p)
#define KSTORE(x, p) ATT_CAT(vstore, ATT_KROWS)(x, 0, p)
#endif

// Whether key j of batch item b takes part (in range and not masked out).
inline int att_key_kept(__global const int* key_mask, int has_mask, int b, int j, int kv_len) {
    if (j >= kv_len)
        return 0;
    return !has_mask || key_mask[b * kv_len + j] != 0;
}

// Gathers LANES rows of one head starting at row r0 (rows past `len` repeat the last row, so
// every load stays in bounds) into D vectors whose lanes are the rows.
#define ATT_GATHER(LOAD, LANES, dst, src, r0, len, ts)                                             \
    for (int d_ = 0; d_ < D; ++d_) {                                                               \
        float lane_[LANES];                                                                        \
        for (int r_ = 0; r_ < LANES; ++r_)                                                         \
            lane_[r_] = (src)[min((r0) + r_, (len)-1) * (ts) + d_];                                \
        dst[d_] = LOAD(lane_);                                                                     \
    }

// Stores D vectors (lanes = rows) to the rows r0.. that exist.
#define ATT_SCATTER(STORE, LANES, src, dst, r0, len, ts, factor)                                   \
    {                                                                                              \
        float rows_[D][LANES];                                                                     \
        for (int d_ = 0; d_ < D; ++d_)                                                             \
            STORE(src[d_] * (factor), rows_[d_]);                                                  \
        for (int r_ = 0; r_ < LANES; ++r_)                                                         \
            if ((r0) + r_ < (len))                                                                 \
                for (int d_ = 0; d_ < D; ++d_)                                                     \
                    (dst)[((r0) + r_) * (ts) + d_] = rows_[d_][r_];                                \
    }

// Forward: out = softmax(scale * Q K^T, masked) V per head; lse = log-sum-exp of the scaled
// scores per query row (natural log), -INFINITY for a row whose keys are all masked (its output
// is 0). Global size: (ceil(q_len / (ATT_ROWS * ATT_ROW_VECS)) rounded up to ATT_WG, B * H).
__kernel void attention_forward(__global const float* restrict q,
                                const uint q_off, // [B, Tq, *] (layout above)
                                __global const float* restrict k, const uint k_off, // [B, Tk, *]
                                __global const float* restrict v, const uint v_off, // [B, Tk, *]
                                __global const int* restrict key_mask,
                                const uint key_mask_off, // [B, Tk] if has_mask
                                __global float* restrict out, const uint out_off, // [B, Tq, *]
                                __global float* restrict lse, const uint lse_off, // [B, H, Tq]
                                const int heads, const int q_len, const int kv_len, const int q_at,
                                const int q_ts, const int q_bs, const int k_at, const int k_ts,
                                const int k_bs, const int v_at, const int v_ts, const int v_bs,
                                const int o_at, const int o_ts, const int o_bs, const int has_mask,
                                const float scale) {
    q += q_off;
    k += k_off;
    v += v_off;
    key_mask += key_mask_off;
    out += out_off;
    lse += lse_off;
    const int bh = get_global_id(1);
    const int b = bh / heads, h = bh - b * heads;
    const int i0 = get_global_id(0) * (ATT_ROWS * ATT_ROW_VECS);
    const float scale2 = scale * ATT_LOG2E;
    __global const float* qp = q + q_at + b * q_bs + h * D;
    __global const float* kp = k + k_at + b * k_bs + h * D;
    __global const float* vp = v + v_at + b * v_bs + h * D;
#if ATT_LOCAL
    __local float k_tile[ATT_KEYS][D], v_tile[ATT_KEYS][D];
#endif

    // Several row vectors per work-item: each key value loaded feeds ATT_ROW_VECS FMAs.
    qvec q_rows[ATT_ROW_VECS][D], acc[ATT_ROW_VECS][D], m[ATT_ROW_VECS], l[ATT_ROW_VECS];
    ATT_UNROLL
    for (int rv = 0; rv < ATT_ROW_VECS; ++rv) {
        ATT_GATHER(QLOAD, ATT_ROWS, q_rows[rv], qp, i0 + rv * ATT_ROWS, q_len, q_ts);
        for (int d = 0; d < D; ++d)
            acc[rv][d] = (qvec)(0.f);
        m[rv] = (qvec)(-INFINITY);
        l[rv] = (qvec)(0.f);
    }

    for (int j0 = 0; j0 < kv_len; j0 += ATT_KEYS) {
        int kept[ATT_KEYS];
#if ATT_LOCAL
        barrier(CLK_LOCAL_MEM_FENCE);
        for (int e = get_local_id(0); e < ATT_KEYS * D; e += ATT_WG) {
            const int jj = e / D, d = e - jj * D, j = min(j0 + jj, kv_len - 1);
            k_tile[jj][d] = kp[j * k_ts + d];
            v_tile[jj][d] = vp[j * v_ts + d];
        }
        barrier(CLK_LOCAL_MEM_FENCE);
#define KEY(jj, d) k_tile[jj][d]
#define VAL(jj, d) v_tile[jj][d]
#else
        // Row pointers, so the loops over d index with 64-bit offsets and no per-element
        // 32-bit index arithmetic.
        __global const float* krow[ATT_KEYS];
        __global const float* vrow[ATT_KEYS];
        ATT_UNROLL
        for (int jj = 0; jj < ATT_KEYS; ++jj) {
            const int j = min(j0 + jj, kv_len - 1);
            krow[jj] = kp + j * k_ts;
            vrow[jj] = vp + j * v_ts;
        }
#define KEY(jj, d) krow[jj][d]
#define VAL(jj, d) vrow[jj][d]
#endif
        ATT_UNROLL
        for (int jj = 0; jj < ATT_KEYS; ++jj)
            kept[jj] = att_key_kept(key_mask, has_mask, b, j0 + jj, kv_len);

        qvec s[ATT_KEYS][ATT_ROW_VECS];
        ATT_UNROLL
        for (int jj = 0; jj < ATT_KEYS; ++jj)
            ATT_UNROLL
        for (int rv = 0; rv < ATT_ROW_VECS; ++rv)
            s[jj][rv] = (qvec)(0.f);
        ATT_UNROLL_D
        for (int d = 0; d < D; ++d) {
            qvec qd[ATT_ROW_VECS];
            ATT_UNROLL
            for (int rv = 0; rv < ATT_ROW_VECS; ++rv)
                qd[rv] = q_rows[rv][d];
            ATT_UNROLL
            for (int jj = 0; jj < ATT_KEYS; ++jj) {
                const qvec kd = (qvec)(KEY(jj, d));
                ATT_UNROLL
                for (int rv = 0; rv < ATT_ROW_VECS; ++rv)
                    s[jj][rv] = fma(qd[rv], kd, s[jj][rv]);
            }
        }
        qvec alpha[ATT_ROW_VECS];
        ATT_UNROLL
        for (int rv = 0; rv < ATT_ROW_VECS; ++rv) {
            qvec m_new = m[rv];
            ATT_UNROLL
            for (int jj = 0; jj < ATT_KEYS; ++jj) {
                s[jj][rv] = kept[jj] ? s[jj][rv] * scale2 : (qvec)(-INFINITY);
                m_new = fmax(m_new, s[jj][rv]);
            }
            // While a row has seen no kept key its max is -inf; shifting by 0 then keeps exp2
            // at 0 instead of NaN.
            const qvec shift = select(m_new, (qvec)(0.f), m_new == (qvec)(-INFINITY));
            alpha[rv] = exp2(m[rv] - shift);
            l[rv] *= alpha[rv];
            ATT_UNROLL
            for (int jj = 0; jj < ATT_KEYS; ++jj) {
                s[jj][rv] = exp2(s[jj][rv] - shift);
                l[rv] += s[jj][rv];
            }
            m[rv] = m_new;
        }
        ATT_UNROLL_D
        for (int d = 0; d < D; ++d) {
            qvec a[ATT_ROW_VECS];
            ATT_UNROLL
            for (int rv = 0; rv < ATT_ROW_VECS; ++rv)
                a[rv] = acc[rv][d] * alpha[rv];
            ATT_UNROLL
            for (int jj = 0; jj < ATT_KEYS; ++jj) {
                const qvec vd = (qvec)(VAL(jj, d));
                ATT_UNROLL
                for (int rv = 0; rv < ATT_ROW_VECS; ++rv)
                    a[rv] = fma(s[jj][rv], vd, a[rv]);
            }
            ATT_UNROLL
            for (int rv = 0; rv < ATT_ROW_VECS; ++rv)
                acc[rv][d] = a[rv];
        }
#undef KEY
#undef VAL
    }

    ATT_UNROLL
    for (int rv = 0; rv < ATT_ROW_VECS; ++rv) {
        const int r0 = i0 + rv * ATT_ROWS;
        if (r0 < q_len) {
            const qvec inv = select((qvec)(1.f) / l[rv], (qvec)(0.f), l[rv] == (qvec)(0.f));
            ATT_SCATTER(QSTORE, ATT_ROWS, acc[rv], out + o_at + b * o_bs + h * D, r0, q_len, o_ts,
                        inv);
            float lse_rows[ATT_ROWS];
            QSTORE(select((m[rv] + log2(l[rv])) * ATT_LN2, (qvec)(-INFINITY), l[rv] == (qvec)(0.f)),
                   lse_rows);
            ATT_UNROLL
            for (int r = 0; r < ATT_ROWS; ++r)
                if (r0 + r < q_len)
                    lse[bh * q_len + r0 + r] = lse_rows[r];
        }
    }
}

// Backward pre-pass: delta[b, h, i] = sum_d dO[b, i, h, d] * O[b, i, h, d].
// Global size: (q_len rounded up to the local size, batch * heads).
__kernel void
attention_backward_delta(__global const float* restrict out, const uint out_off,     // [B, Tq, *]
                         __global const float* restrict d_out, const uint d_out_off, // [B, Tq, *]
                         __global float* restrict delta, const uint delta_off,       // [B, H, Tq]
                         const int heads, const int q_len, const int o_at, const int o_ts,
                         const int o_bs) {
    out += out_off;
    d_out += d_out_off;
    delta += delta_off;
    const int i = get_global_id(0), bh = get_global_id(1);
    if (i >= q_len)
        return;
    const int b = bh / heads, h = bh - b * heads;
    const int base = o_at + b * o_bs + i * o_ts + h * D;
    float sum = 0.f;
    for (int d = 0; d < D; ++d)
        sum = fma(out[base + d], d_out[base + d], sum);
    delta[bh * q_len + i] = sum;
}

// Backward for queries: dQ_i = scale * sum_j P_ij (dP_ij - delta_i) K_j with dP_ij = dO_i . V_j
// and P recomputed from lse. Assigns d_q (layout of q). Global size as the forward.
__kernel void attention_backward_dq(
    __global const float* restrict q, const uint q_off,             // [B, Tq, *]
    __global const float* restrict k, const uint k_off,             // [B, Tk, *]
    __global const float* restrict v, const uint v_off,             // [B, Tk, *]
    __global const int* restrict key_mask, const uint key_mask_off, // [B, Tk] if has_mask
    __global const float* restrict d_out, const uint d_out_off,     // [B, Tq, *] (o layout)
    __global const float* restrict lse, const uint lse_off,         // [B, H, Tq]
    __global const float* restrict delta, const uint delta_off,     // [B, H, Tq]
    __global float* restrict d_q, const uint d_q_off,               // [B, Tq, *] (q layout)
    const int heads, const int q_len, const int kv_len, const int q_at, const int q_ts,
    const int q_bs, const int k_at, const int k_ts, const int k_bs, const int v_at, const int v_ts,
    const int v_bs, const int o_at, const int o_ts, const int o_bs, const int has_mask,
    const float scale) {
    q += q_off;
    k += k_off;
    v += v_off;
    key_mask += key_mask_off;
    d_out += d_out_off;
    lse += lse_off;
    delta += delta_off;
    d_q += d_q_off;
    const int bh = get_global_id(1);
    const int b = bh / heads, h = bh - b * heads;
    const int i0 = get_global_id(0) * (ATT_ROWS * ATT_ROW_VECS);
    const float scale2 = scale * ATT_LOG2E;
    __global const float* qp = q + q_at + b * q_bs + h * D;
    __global const float* kp = k + k_at + b * k_bs + h * D;
    __global const float* vp = v + v_at + b * v_bs + h * D;
    __global const float* dop = d_out + o_at + b * o_bs + h * D;
#if ATT_LOCAL
    __local float k_tile[ATT_KEYS][D], v_tile[ATT_KEYS][D];
#endif

    qvec q_rows[ATT_ROW_VECS][D], do_rows[ATT_ROW_VECS][D], dq[ATT_ROW_VECS][D];
    qvec lse2[ATT_ROW_VECS], dlt[ATT_ROW_VECS];
    ATT_UNROLL
    for (int rv = 0; rv < ATT_ROW_VECS; ++rv) {
        const int r0 = i0 + rv * ATT_ROWS;
        ATT_GATHER(QLOAD, ATT_ROWS, q_rows[rv], qp, r0, q_len, q_ts);
        ATT_GATHER(QLOAD, ATT_ROWS, do_rows[rv], dop, r0, q_len, o_ts);
        float a[ATT_ROWS], c[ATT_ROWS];
        for (int r = 0; r < ATT_ROWS; ++r) {
            const int i = bh * q_len + min(r0 + r, q_len - 1);
            a[r] = lse[i] * ATT_LOG2E;
            c[r] = delta[i];
        }
        lse2[rv] = QLOAD(a);
        dlt[rv] = QLOAD(c);
        for (int d = 0; d < D; ++d)
            dq[rv][d] = (qvec)(0.f);
    }

    for (int j0 = 0; j0 < kv_len; j0 += ATT_KEYS) {
        int kept[ATT_KEYS];
#if ATT_LOCAL
        barrier(CLK_LOCAL_MEM_FENCE);
        for (int e = get_local_id(0); e < ATT_KEYS * D; e += ATT_WG) {
            const int jj = e / D, d = e - jj * D, j = min(j0 + jj, kv_len - 1);
            k_tile[jj][d] = kp[j * k_ts + d];
            v_tile[jj][d] = vp[j * v_ts + d];
        }
        barrier(CLK_LOCAL_MEM_FENCE);
#define KEY(jj, d) k_tile[jj][d]
#define VAL(jj, d) v_tile[jj][d]
#else
        __global const float* krow[ATT_KEYS];
        __global const float* vrow[ATT_KEYS];
        ATT_UNROLL
        for (int jj = 0; jj < ATT_KEYS; ++jj) {
            const int j = min(j0 + jj, kv_len - 1);
            krow[jj] = kp + j * k_ts;
            vrow[jj] = vp + j * v_ts;
        }
#define KEY(jj, d) krow[jj][d]
#define VAL(jj, d) vrow[jj][d]
#endif
        ATT_UNROLL
        for (int jj = 0; jj < ATT_KEYS; ++jj)
            kept[jj] = att_key_kept(key_mask, has_mask, b, j0 + jj, kv_len);

        // Scores in the same summation order as the forward, so P matches it; scores and dP in
        // separate passes over d so that each keeps its accumulators in registers.
        qvec p[ATT_KEYS][ATT_ROW_VECS], dp[ATT_KEYS][ATT_ROW_VECS];
        ATT_UNROLL
        for (int jj = 0; jj < ATT_KEYS; ++jj)
            ATT_UNROLL
        for (int rv = 0; rv < ATT_ROW_VECS; ++rv)
            p[jj][rv] = dp[jj][rv] = (qvec)(0.f);
        ATT_UNROLL_D
        for (int d = 0; d < D; ++d) {
            qvec qd[ATT_ROW_VECS];
            ATT_UNROLL
            for (int rv = 0; rv < ATT_ROW_VECS; ++rv)
                qd[rv] = q_rows[rv][d];
            ATT_UNROLL
            for (int jj = 0; jj < ATT_KEYS; ++jj) {
                const qvec kd = (qvec)(KEY(jj, d));
                ATT_UNROLL
                for (int rv = 0; rv < ATT_ROW_VECS; ++rv)
                    p[jj][rv] = fma(qd[rv], kd, p[jj][rv]);
            }
        }
        ATT_UNROLL_D
        for (int d = 0; d < D; ++d) {
            qvec od[ATT_ROW_VECS];
            ATT_UNROLL
            for (int rv = 0; rv < ATT_ROW_VECS; ++rv)
                od[rv] = do_rows[rv][d];
            ATT_UNROLL
            for (int jj = 0; jj < ATT_KEYS; ++jj) {
                const qvec vd = (qvec)(VAL(jj, d));
                ATT_UNROLL
                for (int rv = 0; rv < ATT_ROW_VECS; ++rv)
                    dp[jj][rv] = fma(od[rv], vd, dp[jj][rv]);
            }
        }
        // Masked keys (and every key of a row with lse = -inf) get P = 0 by selection, never by
        // multiplying an infinity.
        ATT_UNROLL
        for (int jj = 0; jj < ATT_KEYS; ++jj)
            ATT_UNROLL
        for (int rv = 0; rv < ATT_ROW_VECS; ++rv) {
            const qvec e = kept[jj] ? exp2(p[jj][rv] * scale2 - lse2[rv]) : (qvec)(0.f);
            p[jj][rv] = e * (dp[jj][rv] - dlt[rv]); // now dS (without the scale)
        }
        ATT_UNROLL_D
        for (int d = 0; d < D; ++d) {
            qvec a[ATT_ROW_VECS];
            ATT_UNROLL
            for (int rv = 0; rv < ATT_ROW_VECS; ++rv)
                a[rv] = dq[rv][d];
            ATT_UNROLL
            for (int jj = 0; jj < ATT_KEYS; ++jj) {
                const qvec kd = (qvec)(KEY(jj, d));
                ATT_UNROLL
                for (int rv = 0; rv < ATT_ROW_VECS; ++rv)
                    a[rv] = fma(p[jj][rv], kd, a[rv]);
            }
            ATT_UNROLL
            for (int rv = 0; rv < ATT_ROW_VECS; ++rv)
                dq[rv][d] = a[rv];
        }
#undef KEY
#undef VAL
    }

    ATT_UNROLL
    for (int rv = 0; rv < ATT_ROW_VECS; ++rv) {
        const int r0 = i0 + rv * ATT_ROWS;
        if (r0 < q_len)
            ATT_SCATTER(QSTORE, ATT_ROWS, dq[rv], d_q + q_at + b * q_bs + h * D, r0, q_len, q_ts,
                        scale);
    }
}

// Backward for keys and values: dV_j = sum_i P_ij dO_i, dK_j = scale * sum_i dS_ij Q_i with
// dS_ij = P_ij (dO_i . V_j - delta_i). Assigns d_k (layout of k) and d_v (layout of v); masked
// keys get zero gradients. Global size: (ceil(kv_len / (ATT_KROWS * ATT_KEY_VECS)) rounded up
// to ATT_WG, B * H).
// ATT_FUSED_DQ: the same pass also forms dQ = scale * sum_j dS_ij K_j, so the backward needs no
// dQ kernel (which would recompute P and dP). Global size then (slices rounded up to ATT_WG,
// B * H); work-item g takes key blocks g, g + slices, ... and accumulates into slice g of dq_dst,
// element d of head h of query i of item b at dq_dst[dq_at + g * dq_gs + b * dq_bs + i * dq_ts +
// h * D + d]: d_q itself (its layout) when slices = 1, otherwise
// slices of a workspace that attention_backward_dq_reduce sums into d_q.
__kernel void attention_backward_dkv(
    __global const float* restrict q, const uint q_off,             // [B, Tq, *]
    __global const float* restrict k, const uint k_off,             // [B, Tk, *]
    __global const float* restrict v, const uint v_off,             // [B, Tk, *]
    __global const int* restrict key_mask, const uint key_mask_off, // [B, Tk] if has_mask
    __global const float* restrict d_out, const uint d_out_off,     // [B, Tq, *] (o)
    __global const float* restrict lse, const uint lse_off,         // [B, H, Tq]
    __global const float* restrict delta, const uint delta_off,     // [B, H, Tq]
    __global float* restrict d_k, const uint d_k_off,               // [B, Tk, *] (k)
    __global float* restrict d_v, const uint d_v_off,               // [B, Tk, *] (v)
    __global float* restrict dq_dst, const uint dq_dst_off,         // ATT_FUSED_DQ: see above
    const int heads, const int q_len, const int kv_len, const int q_at, const int q_ts,
    const int q_bs, const int k_at, const int k_ts, const int k_bs, const int v_at, const int v_ts,
    const int v_bs, const int o_at, const int o_ts, const int o_bs, const int has_mask,
    const float scale, const int dq_at, const int dq_ts, const int dq_bs, const int dq_gs,
    const int slices) {
    q += q_off;
    k += k_off;
    v += v_off;
    key_mask += key_mask_off;
    d_out += d_out_off;
    lse += lse_off;
    delta += delta_off;
    d_k += d_k_off;
    d_v += d_v_off;
    dq_dst += dq_dst_off;
    const int bh = get_global_id(1);
    const int b = bh / heads, h = bh - b * heads;
    const float scale2 = scale * ATT_LOG2E;
    __global const float* qp = q + q_at + b * q_bs + h * D;
    __global const float* kp = k + k_at + b * k_bs + h * D;
    __global const float* vp = v + v_at + b * v_bs + h * D;
    __global const float* dop = d_out + o_at + b * o_bs + h * D;
    __global const float* lsep = lse + bh * q_len;
    __global const float* dltp = delta + bh * q_len;
#if ATT_LOCAL
    __local float q_tile[ATT_QUERIES][D], do_tile[ATT_QUERIES][D];
    __local float lse_tile[ATT_QUERIES], dlt_tile[ATT_QUERIES];
#endif

#if ATT_FUSED_DQ
    // Work-item g walks key blocks g, g + slices, ... and accumulates their dQ contributions in
    // its own slice (a fixed order: deterministic).
    const int g = get_global_id(0);
    if (g >= slices)
        return;
    __global float* dqp = dq_dst + dq_at + g * dq_gs + b * dq_bs + h * D;
    const int key_blocks = (kv_len + ATT_NK - 1) / ATT_NK;
    for (int kb = g; kb < key_blocks; kb += slices) {
        const int j0 = kb * ATT_NK;
#else
    {
        const int j0 = get_global_id(0) * ATT_NK;
#endif
        kvec k_rows[ATT_KEY_VECS][D], v_rows[ATT_KEY_VECS][D], dk[ATT_KEY_VECS][D],
            dv[ATT_KEY_VECS][D];
        kivec kept[ATT_KEY_VECS];
        ATT_UNROLL
        for (int kv = 0; kv < ATT_KEY_VECS; ++kv) {
            const int r0 = j0 + kv * ATT_KROWS;
            ATT_GATHER(KLOAD, ATT_KROWS, k_rows[kv], kp, r0, kv_len, k_ts);
            ATT_GATHER(KLOAD, ATT_KROWS, v_rows[kv], vp, r0, kv_len, v_ts);
            int flags[ATT_KROWS];
            for (int r = 0; r < ATT_KROWS; ++r)
                flags[r] = att_key_kept(key_mask, has_mask, b, r0 + r, kv_len) ? -1 : 0;
            kept[kv] = KLOAD(flags);
            for (int d = 0; d < D; ++d)
                dk[kv][d] = dv[kv][d] = (kvec)(0.f);
        }

        for (int i0 = 0; i0 < q_len; i0 += ATT_QUERIES) {
#if ATT_LOCAL
            barrier(CLK_LOCAL_MEM_FENCE);
            for (int e = get_local_id(0); e < ATT_QUERIES * D; e += ATT_WG) {
                const int ii = e / D, d = e - ii * D, i = min(i0 + ii, q_len - 1);
                q_tile[ii][d] = qp[i * q_ts + d];
                do_tile[ii][d] = dop[i * o_ts + d];
            }
            for (int ii = get_local_id(0); ii < ATT_QUERIES; ii += ATT_WG) {
                const int i = min(i0 + ii, q_len - 1);
                lse_tile[ii] = lsep[i] * ATT_LOG2E;
                dlt_tile[ii] = dltp[i];
            }
            barrier(CLK_LOCAL_MEM_FENCE);
#define QRY(ii, d) q_tile[ii][d]
#define DOUT(ii, d) do_tile[ii][d]
#define LSE2(ii) lse_tile[ii]
#define DLT(ii) dlt_tile[ii]
#else
            __global const float* qrow[ATT_QUERIES];
            __global const float* orow[ATT_QUERIES];
            int irow[ATT_QUERIES];
            ATT_UNROLL
            for (int ii = 0; ii < ATT_QUERIES; ++ii) {
                const int i = min(i0 + ii, q_len - 1);
                qrow[ii] = qp + i * q_ts;
                orow[ii] = dop + i * o_ts;
                irow[ii] = i;
            }
#define QRY(ii, d) qrow[ii][d]
#define DOUT(ii, d) orow[ii][d]
#define LSE2(ii) (lsep[irow[ii]] * ATT_LOG2E)
#define DLT(ii) dltp[irow[ii]]
#endif
            // Lanes are keys here; the products k.q and v.dO are the same as in the forward and dQ.
            kvec p[ATT_QUERIES][ATT_KEY_VECS], dp[ATT_QUERIES][ATT_KEY_VECS];
            ATT_UNROLL
            for (int ii = 0; ii < ATT_QUERIES; ++ii)
                ATT_UNROLL
            for (int kv = 0; kv < ATT_KEY_VECS; ++kv)
                p[ii][kv] = dp[ii][kv] = (kvec)(0.f);
            ATT_UNROLL_D
            for (int d = 0; d < D; ++d) {
                kvec kd[ATT_KEY_VECS];
                ATT_UNROLL
                for (int kv = 0; kv < ATT_KEY_VECS; ++kv)
                    kd[kv] = k_rows[kv][d];
                ATT_UNROLL
                for (int ii = 0; ii < ATT_QUERIES; ++ii) {
                    const kvec qb = (kvec)(QRY(ii, d));
                    ATT_UNROLL
                    for (int kv = 0; kv < ATT_KEY_VECS; ++kv)
                        p[ii][kv] = fma(qb, kd[kv], p[ii][kv]);
                }
            }
            ATT_UNROLL_D
            for (int d = 0; d < D; ++d) {
                kvec vd[ATT_KEY_VECS];
                ATT_UNROLL
                for (int kv = 0; kv < ATT_KEY_VECS; ++kv)
                    vd[kv] = v_rows[kv][d];
                ATT_UNROLL
                for (int ii = 0; ii < ATT_QUERIES; ++ii) {
                    const kvec ob = (kvec)(DOUT(ii, d));
                    ATT_UNROLL
                    for (int kv = 0; kv < ATT_KEY_VECS; ++kv)
                        dp[ii][kv] = fma(ob, vd[kv], dp[ii][kv]);
                }
            }
            ATT_UNROLL
            for (int ii = 0; ii < ATT_QUERIES; ++ii) {
                const kvec lse2 = (kvec)(LSE2(ii)), dlt = (kvec)(DLT(ii));
                ATT_UNROLL
                for (int kv = 0; kv < ATT_KEY_VECS; ++kv) {
                    const kvec e = exp2(p[ii][kv] * scale2 - lse2);
                    p[ii][kv] = i0 + ii < q_len ? select((kvec)(0.f), e, kept[kv]) : (kvec)(0.f);
                    dp[ii][kv] = p[ii][kv] * (dp[ii][kv] - dlt); // dS (without the scale)
                }
            }
#if ATT_FUSED_DQ
            // dQ_i += scale * sum_j dS_ij K_j over this block's keys, lanes along d: dS goes
            // through private memory as scalars, the key rows are read in their own layout (rows
            // past kv_len repeat the last one and have dS = 0).
            {
                float ds[ATT_QUERIES][ATT_NK];
                ATT_UNROLL
                for (int ii = 0; ii < ATT_QUERIES; ++ii)
                    ATT_UNROLL
                for (int kv = 0; kv < ATT_KEY_VECS; ++kv)
                    KSTORE(dp[ii][kv] * scale, &ds[ii][kv * ATT_KROWS]);
                __global const float* kn[ATT_NK];
                for (int r = 0; r < ATT_NK; ++r)
                    kn[r] = kp + min(j0 + r, kv_len - 1) * k_ts;
                // Two queries at a time share each key row loaded; an odd last one computes its
                // pair twice and stores it once.
                const int n_q = min(ATT_QUERIES, q_len - i0);
                for (int ii = 0; ii < n_q; ii += 2) {
                    const int i2 = min(ii + 1, n_q - 1);
                    float8 a[D / 8], c2[D / 8];
                    ATT_UNROLL
                    for (int c = 0; c < D / 8; ++c)
                        a[c] = c2[c] = (float8)(0.f);
                    for (int r = 0; r < ATT_NK; ++r) {
                        const float8 w = (float8)(ds[ii][r]), w2 = (float8)(ds[i2][r]);
                        ATT_UNROLL
                        for (int c = 0; c < D / 8; ++c) {
                            const float8 kc = vload8(c, kn[r]);
                            a[c] = fma(w, kc, a[c]);
                            c2[c] = fma(w2, kc, c2[c]);
                        }
                    }
                    __global float* dst = dqp + (i0 + ii) * dq_ts;
                    __global float* dst2 = dqp + (i0 + i2) * dq_ts;
                    if (kb != g) {
                        ATT_UNROLL
                        for (int c = 0; c < D / 8; ++c) {
                            a[c] += vload8(c, dst);
                            c2[c] += vload8(c, dst2);
                        }
                    }
                    ATT_UNROLL
                    for (int c = 0; c < D / 8; ++c) {
                        vstore8(a[c], c, dst);
                        vstore8(c2[c], c, dst2);
                    }
                }
            }
#endif
            ATT_UNROLL_D
            for (int d = 0; d < D; ++d) {
                kvec a[ATT_KEY_VECS];
                ATT_UNROLL
                for (int kv = 0; kv < ATT_KEY_VECS; ++kv)
                    a[kv] = dv[kv][d];
                ATT_UNROLL
                for (int ii = 0; ii < ATT_QUERIES; ++ii) {
                    const kvec ob = (kvec)(DOUT(ii, d));
                    ATT_UNROLL
                    for (int kv = 0; kv < ATT_KEY_VECS; ++kv)
                        a[kv] = fma(p[ii][kv], ob, a[kv]);
                }
                ATT_UNROLL
                for (int kv = 0; kv < ATT_KEY_VECS; ++kv)
                    dv[kv][d] = a[kv];
            }
            ATT_UNROLL_D
            for (int d = 0; d < D; ++d) {
                kvec c[ATT_KEY_VECS];
                ATT_UNROLL
                for (int kv = 0; kv < ATT_KEY_VECS; ++kv)
                    c[kv] = dk[kv][d];
                ATT_UNROLL
                for (int ii = 0; ii < ATT_QUERIES; ++ii) {
                    const kvec qb = (kvec)(QRY(ii, d));
                    ATT_UNROLL
                    for (int kv = 0; kv < ATT_KEY_VECS; ++kv)
                        c[kv] = fma(dp[ii][kv], qb, c[kv]);
                }
                ATT_UNROLL
                for (int kv = 0; kv < ATT_KEY_VECS; ++kv)
                    dk[kv][d] = c[kv];
            }
#undef QRY
#undef DOUT
#undef LSE2
#undef DLT
        }

        ATT_UNROLL
        for (int kv = 0; kv < ATT_KEY_VECS; ++kv) {
            const int r0 = j0 + kv * ATT_KROWS;
            if (r0 < kv_len) {
                ATT_SCATTER(KSTORE, ATT_KROWS, dk[kv], d_k + k_at + b * k_bs + h * D, r0, kv_len,
                            k_ts, scale);
                ATT_SCATTER(KSTORE, ATT_KROWS, dv[kv], d_v + v_at + b * v_bs + h * D, r0, kv_len,
                            v_ts, 1.f);
            }
        }
    }
}

// With ATT_FUSED_DQ and several slices: d_q = sum of the slices (in slice order), each slice laid
// out [B, Tq, H, D] tight, slice_stride elements apart. Global size: (q_len rounded up to the
// local size, batch * heads).
__kernel void attention_backward_dq_reduce(__global const float* restrict part, const uint part_off,
                                           __global float* restrict d_q, const uint d_q_off,
                                           const int heads, const int q_len, const int q_at,
                                           const int q_ts, const int q_bs, const int slices,
                                           const int slice_stride) {
    part += part_off;
    d_q += d_q_off;
    const int i = get_global_id(0), bh = get_global_id(1);
    if (i >= q_len)
        return;
    const int b = bh / heads, h = bh - b * heads;
    __global const float* src = part + (b * q_len + i) * heads * D + h * D;
    __global float* dst = d_q + q_at + b * q_bs + i * q_ts + h * D;
    for (int c = 0; c < D / 8; ++c) {
        float8 a = vload8(c, src);
        for (int g = 1; g < slices; ++g)
            a += vload8(c, src + g * slice_stride);
        vstore8(a, c, dst);
    }
}
