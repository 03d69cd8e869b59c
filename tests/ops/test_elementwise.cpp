// Elementwise ops against a double-precision host reference, at sizes that are not multiples of
// the work-group size, with guards against writes past the end.
#include "runtime/ops/elementwise.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

using namespace gcray;

class Elementwise : public ::testing::TestWithParam<std::size_t> {};

TEST_P(Elementwise, MatchesHostReference) {
    Context& ctx = test::context();
    const std::size_t n = GetParam();
    const auto a = test::random_floats(n, 11);
    const auto b = test::random_floats(n, 12);
    Tensor ta = test::upload(ctx, a), tb = test::upload(ctx, b);
    test::Guarded out = test::guarded(ctx, n);
    std::vector<double> ref(n);

    test::upload_guarded(ctx, out, {});
    ops::axpby(ctx, out.view, 0.75f, ta, -1.5f, tb);
    for (std::size_t i = 0; i < n; ++i)
        ref[i] = 0.75 * a[i] - 1.5 * b[i];
    EXPECT_TRUE(test::all_close(test::download_guarded(ctx, out), ref, 1e-6, 1e-6));

    ops::mul(ctx, out.view, ta, tb);
    for (std::size_t i = 0; i < n; ++i)
        ref[i] = static_cast<double>(a[i]) * b[i];
    EXPECT_TRUE(test::all_close(test::download_guarded(ctx, out), ref, 1e-7, 1e-6));

    ops::scale(ctx, out.view, ta, -3.f);
    for (std::size_t i = 0; i < n; ++i)
        ref[i] = -3.0 * a[i];
    EXPECT_TRUE(test::all_close(test::download_guarded(ctx, out), ref, 0, 1e-7));

    ops::copy(ctx, out.view, tb);
    EXPECT_TRUE(test::bit_identical(test::download_guarded(ctx, out), b));

    ops::fill(ctx, out.view, 0.125f);
    EXPECT_EQ(test::download_guarded(ctx, out), std::vector<float>(n, 0.125f));
}

INSTANTIATE_TEST_SUITE_P(Sizes, Elementwise, ::testing::Values(1, 7, 255, 257, 4099));

TEST(ElementwiseAliasing, OutputMayAliasInput) {
    Context& ctx = test::context();
    Tensor t = test::upload(ctx, {1.f, 2.f, 3.f});
    ops::axpby(ctx, t, 2.f, t, 1.f, t);
    EXPECT_EQ(test::download(ctx, t), (std::vector<float>{3.f, 6.f, 9.f}));
}

// ---------------------------------------------------------------------------------------------
// Broadcast ops: add_rows (bias, positional embeddings), adaLN modulate and the gated residual,
// forward and backward against double host references on odd shapes, with the per-sample vectors
// taken in place from a [B, 6C] projection; backwards against central finite differences.

namespace {

struct Btc {
    int B, T, C;
};
const std::vector<Btc> kBtc = {{1, 1, 1}, {1, 37, 5}, {3, 1, 129}, {3, 37, 129}, {2, 5, 64}};

std::string btc_name(const Btc& s) {
    return "B " + std::to_string(s.B) + ", T " + std::to_string(s.T) + ", C " + std::to_string(s.C);
}

std::size_t count(const Btc& s) {
    return static_cast<std::size_t>(s.B) * static_cast<std::size_t>(s.T) *
           static_cast<std::size_t>(s.C);
}

// Vector k of a [B, 6C] projection: element (b, c) at b * 6C + k * C + c.
double proj_at(const std::vector<float>& proj, const Btc& s, int k, int b, int c) {
    return proj[static_cast<std::size_t>(b) * 6 * s.C + static_cast<std::size_t>(k) * s.C + c];
}
ops::RowVectors chunk(const Tensor& t, const Btc& s, int k) {
    return {t, 6 * s.C, k * s.C};
}

} // namespace

