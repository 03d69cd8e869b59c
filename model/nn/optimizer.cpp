// AdamW with clipping over a Store (optimizer.hpp).
#include "model/nn/optimizer.hpp"

#include "runtime/ops/reduce.hpp"
#include "runtime/profiler.hpp"

namespace gcray::nn {

AdamW::AdamW(Store& store) : store_(store) {
    sumsq_ = store.activation("optim.grad_sumsq", 1);
    factor_ = store.activation("optim.clip_factor", 1);
    store.need_workspace(ops::reduce_workspace(store.context().device()));
}

Tensor AdamW::grad_norm_squared() const {
    return store_.act(sumsq_, {1});
}

void AdamW::step(Context& ctx, const AdamWSettings& s, int step) {
    ProfileScope scope(ctx, "optimizer");
    const Tensor sumsq = store_.act(sumsq_, {1}), factor = store_.act(factor_, {1});
    ops::AdamWConfig c;
    c.lr = s.lr;
    c.beta1 = s.beta1;
    c.beta2 = s.beta2;
    c.eps = s.eps;
    c.step = step;
    ops::sum_squares(ctx, sumsq, store_.workspace(ops::reduce_workspace(ctx.device())),
                     store_.grads_flat());
    if (s.max_grad_norm > 0) {
        ops::clip_factor(ctx, factor, sumsq, s.max_grad_norm);
        c.grad_scale = factor;
    }
    for (Group g : {Group::decay, Group::no_decay}) {
        const auto [begin, end] = store_.group_range(g);
        if (end <= begin)
            continue;
        const Shape n{static_cast<std::int64_t>(end - begin)};
        c.weight_decay = g == Group::decay ? s.weight_decay : 0.f;
        ops::adamw_step(ctx, store_.params_flat().slice(begin, n),
                        store_.grads_flat().slice(begin, n), store_.adam_m_flat().slice(begin, n),
                        store_.adam_v_flat().slice(begin, n), c);
    }
}

} // namespace gcray::nn
