#pragma once
// FocusStage: the motion layer. One to three axes (z = focus always; x, y = centring),
// each driven by an AxisController (axis.hpp). Motion semantics live here, once, for
// every controller:
//
// - Positions are signed micrometres in the user frame. sync() may offset that frame
//   from the controller's when the controller cannot preset its own position.
// - Soft limits reject (never clamp) a target outside [min_um, max_um] before anything
//   moves, with an error naming the axis, the target and the limits. The backlash
//   pre-position must lie inside them too.
// - Backlash has one owner, this layer: the final approach to every target is made
//   from the configured side; a move that arrives from the other side first goes to
//   target - side * backlash_um. Controllers are configured without backlash
//   compensation of their own.
// - In position means |reported - target| <= deadband_um; otherwise the final approach
//   is repeated, at most max_retries times, then errc::not_in_position.
// - Every accepted or rejected request ends with exactly one MoveDone (null moves too),
//   delivered through the Post given at construction, never on a driver thread.
// - Homing where the controller supports it. After connect, reconnect, power loss
//   (the controller reports position_lost), a stall, an alarm or a limit switch the
//   position is untrusted: moves are refused with errc::position_untrusted until home()
//   or sync(). Trust is never restored silently.
// - A lost link fails the running move and is re-established with exponential backoff.
//   Nothing is queued across it: a target requested before the loss is never executed
//   after the reconnect (the driver also stops the controller on connect).
//
// Threading: every public member function is non-blocking and may be called from any
// thread (typically the daemon's event loop). Each axis has its own worker thread that
// makes the blocking controller calls. Throws only from the constructor (bad settings).
//
// Device (device.hpp): the stage is one device over its axes. open() connects every axis,
// recover() recovers every axis in its error state, close() halts every axis and drops
// its link; state() is the worst of the axes' and fault() the first axis fault.
#include <chrono>
#include <cstdint>
#include <functional>
#include <lidar/drivers/axis.hpp>
#include <lidar/drivers/device.hpp>
#include <lidar/drivers/executor.hpp>
#include <lidar/drivers/lifecycle.hpp>
#include <lidar/drivers/result.hpp>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace lidar::drivers {

enum class ApproachSide : std::int8_t { negative = -1, positive = +1 };

struct AxisMotionSettings {
    Axis axis = Axis::z;
    double min_um = -5000.0;  // soft limits, user frame
    double max_um = 5000.0;
    double backlash_um = 0.0;  // >= 0; 0 disables the pre-position
    ApproachSide approach = ApproachSide::positive;
    double deadband_um = 1.0;  // > 0
    int max_retries = 2;       // final-approach repeats when outside the deadband
    std::chrono::milliseconds poll_period{20};
    std::chrono::milliseconds move_timeout{60000};  // per segment
    std::chrono::milliseconds home_timeout{180000};
    // Busy without moving by more than the controller's resolution for this long is a
    // stall (covers controllers that do not detect it themselves).
    std::chrono::milliseconds stall_time{2000};
    std::chrono::milliseconds reconnect_initial{200};  // backoff doubles up to max
    std::chrono::milliseconds reconnect_max{5000};

    // Throws std::invalid_argument naming the axis and field.
    void validate() const;
    // The targets an operation may plan for: the backlash pre-position (on the side the
    // final approach comes from) and the deadband stay inside the soft limits.
    [[nodiscard]] double lowest_target_um() const;
    [[nodiscard]] double highest_target_um() const;
};

struct AxisSetup {
    AxisMotionSettings motion;
    std::unique_ptr<AxisController> controller;
};

enum class MotionKind : std::uint8_t { move, home };

struct MoveDone {
    std::uint64_t id = 0;
    Axis axis = Axis::z;
    MotionKind kind = MotionKind::move;
    double target_um = 0.0;             // absolute, user frame (0 for home)
    std::optional<double> position_um;  // reported position at the end, if known
    Status result;                      // ok, or why the move failed / was refused
    int approaches = 0;                 // final approaches made (0: nothing moved)
    bool null_move = false;             // already within the deadband: no motion
};

