// The network memory planner (model/nn/store.hpp): parameter groups are contiguous ranges, shared
// slots take the largest request, constants arrive with allocate(), initialisation is seeded and
// per tensor, and planning mistakes are errors that name the tensor.
#include "model/nn/store.hpp"
#include "runtime/error.hpp"
#include "tests/support/test_context.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace gcray::test {
namespace {

using nn::Group;
using nn::Init;
using nn::Store;

TEST(NnStore, GroupsAreContiguousRangesOfTheFlatArenas) {
    Context& ctx = context();
    Store s(ctx);
    const Store::Slot b = s.parameter("a.bias", {5}, Init::zeros, Group::no_decay);
    const Store::Slot w = s.parameter("a.weight", {5, 3}, Init::xavier_uniform, Group::decay);
    const Store::Slot w2 = s.parameter("b.weight", {7, 5}, Init::xavier_uniform, Group::decay);
    s.allocate();
    const auto [d0, d1] = s.group_range(Group::decay);
    const auto [n0, n1] = s.group_range(Group::no_decay);
    const std::size_t base = s.params_flat().offset();
    auto inside = [&](const Tensor& t, std::size_t lo, std::size_t hi) {
        return t.offset() - base >= lo && t.offset() - base + t.numel() <= hi;
    };
    EXPECT_EQ(d0, 0u);
    EXPECT_EQ(d1, n0);
    EXPECT_EQ(n1, s.params_flat().numel());
    EXPECT_TRUE(inside(s.param(w), d0, d1));
    EXPECT_TRUE(inside(s.param(w2), d0, d1));
    EXPECT_TRUE(inside(s.param(b), n0, n1));
    EXPECT_EQ(s.parameter_count(), 5u + 15u + 35u);
    // Gradients share the layout: the same offsets into the gradient arena.
    EXPECT_EQ(s.grad(w).offset(), s.param(w).offset());
}

TEST(NnStore, InitialisationIsSeededAndPerTensor) {
    Context& ctx = context();
    auto values = [&](bool with_extra, std::uint64_t seed) {
        Store s(ctx);
        if (with_extra)
            s.parameter("extra", {9}, Init::normal_002, Group::no_decay);
        const Store::Slot w = s.parameter("w", {16, 8}, Init::xavier_uniform, Group::decay);
        const Store::Slot o = s.parameter("o", {8}, Init::ones, Group::no_decay);
        s.allocate();
        s.initialize(seed);
        std::vector<float> v = ctx.read<float>(s.param(w));
        for (float x : ctx.read<float>(s.param(o)))
            EXPECT_EQ(x, 1.f);
        return v;
    };
    const std::vector<float> a = values(false, 3), b = values(true, 3), c = values(false, 4);
    EXPECT_TRUE(bit_identical(a, b)); // another tensor does not shift this one's stream
    EXPECT_FALSE(bit_identical(a, c));
    const double bound = std::sqrt(6.0 / (16 + 8));
    double sum2 = 0;
    for (float x : a) {
        EXPECT_LE(std::abs(x), bound);
        sum2 += x * x;
    }
    // Xavier-uniform variance is bound^2 / 3.
    EXPECT_NEAR(sum2 / static_cast<double>(a.size()), bound * bound / 3, 0.35 * bound * bound / 3);
}

TEST(NnStore, SharedSlotsConstantsAndViews) {
    Context& ctx = context();
    Store s(ctx);
    s.parameter("p", {1}, Init::zeros, Group::decay);
    const Store::Slot a = s.shared("grad.x", 10);
    const Store::Slot b = s.shared("grad.x", 30);
    EXPECT_EQ(a.index, b.index);
    const Store::Slot c = s.constant("const.k", {1.f, 2.f, 3.f});
    EXPECT_EQ(s.constant("const.k", {1.f, 2.f, 3.f}).index, c.index);
    EXPECT_THROW(s.constant("const.k", {1.f}), InvalidArgument);
    const Store::Slot act = s.activation("act", 12);
    EXPECT_THROW(s.activation("act", 3), InvalidArgument);
    s.need_workspace(100);
    s.allocate();
    EXPECT_EQ(s.act(b, {30}).numel(), 30u);
    EXPECT_THROW(s.act(b, {31}), InvalidArgument);
    EXPECT_EQ(ctx.read<float>(s.act(c, {3})), (std::vector<float>{1.f, 2.f, 3.f}));
    EXPECT_EQ(s.act(act, {3, 4}).shape(), (Shape{3, 4}));
    EXPECT_NO_THROW(s.workspace(100));
    EXPECT_THROW(s.workspace(101), InvalidArgument);
    EXPECT_THROW(s.activation("late", 1), InvalidArgument); // planning is closed
    for (float g : ctx.read<float>(s.grads_flat()))
        EXPECT_EQ(g, 0.f);
}

TEST(NnStore, PlanningErrorsNameTheTensor) {
    Context& ctx = context();
    Store s(ctx);
    s.parameter("enc.w", {2, 2}, Init::zeros, Group::decay);
    try {
        s.parameter("enc.w", {2}, Init::zeros, Group::decay);
        FAIL() << "duplicate accepted";
    } catch (const InvalidArgument& e) {
        EXPECT_NE(std::string(e.what()).find("enc.w"), std::string::npos) << e.what();
    }
    EXPECT_THROW(s.parameter("conv", {4, 27}, Init::zeros, Group::decay, 0, 0, {4, 3, 3, 2}),
                 InvalidArgument);
    EXPECT_THROW(s.param(Store::Slot{0}), InvalidArgument); // not allocated yet
    EXPECT_EQ(nn::scope_label("encoder.blocks.3"), "blocks.3");
    EXPECT_EQ(nn::scope_label("encoder.blocks.3.attn.qkv"), "qkv");
    EXPECT_EQ(nn::scope_label("denoiser"), "denoiser");
}

} // namespace
} // namespace gcray::test