TEST(BroadcastOps, AddRowsForwardAndBackwardMatchHost) {
    Context& ctx = test::context();
    for (const Btc& s : kBtc) {
        SCOPED_TRACE(btc_name(s));
        const int rows = s.B * s.T;
        const std::size_t n = count(s), nb = static_cast<std::size_t>(s.T) * s.C;
        const auto x = test::random_floats(n, 1), pos = test::random_floats(nb, 2);
        const auto d_out = test::random_floats(n, 3), db0 = test::random_floats(nb, 4);
        Tensor tx = test::upload(ctx, x), tp = test::upload(ctx, pos),
               tdo = test::upload(ctx, d_out);
        test::Guarded out = test::guarded(ctx, n), db = test::guarded(ctx, nb);
        test::upload_guarded(ctx, out, {});
        test::upload_guarded(ctx, db, db0);
        ops::add_rows(ctx, out.view, tx, tp, rows, s.C, s.T); // positional embeddings
        ops::add_rows_backward(ctx, db.view, tdo, rows, s.C, s.T);
        std::vector<double> ref(n), ref_db(db0.begin(), db0.end());
        for (std::size_t i = 0; i < n; ++i) {
            const std::size_t p = i % nb; // (t, c) of element i
            ref[i] = static_cast<double>(x[i]) + pos[p];
            ref_db[p] += d_out[i]; // d(sum(out * d_out)) / d pos, accumulated
        }
        EXPECT_TRUE(test::all_close(test::download_guarded(ctx, out), ref, 1e-7, 1e-6));
        EXPECT_TRUE(test::all_close(test::download_guarded(ctx, db), ref_db, 1e-6, 1e-6));
    }
}

TEST(BroadcastOps, ModulateAndGatedAddMatchHost) {
    Context& ctx = test::context();
    for (const Btc& s : kBtc) {
        SCOPED_TRACE(btc_name(s));
        const std::size_t n = count(s), np = static_cast<std::size_t>(s.B) * 6 * s.C;
        const auto x = test::random_floats(n, 11), y = test::random_floats(n, 12);
        const auto proj = test::random_floats(np, 13), d_out = test::random_floats(n, 14);
        Tensor tx = test::upload(ctx, x), ty = test::upload(ctx, y), tpr = test::upload(ctx, proj);
        Tensor tdo = test::upload(ctx, d_out);
        test::Guarded out = test::guarded(ctx, n), dx = test::guarded(ctx, n);
        test::Guarded dproj = test::guarded(ctx, np);
        const std::vector<float> marker(np, 0.5f); // untouched chunks must keep it
        test::upload_guarded(ctx, out, {});
        test::upload_guarded(ctx, dx, {});
        test::upload_guarded(ctx, dproj, marker);

        // shift = chunk 0, scale = chunk 1, gate = chunk 2 of the projection
        ops::modulate(ctx, out.view, tx, chunk(tpr, s, 0), chunk(tpr, s, 1), s.B, s.T, s.C);
        ops::modulate_backward(ctx, dx.view, chunk(dproj.view, s, 0), chunk(dproj.view, s, 1), tdo,
                               tx, chunk(tpr, s, 1), s.B, s.T, s.C);
        std::vector<double> ref(n), ref_dx(n), ref_dproj(marker.begin(), marker.end());
        for (int b = 0; b < s.B; ++b)
            for (int c = 0; c < s.C; ++c) {
                double dsh = 0, dsc = 0;
                for (int t = 0; t < s.T; ++t) {
                    const std::size_t i = (static_cast<std::size_t>(b) * s.T + t) * s.C + c;
                    ref[i] = x[i] * (1 + proj_at(proj, s, 1, b, c)) + proj_at(proj, s, 0, b, c);
                    ref_dx[i] = d_out[i] * (1 + proj_at(proj, s, 1, b, c));
                    dsh += d_out[i];
                    dsc += static_cast<double>(d_out[i]) * x[i];
                }
                ref_dproj[static_cast<std::size_t>(b) * 6 * s.C + c] = dsh;
                ref_dproj[static_cast<std::size_t>(b) * 6 * s.C + s.C + c] = dsc;
            }
        EXPECT_TRUE(test::all_close(test::download_guarded(ctx, out), ref, 1e-6, 1e-6)) << "mod";
        EXPECT_TRUE(test::all_close(test::download_guarded(ctx, dx), ref_dx, 1e-6, 1e-6));
        EXPECT_TRUE(test::all_close(test::download_guarded(ctx, dproj), ref_dproj, 1e-5, 1e-5));

        ops::gated_add(ctx, out.view, tx, chunk(tpr, s, 2), ty, s.B, s.T, s.C);
        ops::gated_add_backward(ctx, dx.view, chunk(dproj.view, s, 2), tdo, ty, chunk(tpr, s, 2),
                                s.B, s.T, s.C);
        for (int b = 0; b < s.B; ++b)
            for (int c = 0; c < s.C; ++c) {
                double dg = 0;
                for (int t = 0; t < s.T; ++t) {
                    const std::size_t i = (static_cast<std::size_t>(b) * s.T + t) * s.C + c;
                    ref[i] = x[i] + proj_at(proj, s, 2, b, c) * y[i];
                    ref_dx[i] = d_out[i] * proj_at(proj, s, 2, b, c);
                    dg += static_cast<double>(d_out[i]) * y[i];
                }
                ref_dproj[static_cast<std::size_t>(b) * 6 * s.C + 2 * s.C + c] = dg;
            }
        EXPECT_TRUE(test::all_close(test::download_guarded(ctx, out), ref, 1e-6, 1e-6)) << "gate";
        EXPECT_TRUE(test::all_close(test::download_guarded(ctx, dx), ref_dx, 1e-6, 1e-6));
        EXPECT_TRUE(test::all_close(test::download_guarded(ctx, dproj), ref_dproj, 1e-5, 1e-5));
    }
}

