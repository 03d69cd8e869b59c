// Tensor views at element offsets: slice/rows/prefix/overlap semantics and arenas that keep their
// layout by value; then every op family run on views at odd offsets inside one shared buffer
// (inputs, outputs and workspaces side by side), checked bit for bit against the same op on
// tensors of their own and with the sentinels between the views untouched.
#include "runtime/arena.hpp"
#include "runtime/ops/activation.hpp"
#include "runtime/ops/adamw.hpp"
#include "runtime/ops/attention.hpp"
#include "runtime/ops/elementwise.hpp"
#include "runtime/ops/gemm.hpp"
#include "runtime/ops/layernorm.hpp"
#include "runtime/ops/reduce.hpp"
#include "runtime/ops/sdf.hpp"
#include "runtime/ops/softmax.hpp"
#include "runtime/ops/triplane.hpp"
#include "tests/support/slice_pool.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <memory>
#include <vector>

using namespace gcray;

namespace {

using Floats = std::vector<float>;

Floats rnd(std::size_t n, unsigned seed, float lo = -1.f, float hi = 1.f) {
    return test::random_floats(n, seed, lo, hi);
}

std::int64_t i64(std::size_t n) {
    return static_cast<std::int64_t>(n);
}

// Expects the view to hold exactly what the standalone tensor holds.
::testing::AssertionResult same(const Tensor& view, const Tensor& own) {
    Context& ctx = test::context();
    const Floats a = test::download(ctx, view), b = test::download(ctx, own);
    if (test::bit_identical(a, b))
        return ::testing::AssertionSuccess();
    for (std::size_t i = 0; i < a.size() && i < b.size(); ++i)
        if (a[i] != b[i])
            return ::testing::AssertionFailure() << "view '" << view.name() << "' differs at [" << i
                                                 << "]: " << a[i] << " vs " << b[i];
    return ::testing::AssertionFailure() << "size mismatch for '" << view.name() << "'";
}

} // namespace

TEST(TensorView, SliceRowsPrefixAndOverlap) {
    Context& ctx = test::context();
    Tensor t = ctx.tensor({6, 5}, DType::f32, "t");
    Tensor s = t.slice(7, {3, 2});
    EXPECT_EQ(s.offset(), 7u);
    EXPECT_EQ(s.offset_bytes(), 28u);
    EXPECT_EQ(s.numel(), 6u);
    EXPECT_EQ(s.slice(1, {2}).offset(), 8u); // offsets compose
    EXPECT_THROW(t.slice(25, {6}), InvalidArgument);
    EXPECT_THROW(s.slice(5, {2}), InvalidArgument);
    Tensor r = t.rows(2, 3);
    EXPECT_EQ(r.offset(), 10u);
    EXPECT_EQ(r.shape(), (Shape{3, 5}));
    EXPECT_THROW(t.rows(4, 3), InvalidArgument);
    EXPECT_TRUE(t.rows(0, 2).overlaps(t.slice(9, {1})));
    EXPECT_FALSE(t.rows(0, 2).overlaps(t.rows(2, 1)));
    EXPECT_FALSE(t.overlaps(ctx.tensor({30})));
    EXPECT_EQ(t.named("u").name(), "u");

    // Reads and writes land at the view's offset and nowhere else.
    ctx.write(t, Floats(30, 0.f));
    ctx.write(t.slice(11, {3}), Floats{1.f, 2.f, 3.f});
    const Floats all = test::download(ctx, t);
    for (std::size_t i = 0; i < all.size(); ++i)
        EXPECT_EQ(all[i], i >= 11 && i < 14 ? static_cast<float>(i - 10) : 0.f) << i;
    EXPECT_EQ(test::download(ctx, t.slice(12, {2})), (Floats{2.f, 3.f}));
}

