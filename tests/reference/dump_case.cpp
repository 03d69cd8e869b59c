// Writes one comparison case for tests/reference/check_model.py: a gcray checkpoint with random
// weights (adaLN and output layers included, so every path carries signal), a synthetic batch, and
// everything gcray computes for it (the intermediates of docs/model.md, the five losses and the
// gradient of the total loss for every checkpoint tensor).
//
//   reference_dump --config configs/tiny.toml --out DIR [--scenes B] [--views N] [--sdf-points Q]
//                  [--eik-points E] [--seed S] [--eik-step H] [--prediction x0|eps]
//                  [--conv-stem CS]
#include "io/checkpoint.hpp"
#include "model/net/batch.hpp"
#include "runtime/ops/elementwise.hpp"

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

using namespace gcray;

namespace {

io::HostTensor host(Context& ctx, const std::string& name, const Tensor& t,
                    std::vector<std::int64_t> shape) {
    return io::HostTensor{name, std::move(shape), ctx.read<float>(t)};
}

int run(int argc, char** argv) {
    std::string config_path, out_dir, prediction;
    int B = 2, N = 2, Q = 24, E = 16;
    std::uint64_t seed = 1;
    float eik_step = 0;
    int conv_stem = -1;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        auto next = [&]() -> std::string {
            if (i + 1 >= argc)
                throw InvalidArgument("reference_dump: " + a + " needs a value");
            return argv[++i];
        };
        if (a == "--config")
            config_path = next();
        else if (a == "--out")
            out_dir = next();
        else if (a == "--scenes")
            B = std::stoi(next());
        else if (a == "--views")
            N = std::stoi(next());
        else if (a == "--sdf-points")
            Q = std::stoi(next());
        else if (a == "--eik-points")
            E = std::stoi(next());
        else if (a == "--seed")
            seed = std::stoull(next());
        else if (a == "--eik-step")
            eik_step = std::stof(next());
        else if (a == "--prediction")
            prediction = next();
        else if (a == "--conv-stem")
            conv_stem = std::stoi(next());
        else if (a == "--help") {
            std::puts("reference_dump --config FILE --out DIR [--scenes B] [--views N] "
                      "[--sdf-points Q] [--eik-points E] [--seed S] [--eik-step H] "
                      "[--prediction x0|eps] [--conv-stem CS]");
            return 0;
        } else
            throw InvalidArgument("reference_dump: unknown argument " + a);
    }
    if (config_path.empty() || out_dir.empty())
        throw InvalidArgument("reference_dump: --config and --out are required");
    net::ModelConfig c = net::load_config_toml(config_path);
    if (eik_step > 0)
        c.loss.eik_step = eik_step;
    if (!prediction.empty())
        c.denoiser.prediction = prediction;
    if (conv_stem >= 0)
        c.encoder.conv_stem = conv_stem;
    std::filesystem::create_directories(out_dir);

    Context ctx;
    net::GCRayNet net(ctx, c, net::Limits{B, Q, E});
    net.initialize(seed);
    { // random weights on top of the initialisation
        const Tensor& p = net.store().params_flat();
        std::vector<float> v = ctx.read<float>(p);
        std::uint64_t s = seed * 0x9E3779B97F4A7C15ull + 7;
        for (float& x : v) {
            s = s * 6364136223846793005ull + 1442695040888963407ull;
            x += static_cast<float>((static_cast<double>(s >> 11) * 0x1.0p-53 - 0.5) * 0.3);
        }
        ctx.write(p, v);
    }
    const net::BatchSize size{B, N, Q, E};
    const net::HostBatch batch = net::synthetic_batch(c, size, seed + 1);
    net::upload_batch(ctx, net.inputs(size), batch);
    ops::fill(ctx, net.store().grads_flat(), 0.f);
    net.forward(ctx, size);
    net.backward(ctx, size);

    io::save_weights(ctx, net, out_dir + "/weights.safetensors");

    const int I = c.image_size, L = net.tokens_per_view(), M = N * L;
    std::vector<io::SafeTensorOut> in{{"images", "F32", {B, N, I, I, 3}, batch.images.data()},
                                      {"rays", "F32", {B, N, L, 7}, batch.rays.data()},
                                      {"fg", "F32", {B, N, L}, batch.fg.data()},
                                      {"t", "I32", {B}, batch.t.data()},
                                      {"noise", "F32", {B, N, L, 7}, batch.noise.data()},
                                      {"sdf_points", "F32", {B, Q, 3}, batch.sdf_points.data()},
                                      {"sdf_values", "F32", {B, Q}, batch.sdf_values.data()},
                                      {"eik_points", "F32", {B, E, 3}, batch.eik_points.data()}};
    io::write_safetensors(out_dir + "/batch.safetensors", in, {});

    std::vector<io::HostTensor> got;
    const int R = c.triplane.resolution, C = c.triplane.channels;
    const int cf = net.sdf().feature_width();
    got.push_back(host(ctx, "F_I", net.image_features(size), {B, M, c.encoder.width}));
    got.push_back(host(ctx, "planes", net.planes(size), {B, 3, R, R, C}));
    got.push_back(host(ctx, "cond_sdf", net.cond_sdf(size), {B, M}));
    got.push_back(host(ctx, "cond_feat", net.cond_feat(size), {B, M, cf}));
    got.push_back(host(ctx, "out", net.output(size), {B, M, 7}));
    got.push_back(host(ctx, "R0_hat", net.r0_hat(size), {B, M, 7}));
    const std::vector<float> losses = ctx.read<float>(net.losses());
    const char* names[] = {"loss.diff", "loss.sdf", "loss.eik", "loss.surf", "loss.total"};
    for (int i = 0; i < net::kLossCount; ++i)
        got.push_back({names[i], {}, {losses[i]}});
    for (io::HostTensor& t :
         io::checkpoint_tensors(ctx, net.store(), net.store().grads_flat(), "grad."))
        got.push_back(std::move(t));
    io::write_safetensors(out_dir + "/gcray.safetensors", io::safetensor_records(got), {});
    std::printf("reference_dump: %s, %d scenes x %d views, losses %.6g %.6g %.6g %.6g total %.6g "
                "-> %s\n",
                c.name.c_str(), B, N, losses[0], losses[1], losses[2], losses[3], losses[4],
                out_dir.c_str());
    return 0;
}

} // namespace

int main(int argc, char** argv) {
    try {
        return run(argc, argv);
    } catch (const std::exception& e) {
        std::fprintf(stderr, "reference_dump: %s\n", e.what());
        return 2;
    }
}
