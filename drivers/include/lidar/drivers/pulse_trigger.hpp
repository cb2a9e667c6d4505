#pragma once
// PulseTrigger: the one LaserTrigger that owns the safety contract of trigger.hpp, over a
// small TriggerLines interface that a driver implements for its hardware. The GPIO driver
// (gpio/trigger.hpp) gives it libgpiod lines, the simulated driver (sim/trigger.hpp)
// simulated ones; neither touches the lifecycle, the pulse timing or the checks, which
// are here once. Every LaserTrigger member of PulseTrigger is final: a driver derived
// from it adds hardware functions (settings, fault injection), never a way around them.
//
// Timing conventions:
// - Rates in Hz, widths in seconds, both in the device's own time. Waits are real time
//   (std::chrono::steady_clock); with a time_scale s != 1 (simulation only: the scale of
//   the simulated clock, sim/clock.hpp) the trigger runs s times faster in real time: a
//   real period is 1 / (rate_hz * s), a real width width_s / s.
// - Pulse k of a train is due at t0 + k / rate (deadlines, no accumulated sleep drift).
//   A pulse never follows the previous one sooner than one period of the running train
//   (nor of max_rate_hz for a single pulse): a late pulse delays the next instead of
//   bunching them, and slots missed by more than one period are skipped, never caught up
//   in a burst. The rate is therefore never exceeded; it may be undershot on a busy
//   machine.
//
// Threading: one pulse thread per open trigger, started by open() and joined by close().
// It waits with ppoll() on its wake-up eventfd and (if the lines have one) the inhibit
// edge-event fd, so an inhibit edge wakes it at once. All public members may be called
// from any thread and never block for longer than one line access (an ioctl) and, for
// close(), joining the pulse thread. None of them throws, except the constructor
// (std::invalid_argument for a bad configuration or no lines, std::system_error when no
// eventfd can be made). Events go out through the Post given at construction, never while
// a lock is held. With run_inline() a listener runs on the pulse thread; it may then call
// any member (close() included) but must not destroy the trigger.
//
// Line access: the lines are only touched with the trigger's mutex held, so the inhibit
// read, the state checks and the write that starts a pulse form one step that no command
// (disarm(), close(), a simulated input change through change_inputs()) can split.
//
// A brief inhibit pulse is never missed, even when the pulse thread is not scheduled
// while it lasts: the kernel queues the edge events and drain_inhibit_events() reports
// an asserting edge, which stops the train whatever the level reads afterwards; a
// simulated input change is read at once by change_inputs(), as an edge interrupt would.
#include <chrono>
#include <cstdint>
#include <functional>
#include <lidar/drivers/executor.hpp>
#include <lidar/drivers/trigger.hpp>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

namespace lidar::drivers {

// What PulseTrigger needs from the hardware: the trigger output and the inhibit input, in
// logical terms (polarity is the implementation's business). Every call is made with the
// trigger's mutex held, from the pulse thread or a caller's thread, one call at a time;
// each is a short, non-blocking line access and never throws.
class TriggerLines {
  public:
    virtual ~TriggerLines() = default;
    TriggerLines() = default;
    TriggerLines(const TriggerLines&) = delete;
    TriggerLines& operator=(const TriggerLines&) = delete;

    // Claims the lines (open()): the output driven inactive from the first instant, so it
    // never glitches active while being claimed; the inhibit input with its edge events
    // where the hardware has them. The error names the device and the line. Lines that
    // need no claiming (simulated ones) keep the default.
    virtual Status claim() { return {}; }
    // Releases what claim() took (close(), or an open() that failed after claim()); the
    // output was written inactive just before. Called only after a successful claim().
    virtual void release() noexcept {}

    // Drives the trigger output to its active (true) or inactive (false) level.
    virtual Status set_output(bool active) = 0;
    // Reads the inhibit input: true when asserted (the laser must not fire).
    virtual Result<bool> read_inhibit() = 0;
    // While claimed: a file descriptor that becomes readable when the inhibit input has an
    // edge, or -1 when the hardware reports none (the trigger then relies on its reads).
    [[nodiscard]] virtual int inhibit_event_fd() const noexcept { return -1; }
    // Consumes the pending edge events once inhibit_event_fd() is readable. Returns true if
    // one of them was an edge to the asserted level (the trigger then treats the inhibit as
    // asserted, even if it has cleared again by now, and reads the level afterwards).
    virtual Result<bool> drain_inhibit_events() { return false; }
};

struct PulseTriggerConfig {
    std::string name;  // "gpio trigger gpiochip0 out 17 / inhibit 18", starts every message
    double pulse_width_s = 10e-6;  // active time of one pulse (device time)
    double max_rate_hz = 100.0;    // highest repetition rate accepted by start() (device time)
    double time_scale = 1.0;       // device time per real time (simulation only), [1e-3, 1e4]
    // Real time between checks of the lines while no pulse is due (inhibit read, inactive
    // level re-written): the backstop for lines without edge events and for faults.
    std::chrono::milliseconds monitor_interval{20};

    // Throws std::invalid_argument naming the field: an empty name, pulse timing outside
    // validate_pulse_timing(), time_scale outside [1e-3, 1e4], monitor_interval < 1 ms.
    void validate() const;
};

// Throws std::invalid_argument naming the field ("<who>: pulse_width_s = ... must ...")
// unless 1 ns <= pulse_width_s <= 1 s, 0 < max_rate_hz <= 100 kHz and the pulse leaves at
// least half of the shortest period inactive (pulse_width_s * max_rate_hz <= 0.5).
void validate_pulse_timing(const std::string& who, double pulse_width_s, double max_rate_hz);

class PulseTrigger : public LaserTrigger {
  public:
    using Listener = std::function<void(const TriggerEvent&)>;
    using Clock = std::chrono::steady_clock;

