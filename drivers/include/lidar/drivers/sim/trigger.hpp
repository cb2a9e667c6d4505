#pragma once
// SimTrigger: a simulated laser trigger, a real LaserTrigger driver selected by
// configuration. It is a PulseTrigger (pulse_trigger.hpp) over simulated lines, the same
// trigger the GPIO driver is over libgpiod lines, so the safety contract tested here is
// the one the GPIO driver runs.
//
// Simulated hardware:
// - an inhibit input that a test (or the simulated instrument) drives with set_inhibit();
// - a trigger output that counts every pulse it emits and, at the instant of each pulse,
//   whether the inhibit input was asserted then (pulses_while_inhibited(): must stay 0);
// - faults injected on command (inject_fault()), each of which sends the driver to its
//   error state with a clear Error; recover() works once clear_fault() was called;
// - time: rates and widths are device time on a SimClock (sim/clock.hpp), the one given
//   to the constructor (shared with the simulated stage and digitizer) or, without one,
//   a clock of its own at settings.time_scale. Device time runs time_scale times faster
//   than real time (1 = real time; 100 = a 100 Hz train emits 10 000 pulses per real
//   second, and a 10 us pulse lasts 100 ns): each pulse is due when the clock reads its
//   device deadline, and the output line measures the intervals on the clock. The
//   trigger never bunches pulses to catch up: when the machine cannot keep up with
//   rate * time_scale, pulses are skipped, so keep that product below ~20 kHz.
//
// Threading: as LaserTrigger; the simulated-hardware functions may be called from any
// thread. Only the constructor throws (std::invalid_argument for bad settings).
#include <chrono>
#include <cstdint>
#include <functional>
#include <lidar/drivers/pulse_trigger.hpp>
#include <lidar/drivers/sim/clock.hpp>
#include <memory>
#include <string>

namespace lidar::drivers {

namespace detail {
struct SimTriggerHardware;
}  // namespace detail

namespace sim {

// Faults of the simulated hardware; combine with |.
enum class SimTriggerFault : unsigned {
    none = 0,
    inhibit_read_error = 1U << 0U,      // reading the inhibit input fails (EIO)
    stuck_inhibit_asserted = 1U << 1U,  // the interlock diagnostic reports the input stuck
                                        // asserted; it reads as a fault, never as clear
    output_write_error = 1U << 2U,      // writing the output fails; the line drops inactive
};

constexpr SimTriggerFault operator|(SimTriggerFault a, SimTriggerFault b) noexcept {
    return static_cast<SimTriggerFault>(static_cast<unsigned>(a) | static_cast<unsigned>(b));
}

struct SimTriggerSettings {
    std::string name = "sim trigger";  // starts every message
    double pulse_width_s = 10e-6;      // device time
    double max_rate_hz = 100.0;        // device time
    // Device time per real time, within [1e-3, 1e4], for a clock of the trigger's own; a
    // clock given to the constructor replaces it (settings() then reports the clock's).
    double time_scale = 1.0;

    // Throws std::invalid_argument naming the field and the allowed range.
    void validate() const;
};

class SimTrigger final : public PulseTrigger {
  public:
    // clock: the simulated instrument's time; null: a clock of its own at
    // settings.time_scale, started now. Throws std::invalid_argument for bad settings.
    SimTrigger(SimTriggerSettings settings, Post post,
               std::shared_ptr<const SimClock> clock = nullptr);
    ~SimTrigger() override;  // close(): output inactive

    // The LaserTrigger functions and inhibit_event_fd() are PulseTrigger's.

    // --- the simulated hardware; any thread, never blocks for longer than one pulse check.
    // Drives the simulated inhibit input. The driver reads it at once, as an edge interrupt
    // would make it: when set_inhibit(true) returns, the train is stopped and no further
    // pulse can leave (the change cannot fall between a pulse's inhibit check and the
    // pulse). Events follow through Post.
    void set_inhibit(bool asserted);
    [[nodiscard]] bool inhibit_input() const noexcept;
    // Adds faults. The inhibit faults are seen at once (the input is read as the fault is
    // injected); output_write_error at the next write of the output: the next pulse, or
    // the driver's refresh of the inactive level, at least every 20 ms of real time.
    void inject_fault(SimTriggerFault faults);
    void clear_fault();
    // Every pulse the output emitted since construction (never reset, also not by open()).
    [[nodiscard]] std::uint64_t pulses_emitted() const noexcept;
    // Pulses that went active while the inhibit input was asserted (or stuck asserted).
    [[nodiscard]] std::uint64_t pulses_while_inhibited() const noexcept;
    // Pulses that came sooner than one period of max_rate_hz after the previous one (device
    // time, 1 % allowed for jitter), and the shortest interval seen (0 before two pulses).
    [[nodiscard]] std::uint64_t pulses_above_max_rate() const noexcept;
    [[nodiscard]] double shortest_pulse_interval_s() const noexcept;
    [[nodiscard]] bool output_active() const noexcept;
    // A thread-safe callable returning pulses_emitted(), for a simulated digitizer. It
    // stays valid (and keeps the last count) after this SimTrigger is destroyed.
    [[nodiscard]] std::function<std::uint64_t()> pulse_counter() const;
    // The simulated clock: device seconds since its epoch (real time * time_scale; the
    // epoch is this trigger's construction when it has a clock of its own).
    [[nodiscard]] double simulated_time_s() const noexcept;
    // The same clock as a callable that stays valid after this SimTrigger is destroyed.
    [[nodiscard]] std::function<double()> simulated_clock() const;
    // The clock itself, to share with the other simulated drivers.
    [[nodiscard]] const std::shared_ptr<const SimClock>& clock() const noexcept { return clock_; }
    [[nodiscard]] const SimTriggerSettings& settings() const noexcept { return settings_; }

  private:
    struct Parts;
    explicit SimTrigger(Parts parts, Post post);

    SimTriggerSettings settings_;
    std::shared_ptr<const SimClock> clock_;
    std::shared_ptr<detail::SimTriggerHardware> hardware_;
};

}  // namespace sim
}  // namespace lidar::drivers
