// A seeded pseudo-random generator whose output is fixed by this file alone (SplitMix64), so that
// a scene seed gives the same object and cameras with any compiler or standard library; the
// std:: distributions are implementation-defined and would not.
#pragma once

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

} // namespace gcray::scenes
