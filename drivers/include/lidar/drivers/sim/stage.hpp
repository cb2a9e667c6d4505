#pragma once
// Simulated focus stage: a mechanism that behaves like a stepper/servo axis on a lead
// screw (velocity and acceleration limits, backlash between motor and fiber carriage,
// limit and home switches, quantised and noisy position read-back) with an explicit
// fault-injection API, and an AxisController that drives it in process.
//
// The same SimStageMechanism backs lidar-sim-stage, the Modbus slave that exposes a
// controller's register map, so a configuration can be dry-run over a real link.
//
// Frames: the *physical* coordinate p (micrometres along the receiver axis, fixed to the
// instrument) is what the simulated digitizer sees. The controller's *counter* reads 0 at
// power-on wherever the carriage is, and home_offset_um once homed at the home switch:
// with the defaults (home switch at p = 0, offset 0) a homed counter equals p.
//
// Time: the mechanism moves in device time, on the SimClock it is given (sim/clock.hpp;
// shared with the simulated trigger and digitizer so that all three agree), integrated
// lazily at each call. Without one it gets a real-time clock of its own: device time is
// steady_clock time, as lidar-sim-stage runs by default. Speeds and accelerations are per
// device second, so at time_scale 10 a 5000 um move at 5000 um/s takes about 0.1 s of
// real time.
//
// Threading: every member function of SimStageMechanism is thread-safe.
#include <atomic>
#include <chrono>
#include <cstdint>
#include <lidar/drivers/axis.hpp>
#include <lidar/drivers/sim/clock.hpp>
#include <memory>
#include <mutex>
#include <random>
#include <string>

namespace lidar::drivers::sim {

struct SimAxisSettings {
    double velocity_um_s = 5000.0;       // run speed
    double home_velocity_um_s = 2500.0;  // speed while seeking the home switch
    double accel_um_s2 = 50000.0;
    double steps_per_um = 10.0;       // counter resolution (0.1 um steps)
    double backlash_um = 0.0;         // lost motion between motor and carriage
    double travel_min_um = -10000.0;  // limit switches (physical frame)
    double travel_max_um = 10000.0;
    double home_switch_um = 0.0;        // physical position of the home switch
    double home_offset_um = 0.0;        // counter value assigned at the home switch
    double start_position_um = 1234.0;  // physical position at power-on
    double noise_um = 0.0;              // RMS noise of the position read-back
    double in_position_um = 0.2;        // controller's in-position window
    std::uint64_t seed = 1;

    // Throws std::invalid_argument naming the field.
    void validate() const;
};

// Faults of the mechanism itself (communication faults belong to the link:
// SimAxisController here, lidar-sim-stage for Modbus).
enum class MechanismFault : std::uint8_t {
    stall,       // the motor stops; the controller detects it and latches alarm 0x30
    lost_steps,  // on the next move the carriage slips by `magnitude` um, undetected
    alarm,       // a controller alarm (code = magnitude), motion stops
    power_loss,  // the controller restarts: counter 0, not homed, position_lost latched
    broken,      // a controller alarm (code = magnitude) that no reset clears until repair
    repair,      // the broken drive is mended: the next reset clears its alarm
};

struct MechanismState {
    double counter_um = 0.0;  // controller's position (quantised, with noise)
    double target_um = 0.0;   // last commanded target, counter frame
    bool busy = false;        // moving or homing
    bool homing = false;
    bool in_position = false;
    bool alarm = false;
    std::uint32_t alarm_code = 0;
    bool limit_positive = false;
    bool limit_negative = false;
    bool homed = false;
    bool position_lost = false;  // latched since the last state(true)
};

class SimStageMechanism {
  public:
    // clock: the simulated instrument's time; null: a real-time clock of its own.
    explicit SimStageMechanism(const SimAxisSettings& settings,
                               std::shared_ptr<const SimClock> clock = nullptr);

