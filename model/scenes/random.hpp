// A seeded pseudo-random generator whose output is fixed by this file alone (SplitMix64), so that
// a scene seed gives the same object and cameras with any compiler or standard library; the
// std:: distributions are implementation-defined and would not.
#pragma once

#include <Eigen/Core>

#include <cmath>
#include <cstdint>

namespace gcray::scenes {

class SplitMix64 {
  public:
    explicit SplitMix64(std::uint64_t seed) : state_(seed) {}

    std::uint64_t next() {
        std::uint64_t z = (state_ += 0x9E3779B97F4A7C15ull);
        z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
        z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
        return z ^ (z >> 31);
    }
    // Uniform in [0, 1) with 53 random bits: exact in any IEEE double arithmetic.
    double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }
    double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
    // Uniform integer in [0, n); the modulo bias is below 2^-58 for the small n used here.
    std::uint64_t below(std::uint64_t n) { return next() % n; }
    bool chance(double p) { return uniform() < p; }

  private:
    std::uint64_t state_;
};

// A seed for the sub-stream `index` of `seed` (e.g. camera i of a scene), so one item does not
// depend on how many others were drawn before it.
inline std::uint64_t derive_seed(std::uint64_t seed, std::uint64_t index) {
    SplitMix64 mix(seed ^ (0xD1B54A32D192ED03ull * (index + 1)));
    mix.next();
    return mix.next();
}

// Geometric draws built from uniform() with only +, -, *, / and sqrt, so they are as
// reproducible as the generator itself (Gaussian draws would need log and cos).

// Uniform in the unit ball, by rejection.
inline Eigen::Vector3d uniform_in_ball(SplitMix64& rng) {
    for (;;) {
        const Eigen::Vector3d p(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
        if (p.squaredNorm() <= 1.0)
            return p;
    }
}

inline Eigen::Vector3d uniform_direction(SplitMix64& rng) {
    for (;;) {
        const Eigen::Vector3d p = uniform_in_ball(rng);
        const double n2 = p.squaredNorm();
        if (n2 > 1e-4)
            return p / std::sqrt(n2);
    }
}

// A uniformly distributed rotation: a unit quaternion from a point of the 4-ball.
inline Eigen::Matrix3d uniform_rotation(SplitMix64& rng) {
    for (;;) {
        const double w = rng.uniform(-1, 1), x = rng.uniform(-1, 1), y = rng.uniform(-1, 1),
                     z = rng.uniform(-1, 1);
        const double n2 = w * w + x * x + y * y + z * z;
        if (n2 > 1.0 || n2 < 1e-4)
            continue;
        const double s = 2.0 / n2; // 2 / |q|^2 normalises the quaternion inside the formula
        Eigen::Matrix3d r;
        r << 1 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y), s * (x * y + w * z),
            1 - s * (x * x + z * z), s * (y * z - w * x), s * (x * z - w * y), s * (y * z + w * x),
            1 - s * (x * x + y * y);
        return r;
    }
}

} // namespace gcray::scenes