TEST(ArenaView, LayoutIsHeldByValueAndSmallerCasesReuseSlots) {
    Context& ctx = test::context();
    std::unique_ptr<Arena> arena;
    {
        ArenaLayout layout; // destroyed before the arena is used
        layout.add("x", {8, 16});
        layout.add("idx", {5}, DType::i32);
        layout.add("y", {8, 4});
        arena = std::make_unique<Arena>(ctx, layout, "act");
    }
    EXPECT_EQ(arena->get("y").shape(), (Shape{8, 4}));
    EXPECT_EQ(arena->get("idx").dtype(), DType::i32);
    EXPECT_EQ(arena->layout().slots().size(), 3u);
    for (const auto& s : arena->layout().slots())
        EXPECT_EQ(s.offset_bytes % 64, 0u) << s.name;
    const std::uint64_t allocations = ctx.counters().allocations;
    Tensor small = arena->view("x", {3, 16}); // a smaller batch in the same slot
    EXPECT_EQ(small.offset(), arena->get("x").offset());
    EXPECT_EQ(small.numel(), 48u);
    EXPECT_THROW(arena->view("x", {9, 16}), InvalidArgument);
    EXPECT_THROW(arena->view("nope", {1}), InvalidArgument);
    ops::fill(ctx, small, 2.f);
    EXPECT_EQ(test::download(ctx, small), Floats(48, 2.f));
    EXPECT_EQ(ctx.counters().allocations, allocations) << "views must not allocate";
}

TEST(OpsOnViews, Elementwise) {
    Context& ctx = test::context();
    const int rows = 6, cols = 13, B = 2, T = 3;
    const Floats x = rnd(rows * cols, 1), y = rnd(rows * cols, 2), bias = rnd(T * cols, 3);
    const Floats proj = rnd(B * 3 * cols, 4);
    test::SlicePool pool(ctx, 4096);
    Tensor px = pool.place({rows, cols}, x, "x"), py = pool.place({rows, cols}, y, "y");
    Tensor pb = pool.place({T, cols}, bias, "bias"), pp = pool.place({B, 3 * cols}, proj, "proj");
    Tensor out1 = pool.place({rows, cols}, {}, "fill"),
           out2 = pool.place({rows, cols}, {}, "axpby");
    Tensor out3 = pool.place({rows, cols}, {}, "add_rows"),
           out4 = pool.place({rows, cols}, {}, "mod");
    Tensor out5 = pool.place({rows, cols}, {}, "gated"),
           out6 = pool.place({rows, cols}, {}, "copy");
    Tensor db = pool.place({T, cols}, Floats(T * cols, 0.f), "d_bias");
    pool.upload();
    Tensor ox = test::upload(ctx, x), oy = test::upload(ctx, y), ob = test::upload(ctx, bias);
    Tensor op = test::upload(ctx, proj);
    Tensor o1 = ctx.tensor({rows, cols}), o2 = ctx.tensor({rows, cols}),
           o3 = ctx.tensor({rows, cols});
    Tensor o4 = ctx.tensor({rows, cols}), o5 = ctx.tensor({rows, cols}),
           o6 = ctx.tensor({rows, cols});
    Tensor odb = test::upload(ctx, Floats(T * cols, 0.f));

    auto run = [&](const Tensor& vx, const Tensor& vy, const Tensor& vb, const Tensor& vp,
                   const Tensor& r1, const Tensor& r2, const Tensor& r3, const Tensor& r4,
                   const Tensor& r5, const Tensor& r6, const Tensor& rdb) {
        ops::fill(ctx, r1, 0.5f);
        ops::axpby(ctx, r2, 2.f, vx, -1.f, vy);
        ops::add_rows(ctx, r3, vx, vb, rows, cols, T);
        ops::add_rows_backward(ctx, rdb, vy, rows, cols, T);
        const ops::RowVectors shift{vp, 3 * cols, 0}, scale{vp, 3 * cols, cols},
            gate{vp, 3 * cols, 2 * cols};
        ops::modulate(ctx, r4, vx, shift, scale, B, T, cols);
        ops::gated_add(ctx, r5, vx, gate, vy, B, T, cols);
        ops::copy(ctx, r6, vy);
        ops::mul(ctx, r6, r6, vx);
        ops::scale(ctx, r6, r6, 3.f);
    };
    run(px, py, pb, pp, out1, out2, out3, out4, out5, out6, db);
    run(ox, oy, ob, op, o1, o2, o3, o4, o5, o6, odb);
    EXPECT_TRUE(same(out1, o1));
    EXPECT_TRUE(same(out2, o2));
    EXPECT_TRUE(same(out3, o3));
    EXPECT_TRUE(same(out4, o4));
    EXPECT_TRUE(same(out5, o5));
    EXPECT_TRUE(same(out6, o6));
    EXPECT_TRUE(same(db, odb));
    EXPECT_TRUE(pool.guards_intact());
}

