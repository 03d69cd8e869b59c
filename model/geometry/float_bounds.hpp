// Floats that bound a double from below or above: float copies of boxes and queries that stay
// conservative, so float traversal tests never prune what the exact double test would keep.
#pragma once

#include <cmath>
#include <limits>

namespace gcray::geom {

// The largest float <= x (-inf below the float range; never an undefined out-of-range cast).
inline float round_down(double x) {
    if (x > std::numeric_limits<float>::max())
        return std::numeric_limits<float>::max();
    if (x < -std::numeric_limits<float>::max())
        return -std::numeric_limits<float>::infinity();
    float f = static_cast<float>(x);
    if (static_cast<double>(f) > x)
        f = std::nextafter(f, -std::numeric_limits<float>::infinity());
    return f;
}

// The smallest float >= x.
inline float round_up(double x) {
    return -round_down(-x);
}

} // namespace gcray::geom
