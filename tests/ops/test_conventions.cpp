// The op conventions of runtime/ops/CONVENTIONS.md that cut across families: workspaces carved by
// the caller (GEMM panels, the attention delta) give bit-identical results to the Context's
// scratch, are size- and overlap-checked, and leave the allocation counter alone; a batch stride
// of 0 broadcasts (attention queries shared by every batch item) and is refused where a gradient
// would need a sum over the batch.
#include "runtime/ops/attention.hpp"
#include "runtime/ops/elementwise.hpp"
#include "runtime/ops/gemm.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <vector>

using namespace gcray;

TEST(Workspaces, GemmPanelsFromTheCallerMatchScratchAndAllocateNothing) {
    Context& ctx = test::context();
    for (bool ta : {false, true}) {
        ops::GemmDesc d;
        d.M = 29;
        d.N = 37;
        d.K = 19;
        d.trans_a = ta;
        d.batch = 2;
        d.stride_a = d.M * d.K;
        d.stride_b = 0; // one weight matrix for both items
        d.stride_c = d.M * d.N;
        d.epilogue = ops::GemmEpilogue::bias;
        Tensor a = test::upload(ctx, test::random_floats(2 * d.M * d.K, 1));
        Tensor b = test::upload(ctx, test::random_floats(d.K * d.N, 2));
        Tensor bias = test::upload(ctx, test::random_floats(d.N, 3));
        Tensor c1 = ctx.tensor({2 * d.M * d.N}), c2 = ctx.tensor({2 * d.M * d.N});
        const std::size_t n = ops::gemm_workspace_elements(ctx.device(), d);
        ASSERT_GT(n, 0u);
        Tensor ws = ctx.tensor({static_cast<std::int64_t>(n + 5)});
        ops::gemm(ctx, d, c1, nullptr, nullptr, a, b, &bias); // Context scratch
        const RuntimeCounters before = ctx.counters();
        ops::gemm(ctx, d, c2, nullptr, &ws, a, b, &bias);
        EXPECT_EQ((ctx.counters() - before).allocations, 0u);
        EXPECT_TRUE(test::bit_identical(test::download(ctx, c1), test::download(ctx, c2)))
            << "trans_a " << ta;
        Tensor small = ws.prefix({static_cast<std::int64_t>(n - 1)});
        EXPECT_THROW(ops::gemm(ctx, d, c2, nullptr, &small, a, b, &bias), InvalidArgument);
        // A workspace sharing one element with C is refused.
        const std::int64_t cn = 2 * d.M * d.N;
        Tensor big = ctx.tensor({cn + static_cast<std::int64_t>(n)});
        Tensor c3 = big.slice(0, {cn});
        Tensor touching =
            big.slice(static_cast<std::size_t>(cn - 1), {static_cast<std::int64_t>(n)});
        EXPECT_THROW(ops::gemm(ctx, d, c3, nullptr, &touching, a, b, &bias), InvalidArgument);
        Tensor apart = big.slice(static_cast<std::size_t>(cn), {static_cast<std::int64_t>(n)});
        ops::gemm(ctx, d, c3, nullptr, &apart, a, b, &bias);
        EXPECT_TRUE(test::bit_identical(test::download(ctx, c1), test::download(ctx, c3)));
    }
}

namespace {

ops::AttentionDesc desc(int B, int T, int S, int D) {
    ops::AttentionDesc d;
    d.batch = B;
    d.heads = 1;
    d.q_len = T;
    d.kv_len = S;
    d.head_dim = D;
    return d;
}

} // namespace

TEST(Strides, AttentionQueriesBroadcastWithBatchStrideZero) {
    Context& ctx = test::context();
    const int B = 3, T = 5, S = 9, D = 16;
    const std::vector<float> q = test::random_floats(T * D, 4);
    const std::vector<float> kv = test::random_floats(B * S * D, 5);
    // Reference: the queries copied into every item, tight layout.
    std::vector<float> q_rep;
    for (int b = 0; b < B; ++b)
        q_rep.insert(q_rep.end(), q.begin(), q.end());
    Tensor tq = test::upload(ctx, q), tq_rep = test::upload(ctx, q_rep);
    Tensor tkv = test::upload(ctx, kv);
    Tensor out1 = ctx.tensor({B * T * D}), out2 = ctx.tensor({B * T * D});
    Tensor lse1 = ctx.tensor({B * T}), lse2 = ctx.tensor({B * T});
    ops::AttentionDesc shared = desc(B, T, S, D);
    shared.q_batch_stride = 0;
    ops::attention_forward(ctx, shared, out1, lse1, tq, tkv, tkv, nullptr);
    ops::attention_forward(ctx, desc(B, T, S, D), out2, lse2, tq_rep, tkv, tkv, nullptr);
    EXPECT_TRUE(test::bit_identical(test::download(ctx, out1), test::download(ctx, out2)));
    EXPECT_TRUE(test::bit_identical(test::download(ctx, lse1), test::download(ctx, lse2)));

    // No per-item gradient layout for a broadcast input; and out cannot broadcast.
    Tensor dq = ctx.tensor({T * D}), dkv = ctx.tensor({B * S * D});
    ops::AttentionWorkspace ws;
    EXPECT_THROW(ops::attention_backward(ctx, shared, dq, dkv, dkv, ws, out1, tq, tkv, tkv, nullptr,
                                         out1, lse1),
                 InvalidArgument);
    ops::AttentionDesc bad_out = desc(B, T, S, D);
    bad_out.o_batch_stride = 0;
    EXPECT_THROW(ops::attention_forward(ctx, bad_out, out1, lse1, tq_rep, tkv, tkv, nullptr),
                 InvalidArgument);
    ops::AttentionDesc negative = desc(B, T, S, D);
    negative.k_batch_stride = -5;
    EXPECT_THROW(ops::attention_forward(ctx, negative, out1, lse1, tq_rep, tkv, tkv, nullptr),
                 InvalidArgument);
}

TEST(Strides, RowVectorsWithLdZeroBroadcastToEverySample) {
    Context& ctx = test::context();
    const int B = 3, T = 4, C = 21;
    const std::vector<float> x = test::random_floats(B * T * C, 6);
    const std::vector<float> sv = test::random_floats(2 * C, 7); // shift | scale, one sample
    std::vector<float> rep;
    for (int b = 0; b < B; ++b)
        rep.insert(rep.end(), sv.begin(), sv.end());
    Tensor tx = test::upload(ctx, x), tv = test::upload(ctx, sv), trep = test::upload(ctx, rep);
    Tensor o1 = ctx.tensor({B * T * C}), o2 = ctx.tensor({B * T * C});
    ops::modulate(ctx, o1, tx, {tv, 0, 0}, {tv, 0, C}, B, T, C);
    ops::modulate(ctx, o2, tx, {trep, 2 * C, 0}, {trep, 2 * C, C}, B, T, C);
    EXPECT_TRUE(test::bit_identical(test::download(ctx, o1), test::download(ctx, o2)));
    // A gradient output cannot broadcast: every sample needs its own row.
    Tensor g = ctx.tensor({B * 2 * C});
    EXPECT_THROW(
        ops::modulate_backward(ctx, o1, {g, 0, 0}, {g, 2 * C, C}, o2, tx, {tv, 0, C}, B, T, C),
        InvalidArgument);
}
