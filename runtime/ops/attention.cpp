// Launchers for kernels/attention.cl: resolve and check the strided layout, pick the tunables,
// and enqueue forward (one kernel) or backward (delta pre-pass, dQ kernel, dK/dV kernel).
#include "runtime/ops/attention.hpp"

#include "runtime/tunables.hpp"

#include <algorithm>
#include <climits>
#include <cmath>
#include <string>

namespace gcray::ops {
namespace {

// One tensor's layout with the defaults filled in, as the kernel's int arguments.
struct Layout {
    int offset = 0, token_stride = 0, batch_stride = 0;
    std::size_t extent = 0; // elements the tensor must hold
};

struct Resolved {
    int B = 0, H = 0, Tq = 0, Tk = 0, D = 0;
    Layout q, k, v, o;
    float scale = 0;
};

[[noreturn]] void fail(const char* op, const std::string& what) {
    throw InvalidArgument(std::string(op) + ": " + what);
}

Layout resolve_layout(const char* op, const char* arg, int B, int len, int width, int token_stride,
                      long batch_stride, long offset) {
    const long ts = token_stride == 0 ? width : token_stride;
    if (ts < width)
        fail(op, std::string(arg) + " token stride " + std::to_string(ts) +
                     " is smaller than heads * head_dim = " + std::to_string(width));
    const long rows = static_cast<long>(len - 1) * ts + width; // one batch item's span
    if (batch_stride < 0 && batch_stride != kTightStride)
        fail(op, std::string(arg) + " batch stride " + std::to_string(batch_stride) +
                     " is negative (kTightStride = -1 means tight, 0 means broadcast)");
    const long bs = batch_stride == kTightStride ? static_cast<long>(len) * ts : batch_stride;
    if (B > 1 && bs != 0 && bs < rows)
        fail(op, std::string(arg) + " batch stride " + std::to_string(bs) +
                     " makes batch items overlap (one item spans " + std::to_string(rows) +
                     " elements)");
    if (offset < 0)
        fail(op, std::string(arg) + " offset " + std::to_string(offset) + " is negative");
    const long extent = offset + static_cast<long>(B - 1) * bs + rows;
    if (extent > INT_MAX || bs > INT_MAX)
        fail(op, std::string(arg) + " spans " + std::to_string(extent) +
                     " elements, beyond the 32-bit index range of the kernels");
    Layout l;
    l.offset = static_cast<int>(offset);
    l.token_stride = static_cast<int>(ts);
    l.batch_stride = static_cast<int>(bs);
    l.extent = static_cast<std::size_t>(extent);
    return l;
}

Resolved resolve(const char* op, const AttentionDesc& d) {
    if (d.batch < 1 || d.heads < 1 || d.q_len < 1 || d.kv_len < 1)
        fail(op, "batch, heads, q_len and kv_len must be >= 1 (got " + std::to_string(d.batch) +
                     ", " + std::to_string(d.heads) + ", " + std::to_string(d.q_len) + ", " +
                     std::to_string(d.kv_len) + ")");
    if (!attention_head_dim_supported(d.head_dim))
        fail(op, "head_dim " + std::to_string(d.head_dim) +
                     " is unsupported (supported: 16, 32, 64, 128)");
    if (static_cast<long>(d.heads) * d.head_dim > INT_MAX / 2 ||
        static_cast<long>(d.batch) * d.heads * std::max(d.q_len, d.kv_len) > INT_MAX)
        fail(op, "shape exceeds the 32-bit index range of the kernels");
    if (!std::isfinite(d.scale))
        fail(op, "scale must be finite");
    Resolved r;
    r.B = d.batch;
    r.H = d.heads;
    r.Tq = d.q_len;
    r.Tk = d.kv_len;
    r.D = d.head_dim;
    const int width = d.heads * d.head_dim;
    r.q = resolve_layout(op, "q", r.B, r.Tq, width, d.q_token_stride, d.q_batch_stride, d.q_offset);
    r.k = resolve_layout(op, "k", r.B, r.Tk, width, d.k_token_stride, d.k_batch_stride, d.k_offset);
    r.v = resolve_layout(op, "v", r.B, r.Tk, width, d.v_token_stride, d.v_batch_stride, d.v_offset);
    r.o =
        resolve_layout(op, "out", r.B, r.Tq, width, d.o_token_stride, d.o_batch_stride, d.o_offset);
    r.scale = d.scale != 0 ? d.scale : static_cast<float>(1.0 / std::sqrt(double(d.head_dim)));
    return r;
}

bool valid_width(int w) {
    return w == 1 || w == 2 || w == 4 || w == 8 || w == 16;
}

AttentionParams checked_params(const char* op, Context& ctx, const AttentionParams* given,
                               int head_dim) {
    const AttentionParams p = given ? *given : attention_default_params(ctx.device());
    if (!valid_width(p.rows) || !valid_width(p.key_rows))
        fail(op, "params.rows and params.key_rows must be 1, 2, 4, 8 or 16");
    if (p.keys < 1 || p.keys > 128 || p.queries < 1 || p.queries > 128)
        fail(op, "params.keys and params.queries must be in [1, 128]");
    if (p.work_group < 1 ||
        static_cast<std::size_t>(p.work_group) > ctx.device().max_work_group_size)
        fail(op, "params.work_group " + std::to_string(p.work_group) +
                     " is outside [1, device max work-group size]");
    if (p.row_vecs < 1 || p.row_vecs > 4 || p.key_vecs < 1 || p.key_vecs > 4)
        fail(op, "params.row_vecs and params.key_vecs must be in [1, 4]");
    if (p.d_unroll < 1 || p.d_unroll > head_dim)
        fail(op, "params.d_unroll must be in [1, head_dim]");
    if (p.use_local != 0 && p.use_local != 1)
        fail(op, "params.use_local must be 0 or 1");
    const std::size_t local_bytes =
        p.use_local ? sizeof(float) * (2u * static_cast<std::size_t>(std::max(p.keys, p.queries)) *
                                           static_cast<std::size_t>(head_dim) +
                                       2u * static_cast<std::size_t>(p.queries))
                    : 0;
    if (local_bytes > ctx.device().local_mem_bytes)
        fail(op, "params need " + std::to_string(local_bytes) +
                     " bytes of local memory, device has " +
                     std::to_string(ctx.device().local_mem_bytes));
    return p;
}

// Whether the dK/dV kernel forms dQ as well (one backward pass): where work-items own blocks of
// keys on their own (CPUs); with local-memory tiles (GPUs, one key per work-item) a dQ kernel of
// its own runs instead.
bool fused_dq(const AttentionParams& p) {
    return p.use_local == 0;
}

const Kernel& build_kernel(Context& ctx, const char* name, const AttentionParams& p, int head_dim) {
    Defines defs;
    defs.set("ATT_HEAD_DIM", head_dim)
        .set("ATT_ROWS", p.rows)
        .set("ATT_KEYS", p.keys)
        .set("ATT_KROWS", p.key_rows)
        .set("ATT_QUERIES", p.queries)
        .set("ATT_WG", p.work_group)
        .set("ATT_LOCAL", p.use_local)
        .set("ATT_D_UNROLL", p.d_unroll)
        .set("ATT_ROW_VECS", p.row_vecs)
        .set("ATT_KEY_VECS", p.key_vecs)
        .set("ATT_FUSED_DQ", fused_dq(p) ? 1 : 0);
    return ctx.kernel("attention", name, defs.list());
}

// The kernel for these params. A driver may allow fewer work-items per group for a kernel than
// for the device (register pressure): the defaults then shrink the work-group (it is compiled
// in, as the stride of the cooperative tile loads) and rebuild; params given by the caller fail.
const Kernel& attention_kernel(Context& ctx, const char* op, const char* name, AttentionParams& p,
                               int head_dim, bool caller_params) {
    const Kernel* k = &build_kernel(ctx, name, p, head_dim);
    while (static_cast<std::size_t>(p.work_group) > k->max_work_group_size) {
        if (caller_params || p.work_group == 1)
            fail(op, std::string("params.work_group ") + std::to_string(p.work_group) +
                         " exceeds " + name + "'s limit of " +
                         std::to_string(k->max_work_group_size) + " on this device");
        p.work_group /= 2;
        k = &build_kernel(ctx, name, p, head_dim);
    }
    return *k;
}

std::size_t row_count(const Resolved& r) {
    return static_cast<std::size_t>(r.B) * static_cast<std::size_t>(r.H) *
           static_cast<std::size_t>(r.Tq);
}

void check_tensors(const char* op, const Resolved& r, const Tensor& q, const Tensor& k,
                   const Tensor& v, const Tensor* key_mask, const Tensor& out, const Tensor& lse) {
    require_elements(q, r.q.extent, DType::f32, op, "q");
    require_elements(k, r.k.extent, DType::f32, op, "k");
    require_elements(v, r.v.extent, DType::f32, op, "v");
    if (key_mask)
        require_elements(*key_mask, static_cast<std::size_t>(r.B) * static_cast<std::size_t>(r.Tk),
                         DType::i32, op, "key_mask");
    require_elements(out, r.o.extent, DType::f32, op, "out");
    require_elements(lse, row_count(r), DType::f32, op, "lse");
}

// Slices of dQ partial sums in the fused backward: enough work-items for a few threads when there
// are few (batch, head) pairs, at most 4 (each slice is as large as dQ). 1 = d_q is written in
// place, without a workspace.
int dq_slices(const Resolved& r) {
    const int BH = r.B * r.H;
    return std::min(4, (8 + BH - 1) / BH);
}

std::size_t dq_slice_elements(const Resolved& r) {
    return row_count(r) * static_cast<std::size_t>(r.D);
}

// Work-groups over row blocks along dimension 0, one (batch, head) pair per index of dimension 1.
Range blocks(int len, int rows_per_item, int work_group, int BH) {
    const std::size_t items = static_cast<std::size_t>((len + rows_per_item - 1) / rows_per_item);
    return Range(round_up(items, static_cast<std::size_t>(work_group)),
                 static_cast<std::size_t>(BH));
}

} // namespace

bool attention_head_dim_supported(int head_dim) {
    return head_dim == 16 || head_dim == 32 || head_dim == 64 || head_dim == 128;
}

AttentionParams attention_default_params(const DeviceInfo& d) {
    // CPU (PoCL): wide vectors over query/key rows, no local memory (it is plain global memory
    // there). GPU: one row per work-item, the work-group shares each block through local memory.
    // The CPU tiles fit AVX2's 16 registers: 2 vectors of 8 rows x 6 keys (resp. queries) = 12
    // accumulators per block.
    const AttentionParams cpu{8, 6, 8, 6, 2, 0, 4, 2, 2};
    const AttentionParams gpu{1, 32, 1, 32, 64, 1, 4, 1, 1};
    return lookup_defaults<AttentionParams>(d,
                                            {
                                                {"pocl", "", "", cpu},
                                                {"nvidia", "", "", gpu},
                                                {"amd", "", "", gpu},
                                            },
                                            d.is_gpu() ? gpu : cpu);
}

std::size_t attention_workspace_elements(const AttentionDesc& d) {
    const Resolved r = resolve("attention_workspace_elements", d);
    const int slices = dq_slices(r);
    return row_count(r) +
           (slices > 1 ? static_cast<std::size_t>(slices) * dq_slice_elements(r) : 0);
}

void attention_forward(Context& ctx, const AttentionDesc& desc, const Tensor& out,
                       const Tensor& lse, const Tensor& q, const Tensor& k, const Tensor& v,
                       const Tensor* key_mask, const AttentionParams* params) {
    const char* op = "attention_forward";
    const Resolved r = resolve(op, desc);
    if (r.B > 1 && r.o.batch_stride == 0)
        fail(op, "out cannot have batch stride 0 (broadcast) with batch > 1");
    check_tensors(op, r, q, k, v, key_mask, out, lse);
    AttentionParams p = checked_params(op, ctx, params, r.D);
    const Kernel& kern = attention_kernel(ctx, op, "attention_forward", p, r.D, params != nullptr);
    ctx.launch(kern, blocks(r.Tq, p.rows * p.row_vecs, p.work_group, r.B * r.H),
               Range(p.work_group, 1), q, k, v, key_mask ? *key_mask : q, out, lse, r.H, r.Tq, r.Tk,
               r.q.offset, r.q.token_stride, r.q.batch_stride, r.k.offset, r.k.token_stride,
               r.k.batch_stride, r.v.offset, r.v.token_stride, r.v.batch_stride, r.o.offset,
               r.o.token_stride, r.o.batch_stride, key_mask ? 1 : 0, r.scale);
}

void attention_backward(Context& ctx, const AttentionDesc& desc, const Tensor& d_q,
                        const Tensor& d_k, const Tensor& d_v, const AttentionWorkspace& ws,
                        const Tensor& d_out, const Tensor& q, const Tensor& k, const Tensor& v,
                        const Tensor* key_mask, const Tensor& out, const Tensor& lse,
                        const AttentionParams* params) {
    const char* op = "attention_backward";
    const Resolved r = resolve(op, desc);
    // The gradients share their inputs' layouts; a broadcast input's gradient would be a sum
    // over the batch, which these kernels do not form.
    if (r.B > 1 && (r.q.batch_stride == 0 || r.k.batch_stride == 0 || r.v.batch_stride == 0 ||
                    r.o.batch_stride == 0))
        fail(op, "broadcast (batch stride 0) tensors have no per-item gradient layout: stack "
                 "the items (tight batch stride) for the backward");
    check_tensors(op, r, q, k, v, key_mask, out, lse);
    require_elements(d_out, r.o.extent, DType::f32, op, "d_out");
    require_elements(d_q, r.q.extent, DType::f32, op, "d_q");
    require_elements(d_k, r.k.extent, DType::f32, op, "d_k");
    require_elements(d_v, r.v.extent, DType::f32, op, "d_v");
    const AttentionParams given = checked_params(op, ctx, params, r.D);
    const std::size_t rows = row_count(r);
    const bool fused = fused_dq(given);
    const int key_block = given.key_rows * given.key_vecs;
    const int slices = fused ? std::min(dq_slices(r), (r.Tk + key_block - 1) / key_block) : 1;
    const std::size_t ws_elements =
        rows + (slices > 1 ? static_cast<std::size_t>(slices) * dq_slice_elements(r) : 0);
    // The caller's workspace, or the Context's counted scratch when none was given.
    const Tensor work =
        ws.delta ? ws.delta
                 : ctx.scratch("attention.delta",
                               rows + static_cast<std::size_t>(dq_slices(r)) * dq_slice_elements(r),
                               DType::f32);
    require_elements(work, ws_elements, DType::f32, op, "workspace.delta");
    const Tensor delta = work.slice(0, {static_cast<std::int64_t>(rows)});
    const Tensor& mask = key_mask ? *key_mask : q;
    const int has_mask = key_mask ? 1 : 0;
    const int BH = r.B * r.H;

    AttentionParams pd = given, pq = given, pkv = given;
    const Kernel& kd =
        attention_kernel(ctx, op, "attention_backward_delta", pd, r.D, params != nullptr);
    const std::size_t delta_local = std::min<std::size_t>(64, kd.max_work_group_size);
    ctx.launch(kd, Range(round_up(static_cast<std::size_t>(r.Tq), delta_local), BH),
               Range(delta_local, 1), out, d_out, delta, r.H, r.Tq, r.o.offset, r.o.token_stride,
               r.o.batch_stride);

    if (!fused) {
        const Kernel& kq =
            attention_kernel(ctx, op, "attention_backward_dq", pq, r.D, params != nullptr);
        ctx.launch(kq, blocks(r.Tq, pq.rows * pq.row_vecs, pq.work_group, BH),
                   Range(pq.work_group, 1), q, k, v, mask, d_out, lse, delta, d_q, r.H, r.Tq, r.Tk,
                   r.q.offset, r.q.token_stride, r.q.batch_stride, r.k.offset, r.k.token_stride,
                   r.k.batch_stride, r.v.offset, r.v.token_stride, r.v.batch_stride, r.o.offset,
                   r.o.token_stride, r.o.batch_stride, has_mask, r.scale);
    }

    // dQ's destination in the fused pass: d_q itself (one slice) or the workspace's slices,
    // [slices][B, Tq, H, D] tight.
    const int width = r.H * r.D;
    const Tensor part = slices > 1
                            ? work.slice(rows, {static_cast<std::int64_t>(slices) *
                                                static_cast<std::int64_t>(dq_slice_elements(r))})
                            : d_q;
    const int dq_at = slices > 1 ? 0 : r.q.offset;
    const int dq_ts = slices > 1 ? width : r.q.token_stride;
    const int dq_bs = slices > 1 ? r.Tq * width : r.q.batch_stride;
    const int dq_gs = slices > 1 ? static_cast<int>(dq_slice_elements(r)) : 0;
    const Kernel& kkv =
        attention_kernel(ctx, op, "attention_backward_dkv", pkv, r.D, params != nullptr);
    const Range kv_range = fused ? Range(round_up(static_cast<std::size_t>(slices),
                                                  static_cast<std::size_t>(pkv.work_group)),
                                         static_cast<std::size_t>(BH))
                                 : blocks(r.Tk, key_block, pkv.work_group, BH);
    ctx.launch(kkv, kv_range, Range(pkv.work_group, 1), q, k, v, mask, d_out, lse, delta, d_k, d_v,
               part, r.H, r.Tq, r.Tk, r.q.offset, r.q.token_stride, r.q.batch_stride, r.k.offset,
               r.k.token_stride, r.k.batch_stride, r.v.offset, r.v.token_stride, r.v.batch_stride,
               r.o.offset, r.o.token_stride, r.o.batch_stride, has_mask, r.scale, dq_at, dq_ts,
               dq_bs, dq_gs, slices);

    if (slices > 1) {
        AttentionParams pr = given;
        const Kernel& kr =
            attention_kernel(ctx, op, "attention_backward_dq_reduce", pr, r.D, params != nullptr);
        const std::size_t local = std::min<std::size_t>(64, kr.max_work_group_size);
        ctx.launch(kr, Range(round_up(static_cast<std::size_t>(r.Tq), local), BH), Range(local, 1),
                   part, d_q, r.H, r.Tq, r.q.offset, r.q.token_stride, r.q.batch_stride, slices,
                   dq_gs);
    }
}

} // namespace gcray::ops
