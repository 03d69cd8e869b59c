// Row ops against double-precision host references: gather by i32 index (out-of-range indices
// give zero rows) and its scatter-add backward (accumulating, deterministic), per-row scaling and
// its backward (assigned) under the device and tree tunables, axpby_rows, central finite
// differences, in-place use, views at odd offsets, sentinels and bit-identical repeats.
#include "runtime/ops/rows.hpp"
#include "tests/support/slice_pool.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <climits>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

using namespace gcray;

namespace {

using Floats = std::vector<float>;

// n indices into a table of `rows`, about one in seven out of range (negative, rows, huge).
std::vector<int> random_indices(int n, int rows, unsigned seed) {
    std::mt19937 rng(seed);
    std::vector<int> idx(static_cast<std::size_t>(n));
    const int bad[4] = {-1, rows, INT_MAX, INT_MIN};
    for (int i = 0; i < n; ++i)
        idx[static_cast<std::size_t>(i)] =
            rng() % 7 == 0 ? bad[rng() % 4] : static_cast<int>(rng() % static_cast<unsigned>(rows));
    return idx;
}

Tensor upload_ints(Context& ctx, const std::vector<int>& v) {
    Tensor t = ctx.tensor({static_cast<std::int64_t>(std::max<std::size_t>(v.size(), 1))},
                          DType::i32, "idx");
    if (!v.empty())
        ctx.write(t, v);
    return t;
}

std::size_t sz(int a, int b) {
    return static_cast<std::size_t>(a) * static_cast<std::size_t>(b);
}

struct Case {
    int n, rows, cols;
};

std::string name(const Case& c) {
    return "n " + std::to_string(c.n) + ", rows " + std::to_string(c.rows) + ", cols " +
           std::to_string(c.cols);
}

} // namespace

TEST(GatherRows, GatherAndScatterAddMatchHost) {
    Context& ctx = test::context();
    for (const Case& k : {Case{1, 2, 1}, Case{13, 2, 7}, Case{300, 5, 129}, Case{37, 100, 3}}) {
        SCOPED_TRACE(name(k));
        const Floats table = test::random_floats(sz(k.rows, k.cols), 1);
        const Floats g = test::random_floats(sz(k.n, k.cols), 2);
        const Floats d0 = test::random_floats(sz(k.rows, k.cols), 3);
        const std::vector<int> idx = random_indices(k.n, k.rows, 4);
        Tensor tt = test::upload(ctx, table), tg = test::upload(ctx, g);
        Tensor ti = upload_ints(ctx, idx);
        test::Guarded out = test::guarded(ctx, sz(k.n, k.cols));
        test::Guarded dt = test::guarded(ctx, sz(k.rows, k.cols));
        test::upload_guarded(ctx, out, {});
        test::upload_guarded(ctx, dt, d0);
        ops::gather_rows(ctx, out.view, ti, tt, k.n, k.rows, k.cols);
        ops::scatter_add_rows(ctx, dt.view, tg, ti, k.n, k.rows, k.cols);
        std::vector<double> ref(sz(k.n, k.cols), 0.0), ref_d(d0.begin(), d0.end());
        for (int i = 0; i < k.n; ++i) {
            const int r = idx[static_cast<std::size_t>(i)];
            if (r < 0 || r >= k.rows)
                continue; // zero row, no gradient
            for (int c = 0; c < k.cols; ++c) {
                ref[sz(i, k.cols) + c] = table[sz(r, k.cols) + c];
                ref_d[sz(r, k.cols) + c] += g[sz(i, k.cols) + c];
            }
        }
        EXPECT_TRUE(
            test::close_logged("gather " + name(k), test::download_guarded(ctx, out), ref, 0, 0));
        EXPECT_TRUE(test::close_logged("scatter-add " + name(k), test::download_guarded(ctx, dt),
                                       ref_d, 1e-6 + 2e-7 * k.n, 1e-6));
    }
}

class ScaleRows : public ::testing::TestWithParam<int> {};

