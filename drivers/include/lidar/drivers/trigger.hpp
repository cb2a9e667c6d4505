#pragma once
// LaserTrigger: the laser's trigger output and its inhibit input.
//
// Safety contract, implemented by every driver and tested on the simulated one:
// - No pulse leaves unless the trigger is armed, the inhibit input is clear and the
//   driver is not in its error state. The pulse thread reads the inhibit input itself
//   immediately before every pulse; an asserted inhibit stops the train at once (within
//   one pulse period) and the train stays stopped until start() is called again.
// - The output rests at its inactive level whenever no pulse is being emitted, and
//   returns there on disarm(), stop(), close() and destruction. On process exit (GPIO)
//   the kernel releases the line, which then floats: the board's pull resistor must hold
//   the laser's input at its inactive level (docs/HARDWARE.md).
//
// Threading: all member functions are non-blocking and may be called from the caller's
// event loop; pulses are timed on the driver's own thread, independent of that loop's
// load. Events are delivered through the Post given at construction.
//
// Device (device.hpp): open(done) and recover(done) are open() and recover() with their
// result delivered through Post; state() and fault() are status()'s.
#include <cstdint>
#include <functional>
#include <lidar/drivers/device.hpp>
#include <lidar/drivers/executor.hpp>
#include <lidar/drivers/lifecycle.hpp>
#include <lidar/drivers/result.hpp>
#include <optional>

namespace lidar::drivers {

// The slowest pulse train a trigger accepts: one pulse per 1000 s. Slower "rates" are not a
// lidar's, and the periods of vanishing ones (1e-300 Hz) overflow any clock.
inline constexpr double kMinTriggerRateHz = 1e-3;

struct TriggerStatus {
    DeviceState state = DeviceState::unconfigured;
    bool armed = false;
    bool firing = false;         // a pulse train is running
    bool inhibited = false;      // the inhibit input, as last read
    double rate_hz = 0.0;        // of the running (or last) train
    std::uint64_t pulses = 0;    // pulses emitted since open()
    std::optional<Error> fault;  // why the driver is in its error state
};

struct TriggerEvent {
    enum class Kind {
        inhibit_asserted,  // the train (if any) was stopped because of it
        inhibit_cleared,   // the train is not restarted by this
        train_stopped,     // stopped for any reason other than stop()/disarm()
        fault,             // entered the error state; see error
    };
    Kind kind;
    std::optional<Error> error;
};

class LaserTrigger : public Device {
  public:
    // The Device forms beside the synchronous ones below.
    using Device::open;
    using Device::recover;

    // unconfigured -> inactive: claims the lines, output driven inactive.
    virtual Status open() = 0;
    // -> unconfigured: train stopped, output inactive, lines released.
    virtual void close() noexcept = 0;
    // inactive -> active. errc::faulted in the error state.
    virtual Status arm() = 0;
    // active -> inactive; stops any train.
    virtual void disarm() noexcept = 0;
    // Starts a pulse train at rate_hz, which must lie within [kMinTriggerRateHz, the
    // driver's max_rate_hz]: anything else (0, negative, NaN, 1e-300, above the maximum) is
    // errc::invalid_argument and nothing fires. errc::not_armed, errc::inhibited, errc::faulted,
    // errc::invalid_argument.
    virtual Status start(double rate_hz) = 0;
    virtual void stop() noexcept = 0;
    // One pulse, with the same checks as start().
    virtual Status fire_once() = 0;
    // error -> inactive once the fault has cleared.
    virtual Status recover() = 0;
    [[nodiscard]] virtual TriggerStatus status() const = 0;
    // Replaces the event listener (may be empty). Called through Post.
    virtual void set_listener(std::function<void(const TriggerEvent&)> listener) = 0;

    [[nodiscard]] DeviceState state() const override { return status().state; }
    [[nodiscard]] std::optional<Error> fault() const override { return status().fault; }
};

}  // namespace lidar::drivers