// L = sum(out * W) for out = gated_add(resid, gate, modulate(x, shift, scale)): the device
// backwards chained (d_resid = W) against central differences (step 1e-5, double) of the double
// forward, for x, shift, scale and gate. Tolerance 1e-5 absolute + 1e-4 relative.
TEST(BroadcastOps, ChainedBackwardMatchesFiniteDifferences) {
    Context& ctx = test::context();
    const Btc s{2, 7, 9};
    const std::size_t n = count(s), np = static_cast<std::size_t>(s.B) * 6 * s.C;
    const auto x = test::random_floats(n, 21), resid = test::random_floats(n, 22);
    const auto proj = test::random_floats(np, 23), w = test::random_floats(n, 24);
    Tensor tx = test::upload(ctx, x), tr = test::upload(ctx, resid), tpr = test::upload(ctx, proj);
    Tensor tw = test::upload(ctx, w), tm = ctx.tensor({static_cast<std::int64_t>(n)});
    Tensor tout = ctx.tensor({static_cast<std::int64_t>(n)}), dm = ctx.tensor(tm.shape());
    Tensor dx = ctx.tensor(tm.shape()), dproj = test::upload(ctx, std::vector<float>(np, 0.f));
    ops::modulate(ctx, tm, tx, chunk(tpr, s, 0), chunk(tpr, s, 1), s.B, s.T, s.C);
    ops::gated_add(ctx, tout, tr, chunk(tpr, s, 2), tm, s.B, s.T, s.C);
    ops::gated_add_backward(ctx, dm, chunk(dproj, s, 2), tw, tm, chunk(tpr, s, 2), s.B, s.T, s.C);
    ops::modulate_backward(ctx, dx, chunk(dproj, s, 0), chunk(dproj, s, 1), dm, tx,
                           chunk(tpr, s, 1), s.B, s.T, s.C);
    std::vector<double> xd(x.begin(), x.end()), pd(proj.begin(), proj.end());
    auto loss = [&] {
        double l = 0;
        for (int b = 0; b < s.B; ++b)
            for (int t = 0; t < s.T; ++t)
                for (int c = 0; c < s.C; ++c) {
                    const std::size_t i = (static_cast<std::size_t>(b) * s.T + t) * s.C + c;
                    const std::size_t o = static_cast<std::size_t>(b) * 6 * s.C + c;
                    const double m = xd[i] * (1 + pd[o + s.C]) + pd[o];
                    l += (resid[i] + pd[o + 2 * s.C] * m) * w[i];
                }
        return l;
    };
    const double h = 1e-5;
    auto central = [&](std::vector<double>& v, std::size_t i) {
        const double keep = v[i];
        v[i] = keep + h;
        const double lp = loss();
        v[i] = keep - h;
        const double lm = loss();
        v[i] = keep;
        return (lp - lm) / (2 * h);
    };
    std::vector<double> fd_x(n), fd_p(np, 0.0);
    for (std::size_t i = 0; i < n; ++i)
        fd_x[i] = central(xd, i);
    for (std::size_t i = 0; i < np; ++i)
        fd_p[i] = (i % (6 * s.C)) < static_cast<std::size_t>(3 * s.C) ? central(pd, i) : 0.0;
    EXPECT_TRUE(test::all_close(test::download(ctx, dx), fd_x, 1e-5, 1e-4)) << "dx";
    EXPECT_TRUE(test::all_close(test::download(ctx, dproj), fd_p, 1e-5, 1e-4))
        << "d shift/scale/gate";
}