TEST_P(ScaleRows, ForwardAndBackwardMatchHost) {
    Context& ctx = test::context();
    const ops::RowsParams p =
        GetParam() == 0 ? ops::rows_params(ctx.device()) : ops::RowsParams{64};
    for (const Case& k : {Case{0, 1, 1}, Case{0, 3, 7}, Case{0, 8, 3585}, Case{0, 37, 129}}) {
        SCOPED_TRACE(name(k));
        const std::size_t n = sz(k.rows, k.cols);
        const Floats x = test::random_floats(n, 11), y = test::random_floats(n, 12);
        const Floats s = test::random_floats(static_cast<std::size_t>(k.rows), 13, 0.f, 1.f);
        const Floats b = test::random_floats(static_cast<std::size_t>(k.rows), 14, 0.f, 1.f);
        const Floats g = test::random_floats(n, 15);
        Tensor tx = test::upload(ctx, x), ty = test::upload(ctx, y), ts = test::upload(ctx, s);
        Tensor tb = test::upload(ctx, b), tg = test::upload(ctx, g);
        test::Guarded out = test::guarded(ctx, n), dx = test::guarded(ctx, n);
        test::Guarded ds = test::guarded(ctx, static_cast<std::size_t>(k.rows));
        test::Guarded nz = test::guarded(ctx, n);
        for (const test::Guarded* t : {&out, &dx, &ds, &nz})
            test::upload_guarded(ctx, *t, {});
        ops::scale_rows(ctx, out.view, tx, ts, k.rows, k.cols);
        ops::scale_rows_backward(ctx, dx.view, ds.view, tg, tx, ts, k.rows, k.cols, p);
        ops::axpby_rows(ctx, nz.view, ts, tx, tb, ty, k.rows, k.cols);
        std::vector<double> ref(n), ref_dx(n), ref_ds(static_cast<std::size_t>(k.rows), 0.0),
            ref_nz(n);
        for (int r = 0; r < k.rows; ++r)
            for (int c = 0; c < k.cols; ++c) {
                const std::size_t i = sz(r, k.cols) + static_cast<std::size_t>(c);
                ref[i] = static_cast<double>(s[r]) * x[i];
                ref_dx[i] = static_cast<double>(s[r]) * g[i];
                ref_ds[r] += static_cast<double>(g[i]) * x[i];
                ref_nz[i] = static_cast<double>(s[r]) * x[i] + static_cast<double>(b[r]) * y[i];
            }
        EXPECT_TRUE(
            test::close_logged("scale_rows", test::download_guarded(ctx, out), ref, 1e-7, 1e-6));
        EXPECT_TRUE(test::close_logged("scale_rows d_x", test::download_guarded(ctx, dx), ref_dx,
                                       1e-7, 1e-6));
        EXPECT_TRUE(test::close_logged("scale_rows d_s", test::download_guarded(ctx, ds), ref_ds,
                                       1e-6 + 2e-7 * k.cols, 1e-5));
        EXPECT_TRUE(
            test::close_logged("axpby_rows", test::download_guarded(ctx, nz), ref_nz, 1e-7, 1e-6));
    }
}

TEST_P(ScaleRows, RepeatedRunsAreBitIdentical) {
    Context& ctx = test::context();
    const ops::RowsParams p =
        GetParam() == 0 ? ops::rows_params(ctx.device()) : ops::RowsParams{64};
    const int rows = 9, cols = 20001, n = 517, trows = 3;
    Tensor tx = test::upload(ctx, test::random_floats(sz(rows, cols), 21));
    Tensor ts = test::upload(ctx, test::random_floats(static_cast<std::size_t>(rows), 22));
    Tensor tg = test::upload(ctx, test::random_floats(sz(rows, cols), 23));
    Tensor tgo = test::upload(ctx, test::random_floats(sz(n, 5), 24));
    Tensor ti = upload_ints(ctx, random_indices(n, trows, 25));
    Floats first;
    for (int run = 0; run < 3; ++run) {
        Tensor dx = ctx.tensor({rows, cols}), ds = ctx.tensor({rows});
        Tensor dt = test::upload(ctx, Floats(sz(trows, 5), 0.f));
        ops::scale_rows_backward(ctx, dx, ds, tg, tx, ts, rows, cols, p);
        ops::scatter_add_rows(ctx, dt, tgo, ti, n, trows, 5);
        Floats all = test::download(ctx, ds);
        for (const Tensor* t : {&dx, &dt}) {
            const Floats v = test::download(ctx, *t);
            all.insert(all.end(), v.begin(), v.end());
        }
        if (run == 0)
            first = all;
        else
            EXPECT_TRUE(test::bit_identical(first, all));
    }
}

INSTANTIATE_TEST_SUITE_P(Tunables, ScaleRows, ::testing::Values(0, 1),
                         [](const ::testing::TestParamInfo<int>& i) {
                             return std::string(i.param == 0 ? "DeviceDefaults" : "RowTrees");
                         });

