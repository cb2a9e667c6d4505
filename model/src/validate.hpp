// Range checks that throw ParameterError with the allowed interval in its message. Private
// to lidar::model; shared by the atmosphere and the signal scene.
#pragma once

#include <array>
#include <charconv>
#include <cmath>
#include <string>

#include "lidar/model/parameters.hpp"

namespace lidar::model::detail {

/// Shortest decimal form that reads back to the same double.
inline std::string shortest(double value) {
    std::array<char, 32> buf{};
    const auto res = std::to_chars(buf.data(), buf.data() + buf.size(), value);
    return std::string(buf.data(), res.ptr);
}

/// lo <= value <= hi (open ends when asked), finite; otherwise ParameterError naming it.
inline void require(const std::string& name, double value, double lo, double hi,
                    bool open_lo = false, bool open_hi = false) {
    const bool ok = std::isfinite(value) && (open_lo ? value > lo : value >= lo) &&
                    (open_hi ? value < hi : value <= hi);
    if (ok) return;
    throw ParameterError(name, value,
                         std::string("finite and in ") + (open_lo ? "(" : "[") + shortest(lo) +
                             ", " + shortest(hi) + (open_hi ? ")" : "]"));
}

}  // namespace lidar::model::detail
