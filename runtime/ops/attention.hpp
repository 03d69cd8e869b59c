// Fused multi-head attention (kernels/attention.cl): softmax(scale * Q K^T) V per head with an
// optional key mask, self or cross (q_len != kv_len), forward and deterministic backward.
//
// Layout (token-major, so Q, K and V can be read straight out of a fused QKV projection):
// element d of head h of token t of batch item b of a tensor X is
//   X[x_offset + b * x_batch_stride + t * x_token_stride + h * head_dim + d].
// The gradients d_q, d_k, d_v and d_out use the layout of q, k, v and out respectively, so d_q,
// d_k and d_v may be one fused [B, T, 3 * H * D] buffer too (each kernel writes only its head
// slices; the elements in between are left untouched).
//
// Outputs (out, lse, d_q, d_k, d_v, the workspace) must not overlap the inputs of the same call;
// q, k and v may all be one buffer, and so may d_q, d_k and d_v.
//
// Key mask: [B, kv_len] i32, nonzero = keep. Masked keys get no weight. A query row whose keys
// are all masked outputs 0, gets lse = -infinity, and gets zero gradients (as do masked keys).
#pragma once

#include "runtime/context.hpp"

namespace gcray::ops {

// A batch stride that means "tight": the item's length times its token stride.
constexpr long kTightStride = -1;

struct AttentionDesc {
    int batch = 1, heads = 1, q_len = 0, kv_len = 0, head_dim = 0;
    // Elements between consecutive tokens; 0 = heads * head_dim (tight).
    int q_token_stride = 0, k_token_stride = 0, v_token_stride = 0, o_token_stride = 0;
    // Elements between consecutive batch items: kTightStride (the default) = length * token
    // stride; 0 = broadcast, every item reads the same tokens (forward only, never for out; e.g.
    // one set of learned queries for every scene); otherwise the stride itself.
    long q_batch_stride = kTightStride, k_batch_stride = kTightStride,
         v_batch_stride = kTightStride, o_batch_stride = kTightStride;
    // Elements before the first one (e.g. H*D and 2*H*D for K and V inside a fused QKV buffer).
    long q_offset = 0, k_offset = 0, v_offset = 0, o_offset = 0;
    float scale = 0; // 0 = 1 / sqrt(head_dim)
};

// Kernel tunables (the ATT_* defines of kernels/attention.cl).
struct AttentionParams {
    int rows = 8;       // query rows per work-item in forward/dQ (vector width 1, 2, 4, 8, 16)
    int keys = 6;       // keys per inner block in forward/dQ
    int key_rows = 8;   // key rows per work-item in dK/dV (vector width 1, 2, 4, 8, 16)
    int queries = 6;    // queries per inner block in dK/dV
    int work_group = 2; // work-items per work-group
    int use_local = 0;  // 1: stage each key/query block in local memory (GPUs); 0: one-pass
                        // backward (dK/dV kernel forms dQ too)
    int d_unroll = 4;   // unroll factor of the loops over the head dim (1..head_dim)
    int row_vecs = 2;   // query-row vectors per work-item in forward/dQ (rows * row_vecs rows)
    int key_vecs = 2;   // key-row vectors per work-item in dK/dV (key_rows * key_vecs rows)
};

// The per-device defaults (PoCL CPU: tiles for AVX2's 16 vector registers, the struct's own
// defaults; GPUs use local-memory tiles).
AttentionParams attention_default_params(const DeviceInfo& d);

// Head dims the kernels are built for.
bool attention_head_dim_supported(int head_dim);

// Scratch for the backward, attention_workspace_elements() f32 elements carved by the caller from
// its arena: delta = rowsum(dO * O) [B, H, Tq], followed (when there are fewer than 8 (batch,
// head) pairs) by up to 4 slices of dQ partial sums [B, Tq, H, D] that the one-pass CPU backward
// spreads its key blocks over. Left empty, the backward uses the Context's scratch (which grows
// once and is counted in Context::counters().allocations).
struct AttentionWorkspace {
    Tensor delta; // the whole workspace (named after its first part)
};
std::size_t attention_workspace_elements(const AttentionDesc& d);

// out = attention(q, k, v) (layout above, assigned); lse [B, H, Tq] = log-sum-exp of the scaled,
// masked scores per query row, saved for the backward. key_mask may be null. params = null uses
// attention_default_params(ctx.device()).
void attention_forward(Context& ctx, const AttentionDesc& d,
                       const Tensor& out,      // [B, Tq, *] (layout above)
                       const Tensor& lse,      // [B, H, Tq] saved for the backward
                       const Tensor& q,        // [B, Tq, *]
                       const Tensor& k,        // [B, Tk, *]
                       const Tensor& v,        // [B, Tk, *]
                       const Tensor* key_mask, // [B, Tk] i32 or null
                       const AttentionParams* params = nullptr);

// Gradients of the forward above given d_out; d_q, d_k, d_v are assigned (not accumulated).
// Deterministic: the same inputs give bit-identical gradients.
void attention_backward(Context& ctx, const AttentionDesc& d,
                        const Tensor& d_q,            // [B, Tq, *] (layout of q)
                        const Tensor& d_k,            // [B, Tk, *] (layout of k)
                        const Tensor& d_v,            // [B, Tk, *] (layout of v)
                        const AttentionWorkspace& ws, // delta, or empty (Context scratch)
                        const Tensor& d_out,          // [B, Tq, *] (layout of out)
                        const Tensor& q,              // [B, Tq, *]
                        const Tensor& k,              // [B, Tk, *]
                        const Tensor& v,              // [B, Tk, *]
                        const Tensor* key_mask,       // [B, Tk] i32 or null
                        const Tensor& out,            // [B, Tq, *] from the forward
                        const Tensor& lse,            // [B, H, Tq] from the forward
                        const AttentionParams* params = nullptr);

} // namespace gcray::ops