    // Controller commands, counter frame. A command while in alarm is ignored (as on the
    // hardware: reset the alarm first).
    void command_move(double target_um);
    void command_stop();
    void command_home();
    void preset_position(double counter_um);
    void reset_alarm();

    // clear_lost: true acknowledges (clears) the latched position_lost flag.
    MechanismState state(bool clear_lost = true);
    // The carriage's true physical position: what the fiber face sees.
    double physical_position_um();
    // Motor position (physical frame), before backlash.
    double motor_position_um();
    // Moves made since construction (every command_move/command_home that started motion).
    std::uint64_t moves_started();
    // Times the carriage ran onto a limit switch since construction: the motion layer's
    // soft limits should keep this at 0.
    std::uint64_t limit_hits();
    // When the axis last came to rest, in real time whatever the clock's scale
    // (steady_clock, which is CLOCK_MONOTONIC and so comparable between processes on one
    // machine): for latency measurements. The epoch of steady_clock before the first stop.
    // clock().from_real() gives the device time of that instant.
    std::chrono::steady_clock::time_point last_stop_time();

    // The clock the mechanism moves on.
    [[nodiscard]] const std::shared_ptr<const SimClock>& clock() const noexcept { return clock_; }

    void inject(MechanismFault fault, double magnitude = 0.0);
    const SimAxisSettings& settings() const { return s_; }

  private:
    using TimePoint = SimClock::time_point;  // device time
    void advance_locked(TimePoint now);
    void step_locked(double dt_s);

    const SimAxisSettings s_;
    const std::shared_ptr<const SimClock> clock_;
    std::mutex m_;
    TimePoint last_;
    double motor_ = 0.0;           // physical
    double load_ = 0.0;            // physical, after backlash
    double velocity_ = 0.0;        // um/s
    double counter_offset_ = 0.0;  // counter = motor + counter_offset
    double target_counter_ = 0.0;
    bool moving_ = false;
    bool homing_ = false;
    bool home_backoff_ = false;  // homing: moving off the switch before seeking it
    bool stalled_ = false;
    double pending_slip_um_ = 0.0;
    bool alarm_ = false;
    bool broken_ = false;  // MechanismFault::broken: reset_alarm() leaves the alarm set
    std::uint32_t alarm_code_ = 0;
    bool homed_ = false;
    bool position_lost_ = false;
    bool limit_pos_ = false;
    bool limit_neg_ = false;
    std::uint64_t moves_ = 0;
    std::uint64_t limit_hits_ = 0;
    TimePoint stopped_at_{};  // device time; {} before the first stop
    std::mt19937_64 rng_;
};

// Faults of the in-process link.
enum class LinkFault : std::uint8_t {
    none,
    timeout,     // every call fails with errc::timeout after the response time
    disconnect,  // every call fails with errc::disconnected; connect() fails too
};

struct SimAxisControllerSettings {
    std::string name = "sim";
    std::chrono::milliseconds response_time{1};  // per call, like a fast serial link
    std::chrono::milliseconds timeout{50};       // what a timeout costs the caller
    bool can_home = true;
    bool can_set_position = true;
};

class SimAxisController final : public AxisController {
  public:
    SimAxisController(std::shared_ptr<SimStageMechanism> mechanism,
                      SimAxisControllerSettings settings = {});

    std::string describe() const override;
    AxisCapabilities capabilities() const override;
    Status connect() override;
    void disconnect() noexcept override;
    bool connected() const noexcept override;
    Result<AxisReadback> read() override;
    Status start_move(double target_um) override;
    Status stop() override;
    Status start_home() override;
    Status set_position(double position_um) override;
    Status reset_alarm() override;

    // Fault injection, from any thread.
    void set_link_fault(LinkFault fault);
    SimStageMechanism& mechanism() { return *mech_; }

  private:
    Status link(const char* what);
    std::shared_ptr<SimStageMechanism> mech_;
    SimAxisControllerSettings s_;
    std::atomic<LinkFault> fault_{LinkFault::none};
    std::atomic<bool> connected_{false};
};

}  // namespace lidar::drivers::sim
