// The method and notification table of the lidar-focusd API: the one list that the daemon
// dispatches from, lidarctl consults and API.md documents (tests/proto checks that API.md's
// headings name exactly these, in this order). An explicit constexpr registry: nothing
// registers itself. No JSON types here, so any target may include it.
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

struct MethodInfo {
    std::string_view name;
    /// Allowed on an unauthenticated TCP session: it changes nothing on the instrument
    /// (session.authenticate and events.subscribe change only the session itself).
    bool read_only;
    /// Starts a long operation: the reply {"operation": id} comes at once.
    bool long_running;
    Completion completion;
    std::string_view summary;  ///< one line, as in API.md
};

inline constexpr auto kMethods = std::to_array<MethodInfo>({
    {"version.get", true, false, Completion::reply, "daemon version and API version"},
    {"session.authenticate", true, false, Completion::reply,
     "give a TCP session the operator role with the operator token"},
    {"status.get", true, false, Completion::reply,
     "instrument state, devices, running operation, last calibration"},
    {"stage.move", false, true, Completion::move_done, "move an axis to an absolute position"},
    {"stage.move_relative", false, true, Completion::move_done, "move an axis by a distance"},
    {"stage.halt", false, false, Completion::reply, "stop one axis, or all axes, at once"},
    {"stage.home", false, true, Completion::move_done,
     "run an axis's homing sequence; its position becomes trusted"},
    {"stage.sync", false, false, Completion::reply,
     "declare an axis's position (or confirm the reported one) trusted"},
    {"laser.arm", false, false, Completion::reply, "arm the laser trigger"},
    {"laser.disarm", false, false, Completion::reply,
     "stop any pulse train and disarm the trigger"},
    {"laser.start", false, false, Completion::reply, "start the pulse train of an armed trigger"},
    {"laser.stop", false, false, Completion::reply, "stop the pulse train; stay armed"},
    {"acquire.profile", false, true, Completion::operation_done,
     "fire and accumulate one range-binned profile at the current position"},
    {"focus.calibrate", false, true, Completion::operation_done,
     "scan the focus, fit the infinity focus s0, move to the chosen target"},
    {"focus.cancel", false, false, Completion::reply, "cancel the running operation"},
    {"focus.set_target", false, true, Completion::operation_done,
     "move to another focus target using the last calibration"},
    {"focus.history", true, false, Completion::reply, "past calibrations, newest first"},
    {"monitor.get", true, false, Completion::reply,
     "state of the misalignment monitor and its recent events"},
    {"model.efficiency", true, false, Completion::reply,
     "capture efficiency eta(z) of the configured receiver at a fiber offset"},
    {"events.subscribe", true, false, Completion::reply,
     "choose the notifications this session receives"},
    {"fault.clear", false, false, Completion::reply,
     "leave the fault state once its cause is gone"},
    {"config.get", true, false, Completion::reply, "the configuration the daemon runs with"},
});

struct NotificationInfo {
    std::string_view name;
    /// Sent to the session that started the operation even without events.subscribe.
    bool always_to_starter;
    std::string_view summary;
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
});

/// The entry of `name`, or nullptr. Any thread; does not throw.
constexpr const MethodInfo* find_method(std::string_view name) noexcept {
    for (const MethodInfo& m : kMethods) {
        if (m.name == name) return &m;
    }
    return nullptr;
}

/// The entry of `name`, or nullptr. Any thread; does not throw.
constexpr const NotificationInfo* find_notification(std::string_view name) noexcept {
    for (const NotificationInfo& n : kNotifications) {
        if (n.name == name) return &n;
    }
    return nullptr;
}

namespace detail {
constexpr bool table_is_consistent() {
    for (std::size_t i = 0; i < kMethods.size(); ++i) {
        if (kMethods[i].long_running != (kMethods[i].completion != Completion::reply)) return false;
        for (std::size_t j = i + 1; j < kMethods.size(); ++j) {
            if (kMethods[i].name == kMethods[j].name) return false;
        }
    }
    return true;
}
}  // namespace detail
static_assert(detail::table_is_consistent(),
              "method names are unique and long_running matches completion");

}  // namespace lidar::proto