TEST(OpsOnViews, ActivationsSoftmaxLayerNorm) {
    Context& ctx = test::context();
    const int rows = 5, cols = 37;
    const std::size_t n = rows * cols;
    const Floats x = rnd(n, 11, -3.f, 3.f), dy = rnd(n, 12), g = rnd(cols, 13), b = rnd(cols, 14);
    const std::size_t wsn = ops::layernorm_backward_workspace(ctx.device(), rows, cols);
    test::SlicePool pool(ctx, 8192 + wsn);
    Tensor px = pool.place({rows, cols}, x, "x"), pdy = pool.place({rows, cols}, dy, "dy");
    Tensor pg = pool.place({cols}, g, "gamma"), pbeta = pool.place({cols}, b, "beta");
    Tensor act = pool.place({rows, cols}, {}, "gelu"), dact = pool.place({rows, cols}, {}, "dgelu");
    Tensor sm = pool.place({rows, cols}, {}, "softmax"), dsm = pool.place({rows, cols}, {}, "dsm");
    Tensor ln = pool.place({rows, cols}, {}, "ln"), mean = pool.place({rows}, {}, "mean");
    Tensor rstd = pool.place({rows}, {}, "rstd"), dx = pool.place({rows, cols}, {}, "dx");
    Tensor dg = pool.place({cols}, Floats(cols, 0.f), "dgamma");
    Tensor dbeta = pool.place({cols}, Floats(cols, 0.f), "dbeta");
    Tensor ws = pool.place({i64(wsn)}, {}, "workspace");
    pool.upload();

    Tensor ox = test::upload(ctx, x), ody = test::upload(ctx, dy), og = test::upload(ctx, g);
    Tensor ob = test::upload(ctx, b), oact = ctx.tensor({rows, cols}),
           odact = ctx.tensor({rows, cols});
    Tensor osm = ctx.tensor({rows, cols}), odsm = ctx.tensor({rows, cols});
    Tensor oln = ctx.tensor({rows, cols}), omean = ctx.tensor({rows}), orstd = ctx.tensor({rows});
    Tensor odx = ctx.tensor({rows, cols}), odg = test::upload(ctx, Floats(cols, 0.f));
    Tensor odb = test::upload(ctx, Floats(cols, 0.f)), ows = ctx.tensor({i64(wsn)});

    for (int pass = 0; pass < 2; ++pass) {
        const bool v = pass == 0;
        ops::gelu_forward(ctx, v ? act : oact, v ? px : ox);
        ops::gelu_backward(ctx, v ? dact : odact, v ? pdy : ody, v ? px : ox);
        ops::softmax_forward(ctx, v ? sm : osm, v ? px : ox, rows, cols, 0.7f);
        ops::softmax_backward(ctx, v ? dsm : odsm, v ? pdy : ody, v ? sm : osm, rows, cols, 0.7f);
        ops::layernorm_forward(ctx, v ? ln : oln, v ? mean : omean, v ? rstd : orstd, v ? px : ox,
                               v ? pg : og, v ? pbeta : ob, rows, cols);
        ops::layernorm_backward(ctx, v ? dx : odx, v ? dg : odg, v ? dbeta : odb, v ? ws : ows,
                                v ? pdy : ody, v ? px : ox, v ? mean : omean, v ? rstd : orstd,
                                v ? pg : og, rows, cols);
    }
    EXPECT_TRUE(same(act, oact));
    EXPECT_TRUE(same(dact, odact));
    EXPECT_TRUE(same(sm, osm));
    EXPECT_TRUE(same(dsm, odsm));
    EXPECT_TRUE(same(ln, oln));
    EXPECT_TRUE(same(rstd, orstd));
    EXPECT_TRUE(same(dx, odx));
    EXPECT_TRUE(same(dg, odg));
    EXPECT_TRUE(same(dbeta, odb));
    EXPECT_TRUE(pool.guards_intact());
}

