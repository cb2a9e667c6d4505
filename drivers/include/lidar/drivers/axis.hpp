#pragma once
// AxisController: the seam between the motion layer (stage.hpp) and one axis of a motor
// controller (Modbus, Tic USB, simulated). It is deliberately thin: it starts and stops
// motion and reports what the controller says. Soft limits, backlash, deadband retries,
// move-done notification, homing policy and position trust live once, above it, in
// FocusStage.
//
// Threading: every call blocks (for up to the controller's response timeout, times its
// retries) and is made from the stage's own worker thread, never from an event loop.
// An AxisController is used by one thread at a time. None of these functions throws.
//
// Units: positions in micrometres, signed, in the controller's own frame (the driver
// converts steps with its steps-per-micrometre setting).
#include <cstdint>
#include <lidar/drivers/result.hpp>
#include <optional>
#include <string>

namespace lidar::drivers {

// z: the focus axis; x, y: centring axes carrying the fiber (micrometres); tip, tilt: a
// beam-steering mirror's two angles (microradians: the "_um" of an axis's settings and
// positions then reads urad).
enum class Axis : std::uint8_t { z = 0, x = 1, y = 2, tip = 3, tilt = 4 };
std::string_view to_string(Axis a) noexcept;

// One poll of the controller.
struct AxisReadback {
    double position_um = 0.0;      // reported (encoder or step count) position
    bool busy = false;             // a move or homing is in progress
    bool in_position = false;      // the controller's own in-position flag (or !busy)
    bool ready = true;             // powered, enabled, accepting commands
    bool alarm = false;            // an alarm is latched in the controller
    std::uint32_t alarm_code = 0;  // the controller's alarm code when alarm is set
    bool limit_positive = false;   // limit switches, as the controller sees them
    bool limit_negative = false;
    bool homed = false;  // the controller says its origin is established
    // The controller reports that it lost its position since the last poll: power cycle,
    // reset, or a position the driver knows to be meaningless. FocusStage then marks the
    // position untrusted.
    bool position_lost = false;
};

struct AxisCapabilities {
    bool can_home = false;          // controller-side homing to a switch
    bool can_set_position = false;  // preset the current position (re-sync)
    double resolution_um = 0.0;     // one step (or encoder count), for the deadband check
};

class AxisController {
  public:
    virtual ~AxisController() = default;
    AxisController() = default;
    AxisController(const AxisController&) = delete;
    AxisController& operator=(const AxisController&) = delete;

    // "modbus tcp 127.0.0.1:1502 unit 1", "tic 00123456", "sim z": for messages and logs.
    [[nodiscard]] virtual std::string describe() const = 0;
    [[nodiscard]] virtual AxisCapabilities capabilities() const = 0;

    // Opens (or re-opens) the link. Never starts motion and never re-sends an earlier
    // target: after a connect the controller is told to stop, whatever it was doing.
    virtual Status connect() = 0;
    virtual void disconnect() noexcept = 0;
    [[nodiscard]] virtual bool connected() const noexcept = 0;

    virtual Result<AxisReadback> read() = 0;
    // Starts an absolute move and returns once the controller accepted it.
    virtual Status start_move(double target_um) = 0;
    // Decelerating stop; returns once the controller accepted it.
    virtual Status stop() = 0;
    // Starts controller-side homing (errc::not_supported without it).
    virtual Status start_home() = 0;
    // Declares the current position to be position_um (errc::not_supported without it).
    virtual Status set_position(double position_um) = 0;
    // Clears a latched controller alarm, if the controller allows it.
    virtual Status reset_alarm() = 0;
    // Called every poll while the axis is idle, so that controllers with a command
    // watchdog (the Tic's command timeout) stay alive. Default: nothing to do.
    virtual Status keep_alive() { return {}; }
};

}  // namespace lidar::drivers