// L = sum(out * w) for out = scale_rows(gather_rows(table, idx), s): the device backwards chained
// against central differences of the double forward, for table (accumulated from 0) and s.
TEST(RowsBackward, ChainedBackwardMatchesFiniteDifferences) {
    Context& ctx = test::context();
    const int n = 11, trows = 3, cols = 5;
    const Floats table = test::random_floats(sz(trows, cols), 31);
    const Floats s = test::random_floats(static_cast<std::size_t>(n), 32);
    const Floats w = test::random_floats(sz(n, cols), 33);
    const std::vector<int> idx = random_indices(n, trows, 34);
    Tensor tt = test::upload(ctx, table), ts = test::upload(ctx, s), tw = test::upload(ctx, w);
    Tensor ti = upload_ints(ctx, idx), g = ctx.tensor({n, cols}), dg = ctx.tensor({n, cols});
    Tensor ds = ctx.tensor({n}), dt = test::upload(ctx, Floats(sz(trows, cols), 0.f));
    ops::gather_rows(ctx, g, ti, tt, n, trows, cols);
    ops::scale_rows_backward(ctx, dg, ds, tw, g, ts, n, cols);
    ops::scatter_add_rows(ctx, dt, dg, ti, n, trows, cols);
    std::vector<double> td(table.begin(), table.end()), sd(s.begin(), s.end());
    auto loss = [&] {
        double l = 0;
        for (int i = 0; i < n; ++i) {
            const int r = idx[static_cast<std::size_t>(i)];
            for (int c = 0; c < cols; ++c) {
                const double v = (r >= 0 && r < trows) ? td[sz(r, cols) + c] : 0.0;
                l += sd[i] * v * w[sz(i, cols) + c];
            }
        }
        return l;
    };
    const double h = 1e-4;
    auto central = [&](std::vector<double>& v, std::size_t i) {
        const double keep = v[i];
        v[i] = keep + h;
        const double lp = loss();
        v[i] = keep - h;
        const double lm = loss();
        v[i] = keep;
        return (lp - lm) / (2 * h);
    };
    std::vector<double> fd_t(td.size()), fd_s(sd.size());
    for (std::size_t i = 0; i < td.size(); ++i)
        fd_t[i] = central(td, i);
    for (std::size_t i = 0; i < sd.size(); ++i)
        fd_s[i] = central(sd, i);
    EXPECT_TRUE(test::close_logged("d_table vs finite differences", test::download(ctx, dt), fd_t,
                                   1e-6, 1e-5));
    EXPECT_TRUE(
        test::close_logged("d_s vs finite differences", test::download(ctx, ds), fd_s, 1e-6, 1e-5));
}

TEST(RowsInPlace, OutputMayBeTheInput) {
    Context& ctx = test::context();
    Tensor x = test::upload(ctx, {1.f, 2.f, 3.f, 4.f, 5.f, 6.f}),
           s = test::upload(ctx, {2.f, -1.f});
    Tensor b = test::upload(ctx, {1.f, 0.5f}),
           y = test::upload(ctx, {1.f, 1.f, 1.f, 2.f, 2.f, 2.f});
    ops::scale_rows(ctx, x, x, s, 2, 3);
    EXPECT_EQ(test::download(ctx, x), (Floats{2.f, 4.f, 6.f, -4.f, -5.f, -6.f}));
    ops::axpby_rows(ctx, y, s, x, b, y, 2, 3);
    EXPECT_EQ(test::download(ctx, y), (Floats{5.f, 9.f, 13.f, 5.f, 6.f, 7.f}));
    Tensor d = test::upload(ctx, {1.f, 1.f, 1.f, 1.f, 1.f, 1.f}), ds = ctx.tensor({2});
    ops::scale_rows_backward(ctx, d, ds, d, x, s, 2, 3); // d_x over d_out
    EXPECT_EQ(test::download(ctx, d), (Floats{2.f, 2.f, 2.f, -1.f, -1.f, -1.f}));
    EXPECT_EQ(test::download(ctx, ds), (Floats{12.f, -15.f}));
}