TEST(OpsOnViews, ReductionsAndAdamWOnAParameterRange) {
    Context& ctx = test::context();
    const int rows = 9, cols = 21;
    const std::size_t n = 1234, wsn = ops::reduce_workspace(ctx.device());
    const Floats m = rnd(rows * cols, 21), p = rnd(n, 22), g = rnd(n, 23);
    test::SlicePool pool(ctx, 8192 + wsn);
    Tensor pm = pool.place({rows, cols}, m, "matrix");
    Tensor cs = pool.place({cols}, Floats(cols, 0.f), "colsum");
    Tensor s1 = pool.place({1}, {}, "sum"), s2 = pool.place({1}, {}, "sumsq");
    Tensor fac = pool.place({1}, {}, "factor"), ws = pool.place({i64(wsn)}, {}, "workspace");
    // A parameter range: the no-decay group of a flat arena, at an odd offset inside it.
    Tensor params = pool.place({i64(n)}, p, "params"), grads = pool.place({i64(n)}, g, "grads");
    Tensor mom1 = pool.place({i64(n)}, Floats(n, 0.f), "m"),
           mom2 = pool.place({i64(n)}, Floats(n, 0.f), "v");
    pool.upload();
    Tensor om = test::upload(ctx, m), ocs = test::upload(ctx, Floats(cols, 0.f));
    Tensor os1 = ctx.tensor({1}), os2 = ctx.tensor({1}), ofac = ctx.tensor({1});
    Tensor ows = ctx.tensor({i64(wsn)}), op = test::upload(ctx, p), og = test::upload(ctx, g);
    Tensor om1 = test::upload(ctx, Floats(n, 0.f)), om2 = test::upload(ctx, Floats(n, 0.f));

    const std::size_t first = 101, count = 777; // the range AdamW updates
    for (int pass = 0; pass < 2; ++pass) {
        const bool v = pass == 0;
        ops::column_sum(ctx, v ? cs : ocs, v ? pm : om, rows, cols);
        ops::sum(ctx, v ? s1 : os1, v ? ws : ows, v ? params : op);
        ops::sum_squares(ctx, v ? s2 : os2, v ? ws : ows, v ? grads : og);
        ops::clip_factor(ctx, v ? fac : ofac, v ? s2 : os2, 1.5f);
        ops::AdamWConfig cfg;
        cfg.lr = 0.01f;
        cfg.weight_decay = 0.1f;
        cfg.grad_scale = v ? fac : ofac;
        auto range = [&](const Tensor& t) { return t.slice(first, {i64(count)}); };
        ops::adamw_step(ctx, range(v ? params : op), range(v ? grads : og), range(v ? mom1 : om1),
                        range(v ? mom2 : om2), cfg);
    }
    EXPECT_TRUE(same(cs, ocs));
    EXPECT_TRUE(same(s1, os1));
    EXPECT_TRUE(same(s2, os2));
    EXPECT_TRUE(same(fac, ofac));
    EXPECT_TRUE(same(params, op));
    EXPECT_TRUE(same(mom2, om2));
    // Outside the range nothing moved.
    const Floats after = test::download(ctx, params);
    EXPECT_EQ(after[first - 1], p[first - 1]);
    EXPECT_EQ(after[first + count], p[first + count]);
    EXPECT_NE(after[first], p[first]);
    EXPECT_TRUE(pool.guards_intact());
}

TEST(OpsOnViews, GemmWithEpilogueAndBatches) {
    Context& ctx = test::context();
    const int M = 19, N = 23, K = 17, batch = 2;
    const Floats a = rnd(batch * M * K, 31), b = rnd(batch * K * N, 32), bias = rnd(N, 33);
    test::SlicePool pool(ctx, 8192);
    Tensor pa = pool.place({batch * M, K}, a, "A"), pb = pool.place({batch * K, N}, b, "B");
    Tensor pbias = pool.place({N}, bias, "bias"), pc = pool.place({batch * M, N}, {}, "C");
    Tensor ppre = pool.place({batch * M, N}, {}, "pre_gelu");
    Tensor pt = pool.place({M, N}, {}, "C_tn");
    pool.upload();
    Tensor oa = test::upload(ctx, a), ob = test::upload(ctx, b), obias = test::upload(ctx, bias);
    Tensor oc = ctx.tensor({batch * M, N}), opre = ctx.tensor({batch * M, N}),
           ot = ctx.tensor({M, N});
    ops::GemmDesc d;
    d.M = M;
    d.N = N;
    d.K = K;
    d.batch = batch;
    d.stride_a = M * K;
    d.stride_b = K * N;
    d.stride_c = M * N;
    d.epilogue = ops::GemmEpilogue::bias_gelu;
    ops::gemm(ctx, d, pc, &ppre, nullptr, pa, pb, &pbias);
    ops::gemm(ctx, d, oc, &opre, nullptr, oa, ob, &obias);
    // Transposed A read through a view: A^T of the first item as a [K, M] matrix is not stored,
    // so use B's first K x N block as a stored [K, M=N] operand instead.
    ops::GemmDesc t;
    t.M = M;
    t.N = N;
    t.K = K;
    t.trans_a = true;
    t.lda = M;
    Tensor pat = pa.slice(0, {K, M}), oat = oa.slice(0, {K, M});
    ops::gemm(ctx, t, pt, pat, pb);
    ops::gemm(ctx, t, ot, oat, ob);
    EXPECT_TRUE(same(pc, oc));
    EXPECT_TRUE(same(ppre, opre));
    EXPECT_TRUE(same(pt, ot));
    EXPECT_TRUE(pool.guards_intact());
}

