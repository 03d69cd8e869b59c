// Host batches: checks, synthetic data and upload (batch.hpp).
#include "model/net/batch.hpp"

#include "model/scenes/random.hpp"
#include "runtime/error.hpp"

#include <cmath>
#include <string>

namespace gcray::net {

namespace {

void expect(std::size_t got, std::size_t want, const char* field) {
    if (got != want)
        throw InvalidArgument(std::string("batch: ") + field + " has " + std::to_string(got) +
                              " values, the batch sizes need " + std::to_string(want));
}

double normal(scenes::SplitMix64& rng) {
    const double u1 = 1.0 - rng.uniform(), u2 = rng.uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
}

} // namespace

void check_batch(const HostBatch& b, const ModelConfig& c) {
    const BatchSize& s = b.size;
    const std::size_t L =
        static_cast<std::size_t>(c.image_size / c.patch) * (c.image_size / c.patch);
    const std::size_t rows = static_cast<std::size_t>(s.B) * s.N * L;
    expect(b.images.size(), static_cast<std::size_t>(s.B) * s.N * c.image_size * c.image_size * 3,
           "images");
    expect(b.rays.size(), rows * 7, "rays");
    expect(b.fg.size(), rows, "fg");
    expect(b.t.size(), static_cast<std::size_t>(s.B), "t");
    expect(b.noise.size(), rows * 7, "noise");
    expect(b.sdf_points.size(), static_cast<std::size_t>(s.B) * s.Q * 3, "sdf_points");
    expect(b.sdf_values.size(), static_cast<std::size_t>(s.B) * s.Q, "sdf_values");
    expect(b.eik_points.size(), static_cast<std::size_t>(s.B) * s.E * 3, "eik_points");
    for (std::int32_t t : b.t)
        if (t < 0 || t >= c.diffusion.steps)
            throw InvalidArgument("batch: timestep " + std::to_string(t) + " outside [0, " +
                                  std::to_string(c.diffusion.steps) + ")");
}

HostBatch synthetic_batch(const ModelConfig& c, const BatchSize& s, std::uint64_t seed) {
    scenes::SplitMix64 rng(seed);
    HostBatch b;
    b.size = s;
    const std::size_t L =
        static_cast<std::size_t>(c.image_size / c.patch) * (c.image_size / c.patch);
    const std::size_t rows = static_cast<std::size_t>(s.B) * s.N * L;
    auto uniform = [&](std::vector<float>& v, std::size_t n, double lo, double hi) {
        v.resize(n);
        for (float& x : v)
            x = static_cast<float>(rng.uniform(lo, hi));
    };
    uniform(b.images, static_cast<std::size_t>(s.B) * s.N * c.image_size * c.image_size * 3, -1, 1);
    b.rays.resize(rows * 7);
    for (std::size_t r = 0; r < rows; ++r) {
        double v[3], p[3];
        double n2 = 0;
        for (double& x : v) {
            x = normal(rng);
            n2 += x * x;
        }
        for (double& x : v)
            x /= std::sqrt(n2);
        for (double& x : p)
            x = rng.uniform(-1, 1);
        const double m[3] = {p[1] * v[2] - p[2] * v[1], p[2] * v[0] - p[0] * v[2],
                             p[0] * v[1] - p[1] * v[0]};
        float* out = b.rays.data() + 7 * r;
        for (int k = 0; k < 3; ++k)
            out[k] = static_cast<float>(v[k]);
        for (int k = 0; k < 3; ++k)
            out[3 + k] = static_cast<float>(m[k]);
        out[6] = static_cast<float>(rng.uniform(0, 1.5));
    }
    b.fg.resize(rows);
    for (float& f : b.fg)
        f = rng.chance(0.6) ? 1.f : 0.f;
    b.t.resize(static_cast<std::size_t>(s.B));
    for (std::int32_t& t : b.t)
        t = static_cast<std::int32_t>(rng.below(static_cast<std::uint64_t>(c.diffusion.steps)));
    b.noise.resize(rows * 7);
    for (float& x : b.noise)
        x = static_cast<float>(normal(rng));
    const double reach = 1.1 * c.triplane.bound; // some points outside the planes' cube
    uniform(b.sdf_points, static_cast<std::size_t>(s.B) * s.Q * 3, -reach, reach);
    uniform(b.sdf_values, static_cast<std::size_t>(s.B) * s.Q, -0.5, 0.5);
    uniform(b.eik_points, static_cast<std::size_t>(s.B) * s.E * 3, -c.triplane.bound,
            c.triplane.bound);
    return b;
}

void stage_batch(StepIO& io, const BatchTensors& dst, const HostBatch& b) {
    io.upload(dst.images, b.images);
    io.upload(dst.rays, b.rays);
    io.upload(dst.fg, b.fg);
    io.upload(dst.t, b.t);
    io.upload(dst.noise, b.noise);
    io.upload(dst.sdf_points, b.sdf_points);
    io.upload(dst.sdf_values, b.sdf_values);
    io.upload(dst.eik_points, b.eik_points);
}

void upload_batch(Context& ctx, const BatchTensors& dst, const HostBatch& b) {
    StepIO io(ctx);
    stage_batch(io, dst, b);
    io.wait();
}

} // namespace gcray::net