// Views at odd offsets of one shared buffer (indices among the floats), bit for bit against
// tensors of their own, sentinels untouched.
TEST(RowsViews, OddOffsetsMatchOwnTensors) {
    Context& ctx = test::context();
    const int n = 29, trows = 4, cols = 13;
    const Floats table = test::random_floats(sz(trows, cols), 41),
                 g = test::random_floats(sz(n, cols), 42);
    const Floats s = test::random_floats(static_cast<std::size_t>(n), 43);
    const std::vector<int> idx = random_indices(n, trows, 44);
    test::SlicePool pool(ctx, 4096);
    Tensor pt = pool.place({trows, cols}, table, "table"), pi = pool.place_i32({n}, idx, "idx");
    Tensor pg = pool.place({n, cols}, g, "d_out"), ps = pool.place({n}, s, "s");
    Tensor pout = pool.place({n, cols}, {}, "gathered"),
           pdt = pool.place({trows, cols}, Floats(sz(trows, cols), 0.f), "d_table");
    Tensor psc = pool.place({n, cols}, {}, "scaled"), pdx = pool.place({n, cols}, {}, "d_x");
    Tensor pds = pool.place({n}, {}, "d_s"), pnz = pool.place({n, cols}, {}, "noised");
    pool.upload();
    Tensor tt = test::upload(ctx, table), ti = upload_ints(ctx, idx), tg = test::upload(ctx, g);
    Tensor ts = test::upload(ctx, s), tout = ctx.tensor({n, cols});
    Tensor tdt = test::upload(ctx, Floats(sz(trows, cols), 0.f)), tsc = ctx.tensor({n, cols});
    Tensor tdx = ctx.tensor({n, cols}), tds = ctx.tensor({n}), tnz = ctx.tensor({n, cols});
    ops::gather_rows(ctx, pout, pi, pt, n, trows, cols);
    ops::scatter_add_rows(ctx, pdt, pg, pi, n, trows, cols);
    ops::scale_rows(ctx, psc, pout, ps, n, cols);
    ops::scale_rows_backward(ctx, pdx, pds, pg, pout, ps, n, cols);
    ops::axpby_rows(ctx, pnz, ps, pout, ps, pg, n, cols);
    ops::gather_rows(ctx, tout, ti, tt, n, trows, cols);
    ops::scatter_add_rows(ctx, tdt, tg, ti, n, trows, cols);
    ops::scale_rows(ctx, tsc, tout, ts, n, cols);
    ops::scale_rows_backward(ctx, tdx, tds, tg, tout, ts, n, cols);
    ops::axpby_rows(ctx, tnz, ts, tout, ts, tg, n, cols);
    EXPECT_TRUE(test::bit_identical(test::download(ctx, pout), test::download(ctx, tout)));
    EXPECT_TRUE(test::bit_identical(test::download(ctx, pdt), test::download(ctx, tdt)));
    EXPECT_TRUE(test::bit_identical(test::download(ctx, psc), test::download(ctx, tsc)));
    EXPECT_TRUE(test::bit_identical(test::download(ctx, pdx), test::download(ctx, tdx)));
    EXPECT_TRUE(test::bit_identical(test::download(ctx, pds), test::download(ctx, tds)));
    EXPECT_TRUE(test::bit_identical(test::download(ctx, pnz), test::download(ctx, tnz)));
    EXPECT_TRUE(pool.guards_intact());
}

TEST(RowsErrors, BadArgumentsAreRejected) {
    Context& ctx = test::context();
    Tensor table = ctx.tensor({2, 4}), out = ctx.tensor({5, 4}),
           idx = upload_ints(ctx, {0, 1, 0, 1, 0});
    Tensor fidx = ctx.tensor({5}), s = ctx.tensor({5});
    EXPECT_THROW(ops::gather_rows(ctx, out, fidx, table, 5, 2, 4), InvalidArgument); // f32 idx
    EXPECT_THROW(ops::gather_rows(ctx, out, idx, table, 5, 3, 4), InvalidArgument);  // table
    EXPECT_THROW(ops::gather_rows(ctx, out, idx, table, 6, 2, 4), InvalidArgument);  // idx
    EXPECT_THROW(ops::scatter_add_rows(ctx, out.slice(0, {8}), out, idx, 5, 2, 4),
                 InvalidArgument); // overlap
    EXPECT_THROW(ops::scale_rows(ctx, out.slice(1, {19}), out.slice(0, {19}), s, 4, 4),
                 InvalidArgument);
    EXPECT_THROW(ops::scale_rows_backward(ctx, out, s, out, out, s, 5, 4), InvalidArgument);
    EXPECT_THROW(ops::scale_rows_backward(ctx, out, s, out, table, ctx.tensor({5}), 5, 4,
                                          ops::RowsParams{3}),
                 InvalidArgument);
    EXPECT_THROW(ops::axpby_rows(ctx, out, s, out, s, out, 5, 5), InvalidArgument);
}
