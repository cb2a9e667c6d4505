// lidar-model as a function: dispatches a command line to its command, prints help, and
// turns every error into one line on `err`.
#pragma once

#include <cstdio>
#include <span>
#include <string_view>

namespace lidar::cli {

/// Exit statuses of lidar-model.
inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;  ///< anything that is not the user's mistake
inline constexpr int kExitUsage = 2;    ///< bad command line or value out of range

/// Runs lidar-model with args = argv[1..]. Results and help go to `out`; errors go to
/// `err` as one line "lidar-model: error: SUBJECT: MESSAGE". Never throws.
[[nodiscard]] int run(std::span<const std::string_view> args, std::FILE* out,
                      std::FILE* err) noexcept;

}  // namespace lidar::cli