TEST(OpsOnViews, AttentionForwardBackwardFromAFusedQkvView) {
    Context& ctx = test::context();
    const int B = 2, H = 2, T = 11, D = 32, C = H * D;
    const Floats qkv = rnd(B * T * 3 * C, 41), dout = rnd(B * T * C, 42);
    std::vector<int> mask(B * T, 1);
    mask[3] = 0;
    mask[T + 7] = 0;
    ops::AttentionDesc d;
    d.batch = B;
    d.heads = H;
    d.q_len = T;
    d.kv_len = T;
    d.head_dim = D;
    d.q_token_stride = d.k_token_stride = d.v_token_stride = 3 * C;
    d.k_offset = C;
    d.v_offset = 2 * C;
    const std::size_t wsn = ops::attention_workspace_elements(d);
    test::SlicePool pool(ctx, 16384 + wsn);
    Tensor pq = pool.place({B * T, 3 * C}, qkv, "qkv");
    Tensor pm = pool.place_i32({B, T}, mask, "mask");
    Tensor po = pool.place({B * T, C}, {}, "out"), pl = pool.place({B * H * T}, {}, "lse");
    Tensor pdo = pool.place({B * T, C}, dout, "d_out");
    Tensor pdq = pool.place({B * T, 3 * C}, {}, "d_qkv");
    ops::AttentionWorkspace pws{pool.place({i64(wsn)}, {}, "delta")};
    pool.upload();
    // The unused elements of the fused gradient are left alone by the kernels; give both runs
    // the same starting values there.
    ops::fill(ctx, pdq, 0.f);
    Tensor oq = test::upload(ctx, qkv), oo = ctx.tensor({B * T, C}), ol = ctx.tensor({B * H * T});
    Tensor om = ctx.tensor({B, T}, DType::i32);
    ctx.write(om, mask);
    Tensor odo = test::upload(ctx, dout), odq = test::upload(ctx, Floats(B * T * 3 * C, 0.f));
    ops::AttentionWorkspace ows{ctx.tensor({i64(wsn)})};
    ops::attention_forward(ctx, d, po, pl, pq, pq, pq, &pm);
    ops::attention_forward(ctx, d, oo, ol, oq, oq, oq, &om);
    ops::attention_backward(ctx, d, pdq, pdq, pdq, pws, pdo, pq, pq, pq, &pm, po, pl);
    ops::attention_backward(ctx, d, odq, odq, odq, ows, odo, oq, oq, oq, &om, oo, ol);
    EXPECT_TRUE(same(po, oo));
    EXPECT_TRUE(same(pl, ol));
    EXPECT_TRUE(same(pdq, odq));
    EXPECT_TRUE(pool.guards_intact());
}