TEST(BroadcastOps, RepeatedRunsAreBitIdentical) {
    Context& ctx = test::context();
    const Btc s{3, 257, 37};
    const std::size_t n = count(s), np = static_cast<std::size_t>(s.B) * 6 * s.C;
    Tensor tx = test::upload(ctx, test::random_floats(n, 31));
    Tensor tpr = test::upload(ctx, test::random_floats(np, 32));
    Tensor tdo = test::upload(ctx, test::random_floats(n, 33));
    std::vector<float> first;
    for (int run = 0; run < 2; ++run) {
        Tensor dx = ctx.tensor({static_cast<std::int64_t>(n)});
        Tensor dproj = test::upload(ctx, std::vector<float>(np, 0.f));
        Tensor dpos =
            test::upload(ctx, std::vector<float>(static_cast<std::size_t>(s.T) * s.C, 0.f));
        ops::modulate_backward(ctx, dx, chunk(dproj, s, 0), chunk(dproj, s, 1), tdo, tx,
                               chunk(tpr, s, 1), s.B, s.T, s.C);
        ops::gated_add_backward(ctx, dx, chunk(dproj, s, 2), tdo, tx, chunk(tpr, s, 2), s.B, s.T,
                                s.C);
        ops::add_rows_backward(ctx, dpos, tdo, s.B * s.T, s.C, s.T);
        std::vector<float> all = test::download(ctx, dproj);
        const auto p = test::download(ctx, dpos), d = test::download(ctx, dx);
        all.insert(all.end(), p.begin(), p.end());
        all.insert(all.end(), d.begin(), d.end());
        if (run == 0)
            first = all;
        else
            EXPECT_TRUE(test::bit_identical(first, all));
    }
}

TEST(BroadcastOps, BadArgumentsAreRejected) {
    Context& ctx = test::context();
    Tensor big = ctx.tensor({60}), small = ctx.tensor({59}), proj = ctx.tensor({2 * 6 * 5});
    const ops::RowVectors ok{proj, 30, 0}, tight{proj, 4, 0}, late{proj, 30, 26};
    try {
        ops::modulate(ctx, big, big, ok, tight, 2, 6, 5);
        FAIL() << "expected InvalidArgument";
    } catch (const InvalidArgument& e) {
        EXPECT_NE(std::string(e.what()).find("'scale'"), std::string::npos) << e.what();
    }
    EXPECT_THROW(ops::modulate(ctx, big, big, late, ok, 2, 6, 5), InvalidArgument);
    EXPECT_THROW(ops::modulate(ctx, big, small, ok, ok, 2, 6, 5), InvalidArgument);
    EXPECT_THROW(ops::gated_add(ctx, small, big, ok, big, 2, 6, 5), InvalidArgument);
    EXPECT_THROW(ops::gated_add_backward(ctx, big, ok, big, small, ok, 2, 6, 5), InvalidArgument);
    EXPECT_THROW(ops::add_rows(ctx, big, big, small, 12, 5, 12), InvalidArgument);
    EXPECT_THROW(ops::add_rows_backward(ctx, big, big, 12, 5, 5), InvalidArgument); // 12 % 5
    EXPECT_THROW(ops::add_rows(ctx, big, big, big, 12, 5, 0), InvalidArgument);
}
