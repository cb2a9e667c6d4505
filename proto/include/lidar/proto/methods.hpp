// Constants of the lidar-focusd API and its notification table, the one list of the
// notifications that the daemon sends and API.md documents (tests/proto checks that API.md's
// headings name exactly these, in this order). The methods are not listed here: each is
// declared with its handler in a MethodRegistry (registry.hpp), and tests compare the
// daemon's registry with API.md and lidarctl. No JSON types here, so any target may include it.
#pragma once

#include <array>
#include <cstdint>
#include <string_view>

namespace lidar::proto {

/// Version of the API contract (version.get "api"); bumped on incompatible changes.
inline constexpr int kApiVersion = 1;

/// Where the daemon listens and lidarctl connects unless told otherwise.
inline constexpr std::string_view kDefaultSocketPath = "/run/lidar-focusd/api.sock";
/// Environment variable that overrides kDefaultSocketPath for lidarctl.
inline constexpr std::string_view kSocketEnvironmentVariable = "LIDAR_FOCUSD_SOCKET";

/// How a method's work ends, as seen by the client.
enum class Completion : std::uint8_t {
    reply,           ///< the reply is the whole result
    move_done,       ///< the reply is {"operation": id}; one stage.move_done follows
    operation_done,  ///< the reply is {"operation": id}; progress, then one operation.done
};

struct NotificationInfo {
    std::string_view name;
    /// Sent to the session that started the operation even without events.subscribe.
    bool always_to_starter;
    std::string_view summary;
    /// Large (a whole profile): sent only to sessions that name it in events.subscribe,
    /// never to those that subscribe to all notifications.
    bool only_by_name = false;
};

inline constexpr auto kNotifications = std::to_array<NotificationInfo>({
    {"state.changed", false, "the instrument state changed"},
    {"stage.move_done", true, "a move or homing ended (once per operation)"},
    {"operation.progress", true, "progress of an acquisition, calibration or target move"},
    {"operation.done", true, "an acquisition, calibration or target move ended (once)"},
    {"laser.inhibit", false, "the laser-inhibit input changed"},
    {"monitor.alarm", false, "the misalignment monitor raised or cleared an alarm"},
    {"fault", false, "a fault was latched"},
    {"storage.error", false, "a file write failed; it is kept and retried"},
    {"storage.written", false, "a write that had failed is now on disk"},
    {"profile.acquired", false, "a profile was acquired (by any operation)"},
    {"status.data", false, "the status.get result, at most once a second while it changes", true},
    {"profile.data", false, "the latest profile's data, at most once a second", true},
    {"monitor.cycle", false, "the misalignment monitor ran a dither cycle"},
    {"focus.scan", false, "the last calibration's profiles beside the fitted model", true},
});

/// The entry of `name`, or nullptr. Any thread; does not throw.
constexpr const NotificationInfo* find_notification(std::string_view name) noexcept {
    for (const NotificationInfo& n : kNotifications) {
        if (n.name == name) return &n;
    }
    return nullptr;
}

}  // namespace lidar::proto
