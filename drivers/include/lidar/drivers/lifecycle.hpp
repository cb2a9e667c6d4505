#pragma once
// The lifecycle every driver follows, so the daemon always knows what a device can be
// asked to do:
//
//   unconfigured --open()--> inactive --activate()--> active
//        ^                      |  ^                    |
//        |                      |  +---deactivate()-----+
//        +------close()---------+
//   any --fault--> error --recover()--> inactive (when the fault has cleared)
//   any --close()--> unconfigured;   destructor: finalized (outputs safe)
//
// inactive: link open, outputs safe (stage not commanded, trigger line inactive).
// active:   commands accepted.
// error:    a fault was seen (link lost, alarm, stuck input); no command is accepted
//           except recover() and close(); outputs are safe.
//
// device.hpp states it as the Device interface that the stage, the laser trigger and the
// digitizer implement.
#include <string_view>

namespace lidar::drivers {

enum class DeviceState { unconfigured, inactive, active, error, finalized };

constexpr std::string_view to_string(DeviceState s) noexcept {
    switch (s) {
        case DeviceState::unconfigured:
            return "unconfigured";
        case DeviceState::inactive:
            return "inactive";
        case DeviceState::active:
            return "active";
        case DeviceState::error:
            return "error";
        case DeviceState::finalized:
            return "finalized";
    }
    return "unknown";
}

}  // namespace lidar::drivers