struct AxisSnapshot {
    Axis axis = Axis::z;
    DeviceState state = DeviceState::unconfigured;
    std::string controller;             // AxisController::describe()
    std::optional<double> position_um;  // last reported, user frame
    bool trusted = false;
    bool moving = false;
    bool homing = false;
    std::optional<double> target_um;  // of the running move
    AxisReadback readback;            // last poll, controller frame
    std::optional<Error> fault;       // why the axis is in its error state
    std::string untrusted_reason;     // "connected", "power loss", "stall", ...
};

class FocusStage : public Device {
  public:
    using MoveHandler = std::function<void(const MoveDone&)>;
    using StatusHandler = Done;
    using SnapshotListener = std::function<void(const AxisSnapshot&)>;

    // Throws std::invalid_argument on bad settings, duplicate axes, no z axis or a null
    // controller. Touches no hardware.
    FocusStage(std::vector<AxisSetup> axes, Post post);
    // Halts every axis (decelerating stop), ends running moves with errc::cancelled and
    // joins the workers; their MoveDone handlers are posted before it returns.
    ~FocusStage() override;

    // Connects every axis; done(ok) once all are connected, or the first error (the axes
    // keep trying to connect with backoff).
    void open(StatusHandler done) override;
    // Halts every axis (queued and running moves end with errc::cancelled), then on each
    // axis's thread stops the controller and drops the link: the axes become unconfigured
    // and untrusted, and no longer reconnect until open(). Returns at once.
    void close() noexcept override;

    // Absolute move. Returns the id that its MoveDone carries.
    std::uint64_t move(Axis axis, double target_um, MoveHandler done);
    std::uint64_t move_relative(Axis axis, double delta_um, MoveHandler done);
    std::uint64_t home(Axis axis, MoveHandler done);
    // Declares the current position to be position_um (nullopt: the reported position
    // is confirmed as it is), and trusts it again. Refused with errc::soft_limit when that
    // position lies outside the soft limits, and with errc::busy while a move or homing
    // is queued or running (the carriage is about to be somewhere else).
    void sync(Axis axis, std::optional<double> position_um, StatusHandler done);
    // Decelerating stop of the axis (or of all axes); the running move ends cancelled.
    void halt(Axis axis) noexcept;
    void halt_all() noexcept;
    // Clears a latched fault: resets the controller alarm, reconnects if needed. The
    // position stays untrusted.
    void recover(Axis axis, StatusHandler done);
    // Device: recover(axis) for every axis in its error state; done(ok) at once when none
    // is, errc::not_open before open(). Errors name the axis ("axis z: ...").
    void recover(StatusHandler done) override;

    // Device: the worst state of the axes (error, then unconfigured, then inactive, then
    // active), the first axis fault as "axis z: ...", and "focus stage (z: <controller>,
    // x: <controller>)".
    [[nodiscard]] DeviceState state() const override;
    [[nodiscard]] std::optional<Error> fault() const override;
    [[nodiscard]] std::string describe() const override;

    [[nodiscard]] std::vector<Axis> axes() const;
    [[nodiscard]] bool has_axis(Axis axis) const noexcept;
    [[nodiscard]] AxisSnapshot snapshot(Axis axis) const;
    [[nodiscard]] const AxisMotionSettings& settings(Axis axis) const;
    // Called (through Post) whenever an axis's state, trust or motion changes.
    void set_listener(SnapshotListener listener);

    class AxisWorker;  // private implementation, one per axis

  private:
    AxisWorker& worker(Axis axis) const;
    std::uint64_t refuse(Axis axis, MotionKind kind, double target_um, MoveHandler done);
    Post post_;
    std::vector<std::unique_ptr<AxisWorker>> workers_;
};

}  // namespace lidar::drivers
