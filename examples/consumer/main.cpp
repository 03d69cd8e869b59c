// Smallest program on an installed gcray: opens the default device and scales a vector on it.
#include <gcray/runtime/context.hpp>
#include <gcray/runtime/ops/elementwise.hpp>

#include <cstdio>
#include <vector>

int main() {
    try {
        gcray::Context ctx;
        gcray::Tensor t = ctx.tensor({5});
        ctx.write(t, std::vector<float>{1, 2, 3, 4, 5});
        gcray::ops::scale(ctx, t, t, 2.f);
        const std::vector<float> out = ctx.read<float>(t);
        std::printf("%s: %g %g %g %g %g\n", ctx.device().name.c_str(), out[0], out[1], out[2],
                    out[3], out[4]);
        return out[4] == 10.f ? 0 : 1;
    } catch (const gcray::Error& e) {
        std::fprintf(stderr, "consumer: %s\n", e.what());
        return 3;
    }
}