TEST(OpsOnViews, TriplaneAndSdfOfOneSceneOfABatch) {
    Context& ctx = test::context();
    ops::SdfDesc d;
    d.plane.channels = 8;
    d.plane.resolution = 9;
    d.plane.bound = 1.1f;
    d.hidden = 16;
    d.layers = 2;
    d.beta = 10.f;
    const int P = 301, G = 5, scenes = 3, scene = 1;
    const std::size_t plane_n = 3u * 9 * 9 * 8, pc = ops::sdf_param_count(d);
    const Floats planes = rnd(scenes * plane_n, 51), params = rnd(pc, 52, -0.5f, 0.5f);
    const Floats pts = rnd(P * 3, 53, -1.2f, 1.2f), dsdf = rnd(P, 54), dfeat = rnd(P * 8, 55);
    test::SlicePool pool(ctx, 128 * 1024);
    Tensor pplanes = pool.place({scenes, i64(plane_n)}, planes, "planes");
    Tensor pparams = pool.place({i64(pc)}, params, "params"), ppts = pool.place({P, 3}, pts, "pts");
    Tensor feat = pool.place({P, 8}, {}, "features"), sdf = pool.place({P}, {}, "sdf");
    Tensor grid = pool.place({G, G, G}, {}, "grid"), pds = pool.place({P}, dsdf, "d_sdf");
    Tensor pdf = pool.place({P, 8}, dfeat, "d_features");
    Tensor dplanes = pool.place({i64(plane_n)}, Floats(plane_n, 0.f), "d_planes");
    Tensor dpts = pool.place({P, 3}, {}, "d_points"),
           dparams = pool.place({i64(pc)}, Floats(pc, 0.f), "d_params");
    Tensor dplanes2 = pool.place({i64(plane_n)}, Floats(plane_n, 0.f), "d_planes_sdf");
    Tensor dpts2 = pool.place({P, 3}, {}, "d_points_sdf");
    Tensor pws = pool.place(
        {i64(std::max(ops::triplane_backward_workspace_elements(ctx.device(), d.plane, P),
                      ops::sdf_backward_workspace_elements(ctx.device(), d, P)))},
        {}, "workspace");
    pool.upload();
    const Tensor one = pplanes.rows(scene, 1).reshaped({i64(plane_n)});

    Tensor oplanes = test::upload(
        ctx, Floats(planes.begin() + scene * plane_n, planes.begin() + (scene + 1) * plane_n));
    Tensor oparams = test::upload(ctx, params), opts = test::upload(ctx, pts);
    Tensor ofeat = ctx.tensor({P, 8}), osdf = ctx.tensor({P}), ogrid = ctx.tensor({G, G, G});
    Tensor ods = test::upload(ctx, dsdf), odf = test::upload(ctx, dfeat);
    Tensor odplanes = test::upload(ctx, Floats(plane_n, 0.f)), odpts = ctx.tensor({P, 3});
    Tensor odparams = test::upload(ctx, Floats(pc, 0.f)),
           odplanes2 = test::upload(ctx, Floats(plane_n, 0.f));
    Tensor odpts2 = ctx.tensor({P, 3});

    // The workspaces are views too: one carved from the pool, one a buffer of its own.
    const std::size_t tri_ws = ops::triplane_backward_workspace_elements(ctx.device(), d.plane, P);
    const std::size_t sdf_ws = ops::sdf_backward_workspace_elements(ctx.device(), d, P);
    Tensor ow1 = ctx.tensor({i64(tri_ws)}), ow2 = ctx.tensor({i64(sdf_ws)});
    for (int pass = 0; pass < 2; ++pass) {
        const bool v = pass == 0;
        const Tensor& pl = v ? one : oplanes;
        const Tensor w1 = v ? pws.slice(0, {i64(tri_ws)}) : ow1;
        const Tensor w2 = v ? pws.slice(0, {i64(sdf_ws)}) : ow2;
        ops::triplane_forward(ctx, d.plane, v ? feat : ofeat, v ? ppts : opts, pl, P);
        ops::triplane_backward(ctx, d.plane, v ? &dpts : &odpts, v ? dplanes : odplanes, w1,
                               v ? pdf : odf, v ? ppts : opts, pl, P);
        ops::sdf_forward(ctx, d, v ? sdf : osdf, nullptr, v ? ppts : opts, pl,
                         v ? pparams : oparams, P);
        ops::sdf_grid(ctx, d, v ? grid : ogrid, pl, v ? pparams : oparams, G);
        ops::sdf_backward(ctx, d, v ? &dpts2 : &odpts2, v ? &dplanes2 : &odplanes2,
                          v ? dparams : odparams, w2, v ? pds : ods, nullptr, v ? ppts : opts, pl,
                          v ? pparams : oparams, P);
    }
    EXPECT_TRUE(same(feat, ofeat));
    EXPECT_TRUE(same(dplanes, odplanes));
    EXPECT_TRUE(same(dpts, odpts));
    EXPECT_TRUE(same(sdf, osdf));
    EXPECT_TRUE(same(grid, ogrid));
    EXPECT_TRUE(same(dparams, odparams));
    EXPECT_TRUE(same(dpts2, odpts2));
    EXPECT_TRUE(same(dplanes2, odplanes2));
    EXPECT_TRUE(pool.guards_intact());
}