    // Owns the lines for its whole life; claims them in open(). Throws
    // std::invalid_argument (config.validate(), null lines) and std::system_error (no
    // eventfd). Touches no hardware.
    PulseTrigger(PulseTriggerConfig config, std::unique_ptr<TriggerLines> lines, Post post);
    ~PulseTrigger() override;  // close(): output inactive, lines released

    // unconfigured -> inactive: claims the lines, writes the output inactive once more and
    // reads the inhibit input; on failure the lines are released and the error returned.
    // Already open: errc::busy.
    Status open() final;
    // Any -> unconfigured: train stopped, output inactive, pulse thread joined, lines
    // released. Never throws.
    void close() noexcept final;
    Status arm() final;
    void disarm() noexcept final;
    Status start(double rate_hz) final;
    void stop() noexcept final;
    Status fire_once() final;
    Status recover() final;
    [[nodiscard]] TriggerStatus status() const final;
    void set_listener(Listener listener) final;

    // Device: open() and recover() above, their result delivered through Post; state() and
    // fault() from status().
    void open(Done done) final;
    void recover(Done done) final;
    [[nodiscard]] DeviceState state() const final;
    [[nodiscard]] std::optional<Error> fault() const final;

    // A file descriptor (valid for this object's whole life) that becomes readable when the
    // trigger sees the inhibit input change; read 8 bytes to reset it, then ask status().
    // It is not the kernel's edge-event fd: that one is read by the pulse thread, and two
    // readers would steal each other's edges. Any thread.
    [[nodiscard]] int inhibit_event_fd() const noexcept { return notify_fd_; }

    // Device: the configuration's name, "gpio trigger gpiochip0 out 17 / inhibit 18". Any
    // thread.
    [[nodiscard]] std::string describe() const final;
    [[nodiscard]] const PulseTriggerConfig& config() const noexcept { return config_; }

    // For simulated inputs: runs change() with the trigger's mutex held, then (still under
    // it, while open and not in the error state) reads the inhibit input at once, as an
    // edge interrupt would make the trigger do: an assertion stops the train before this
    // returns. A change made here cannot fall between the pre-pulse inhibit read and the
    // pulse it allows, as it cannot on hardware where that gap is well under a microsecond.
    // change() must be short and must not call back into the trigger. Events go out
    // through Post after the mutex is released.
    void change_inputs(const std::function<void()>& change);

  private:
    using Events = std::vector<TriggerEvent>;
    enum WaitResult : unsigned { wait_timed_out = 0U, wait_woken = 1U, wait_inhibit_edge = 2U };

    void run() noexcept;
    void loop();  // run()'s body; throws only std::bad_alloc
    // Waits until `until` or a wake-up; returns a mask of WaitResult. Called unlocked.
    unsigned wait_until(Clock::time_point until) noexcept;
    void wake() noexcept;
    void notify_inhibit_change() noexcept;
    void deliver(Events events) noexcept;
    void complete(Done done, Status result);

    // The helpers below run with mutex_ held.
    [[nodiscard]] Status check_can_fire(const char* what) const;
    [[nodiscard]] Clock::duration real(double device_seconds) const noexcept;
    [[nodiscard]] Clock::time_point next_pulse_due() const noexcept;
    // Reads the inhibit input into inhibited_, reporting changes; stops the train when it
    // asserts. Returns the level, or enters the error state and returns the error.
    Result<bool> read_inhibit_locked(Events& events);
    void enter_error(Error error, Events& events) noexcept;
    void stop_train_locked() noexcept;
    // An asserting edge was seen: inhibited, train stopped (reported), level not yet read.
    void latch_inhibit_locked(Events& events);
    // Drains the edge events; false if that failed (the trigger is then in its error state).
    bool drain_inhibit_locked(Events& events);
    void monitor_locked(Events& events);
    // Emits one pulse if everything allows it; unlocks during the pulse width.
    void pulse_locked(std::unique_lock<std::mutex>& lock, Events& events);
    // Writes the output inactive and releases the claimed lines.
    void release_locked() noexcept;

    const PulseTriggerConfig config_;
    const Post post_;
    int wake_fd_ = -1;    // eventfd: commands wake the pulse thread
    int notify_fd_ = -1;  // eventfd: inhibit changes, for the caller's event loop

    struct ListenerSlot {
        std::mutex mutex;
        Listener listener;
    };
    // Shared with the handlers given to Post, so that a handler running after the trigger
    // is gone finds an empty listener instead of a dangling one.
    std::shared_ptr<ListenerSlot> listener_ = std::make_shared<ListenerSlot>();

    mutable std::mutex mutex_;
    const std::unique_ptr<TriggerLines> hardware_;  // owned for life
    TriggerLines* lines_ = nullptr;                 // hardware_ while claimed, else null
    DeviceState state_ = DeviceState::unconfigured;
    bool firing_ = false;
    bool single_pending_ = false;
    bool inhibited_ = false;
    bool quit_ = false;
    double rate_hz_ = 0.0;
    std::uint64_t pulses_ = 0;
    std::optional<Error> fault_;
    Clock::time_point train_start_{};  // due time of pulse 0 of the running train
    std::uint64_t train_index_ = 0;    // index of the next pulse of the running train
    Clock::time_point last_pulse_{};   // when the last pulse went active
    bool any_pulse_ = false;           // last_pulse_ is meaningful
    Clock::time_point next_monitor_{};
    int inhibit_fd_ = -1;           // lines_->inhibit_event_fd(), while open
    bool watch_inhibit_fd_ = true;  // pulse thread only: poll inhibit_fd_ too
    std::thread thread_;
};

}  // namespace lidar::drivers
