// Result<T>: a value, or the JSON-RPC error to reply with. Returned by the typed parameter
// helpers (params.hpp) so that a method handler can pass the error straight back. The
// template is core::Result (lidar/core/result.hpp), the one lidar::drivers uses too.
#pragma once

#include <lidar/core/result.hpp>

#include "lidar/proto/message.hpp"

namespace lidar::proto {

template <class T>
using Result = core::Result<T, RpcError>;

using Status = Result<void>;

}  // namespace lidar::proto
