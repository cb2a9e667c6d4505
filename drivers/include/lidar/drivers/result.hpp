#pragma once
// Result<T>: a value, or an Error that says what failed. Used on every path that talks to
// hardware (error.hpp says why). Cheap to move; no exceptions on the failure path. The
// template is core::Result (lidar/core/result.hpp), shared with the other libraries.
#include <lidar/core/result.hpp>
#include <lidar/drivers/error.hpp>
#include <string>
#include <utility>

namespace lidar::drivers {

struct Error {
    std::error_code code;
    std::string message;  // names the device and what was wrong: "axis z: target 26000 um ..."

    // "message (category: code text)", for logs and API replies.
    [[nodiscard]] std::string describe() const;
};

inline Error make_error(std::error_code code, std::string message) {
    return Error{code, std::move(message)};
}

template <class T>
using Result = core::Result<T, Error>;

using Status = Result<void>;

}  // namespace lidar::drivers
