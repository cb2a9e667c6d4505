// FocusStage: motion semantics above the axis controllers (see stage.hpp for the rules).
// size-exception: the axis worker and the stage around it share one private class; splitting
// the worker into a file of its own is the next change here.
//
// Each axis has one worker thread. It owns the AxisController (all blocking calls
// happen there), runs one command at a time and polls the controller between commands,
// so that power loss, alarms and lost links are seen while idle too. Public calls only
// queue commands and wake the worker; results go out through Post, never under a lock.
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <lidar/drivers/stage.hpp>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <variant>

namespace lidar::drivers {
namespace {

using Clock = std::chrono::steady_clock;

std::string fmt_um(double v) {
    return fmt::format("{:.3f}", v);
}

}  // namespace

double AxisMotionSettings::lowest_target_um() const {
    return min_um + deadband_um + (approach == ApproachSide::positive ? backlash_um : 0.0);
}

double AxisMotionSettings::highest_target_um() const {
    return max_um - deadband_um - (approach == ApproachSide::negative ? backlash_um : 0.0);
}

void AxisMotionSettings::validate() const {
    const std::string where = fmt::format("stage axis {}: ", to_string(axis));
    auto fail = [&](const std::string& what) { throw std::invalid_argument(where + what); };
    if (!std::isfinite(min_um) || !std::isfinite(max_um) || !(min_um < max_um))
        fail(fmt::format("soft limits min_um = {} and max_um = {} must be finite with min < max",
                         min_um, max_um));
    if (!std::isfinite(backlash_um) || backlash_um < 0.0 || backlash_um >= max_um - min_um)
        fail(fmt::format("backlash_um = {} must be >= 0 and smaller than the travel {}",
                         backlash_um, max_um - min_um));
    if (!std::isfinite(deadband_um) || deadband_um <= 0.0)
        fail(fmt::format("deadband_um = {} must be > 0", deadband_um));
    if (max_retries < 0 || max_retries > 20)
        fail(fmt::format("max_retries = {} must be in [0, 20]", max_retries));
    if (poll_period < std::chrono::milliseconds(1) || poll_period > std::chrono::seconds(10))
        fail(fmt::format("poll_period = {} ms must be in [1, 10000] ms", poll_period.count()));
    if (move_timeout <= poll_period) fail("move_timeout must be longer than poll_period");
    if (home_timeout <= poll_period) fail("home_timeout must be longer than poll_period");
    if (stall_time <= poll_period) fail("stall_time must be longer than poll_period");
    if (reconnect_initial < std::chrono::milliseconds(1) || reconnect_max < reconnect_initial)
        fail("reconnect backoff needs 1 ms <= reconnect_initial <= reconnect_max");
}

class FocusStage::AxisWorker {
  public:
    AxisWorker(AxisSetup setup, Post post)
        : s_(setup.motion), c_(std::move(setup.controller)), post_(std::move(post)) {
        snap_.axis = s_.axis;
        snap_.controller = c_->describe();
        snap_.untrusted_reason = "not yet homed or synced";
        caps_ = c_->capabilities();
        thread_ = std::thread([this] { run(); });
    }

    ~AxisWorker() {
        {
            std::lock_guard lock(m_);
            stopping_ = true;
            ++halt_gen_;
        }
        cv_.notify_all();
        thread_.join();
    }

    AxisWorker(const AxisWorker&) = delete;
    AxisWorker& operator=(const AxisWorker&) = delete;

    const AxisMotionSettings& settings() const { return s_; }

    void open(StatusHandler done) { enqueue(OpenCmd{std::move(done)}); }

    std::uint64_t move(double value_um, bool relative, MoveHandler done) {
        const std::uint64_t id = next_id();
        enqueue_motion(MoveCmd{id, value_um, relative, std::move(done), 0});
        return id;
    }

    std::uint64_t home(MoveHandler done) {
        const std::uint64_t id = next_id();
        enqueue_motion(HomeCmd{id, std::move(done), 0});
        return id;
    }

    // A sync declares where the carriage is now, so it must not wait behind (or run
    // beside) a move or homing that will put the carriage somewhere else: refused at once.
    void sync(std::optional<double> position_um, StatusHandler done) {
        bool busy = false;
        {
            std::lock_guard lock(m_);
            busy = !stopping_ && (motion_queued_ || snap_.moving || snap_.homing);
        }
        if (busy) {
            deliver_status(std::move(done),
                           Status(err(errc::busy,
                                      "cannot sync while a move or homing is in progress; halt "
                                      "it or wait for its move-done")));
            return;
        }
        enqueue(SyncCmd{position_um, std::move(done)});
    }

    void recover(StatusHandler done) { enqueue(RecoverCmd{std::move(done)}); }

    // Halts, then (after whatever is queued) stops the controller and drops the link.
    void close() noexcept {
        halt();
        try {
            enqueue(CloseCmd{});
        } catch (...) {
            // No memory for the command: the halt above still stopped the axis.
        }
    }

    void halt() noexcept {
        std::deque<Command> dropped;
        {
            std::lock_guard lock(m_);
            ++halt_gen_;
            // Queued motion is dropped with the halt: it must never start afterwards.
            for (auto it = queue_.begin(); it != queue_.end();) {
                if (std::holds_alternative<MoveCmd>(*it) || std::holds_alternative<HomeCmd>(*it)) {
                    dropped.push_back(std::move(*it));
                    it = queue_.erase(it);
                } else {
                    ++it;
                }
            }
            if (!dropped.empty()) motion_queued_ = false;
            // A stop goes out even when no command runs: the axis may be moving on its
            // own (a start whose reply was lost, a controller-side program).
            if (!stopping_) queue_.push_front(StopCmd{});
        }
        cv_.notify_all();
        for (auto& cmd : dropped) finish_dropped(cmd, errc::cancelled, "halted before it started");
    }

    AxisSnapshot snapshot() const {
        std::lock_guard lock(m_);
        return snap_;
    }

    void set_listener(SnapshotListener listener) {
        std::lock_guard lock(m_);
        listener_ = std::move(listener);
    }

  private:
    struct OpenCmd {
        StatusHandler done;
    };
    struct MoveCmd {
        std::uint64_t id;
        double value_um;
        bool relative;
        MoveHandler done;
        std::uint64_t gen;
    };
    struct HomeCmd {
        std::uint64_t id;
        MoveHandler done;
        std::uint64_t gen;
    };
    struct SyncCmd {
        std::optional<double> position_um;
        StatusHandler done;
    };
    struct RecoverCmd {
        StatusHandler done;
    };
    struct StopCmd {};
    struct CloseCmd {};
    using Command = std::variant<OpenCmd, MoveCmd, HomeCmd, SyncCmd, RecoverCmd, StopCmd, CloseCmd>;

    static std::uint64_t next_id() {
        static std::atomic<std::uint64_t> counter{0};
        return ++counter;
    }

    std::string axis_name() const { return fmt::format("axis {}", to_string(s_.axis)); }

    Error err(errc code, const std::string& what) const {
        return make_error(code, axis_name() + ": " + what);
    }

    // --- queueing (any thread) ---------------------------------------------------------

    void enqueue(Command cmd) {
        {
            std::lock_guard lock(m_);
            if (!stopping_) {
                queue_.push_back(std::move(cmd));
                cv_.notify_all();
                return;
            }
        }
        finish_dropped(cmd, errc::cancelled, "stage is shutting down");
    }

    // One motion at a time: a second one while one is queued or running is refused (and
    // still gets its MoveDone).
    void enqueue_motion(Command cmd) {
        std::string refusal;
        {
            std::lock_guard lock(m_);
            if (stopping_) {
                refusal = "stage is shutting down";
            } else if (motion_queued_ || snap_.moving || snap_.homing) {
                refusal =
                    "another move or homing is in progress; halt it or wait for its move-done";
            } else {
                std::visit(
                    [&](auto& c) {
                        if constexpr (requires { c.gen; }) c.gen = halt_gen_;
                    },
                    cmd);
                motion_queued_ = true;
                queue_.push_back(std::move(cmd));
                cv_.notify_all();
                return;
            }
        }
        finish_dropped(cmd, stopping_refusal(refusal) ? errc::cancelled : errc::busy, refusal);
    }

    static bool stopping_refusal(const std::string& r) { return r == "stage is shutting down"; }

    void finish_dropped(Command& cmd, errc code, const std::string& why) {
        const Error e = err(code, why);
        std::visit(
            [&](auto& c) {
                using T = std::decay_t<decltype(c)>;
                if constexpr (std::is_same_v<T, MoveCmd>) {
                    MoveDone d;
                    d.id = c.id;
                    d.axis = s_.axis;
                    d.kind = MotionKind::move;
                    d.target_um = c.value_um;
                    d.result = e;
                    deliver(std::move(c.done), std::move(d));
                } else if constexpr (std::is_same_v<T, HomeCmd>) {
                    MoveDone d;
                    d.id = c.id;
                    d.axis = s_.axis;
                    d.kind = MotionKind::home;
                    d.result = e;
                    deliver(std::move(c.done), std::move(d));
                } else if constexpr (std::is_same_v<T, StopCmd> || std::is_same_v<T, CloseCmd>) {
                    // nothing to report
                } else {
                    deliver_status(std::move(c.done), Status(e));
                }
            },
            cmd);
    }

    void deliver(MoveHandler h, MoveDone d) {
        if (!h) return;
        post_([h = std::move(h), d = std::move(d)] { h(d); });
    }

    void deliver_status(StatusHandler h, Status st) {
        if (!h) return;
        post_([h = std::move(h), st = std::move(st)] { h(st); });
    }

    // --- snapshot (worker thread writes, under the lock) --------------------------------

    template <class F>
    void update(F&& change) {
        SnapshotListener listener;
        AxisSnapshot copy;
        {
            std::lock_guard lock(m_);
            const auto before = std::tuple(snap_.state, snap_.trusted, snap_.moving, snap_.homing,
                                           snap_.fault.has_value());
            change(snap_);
            const auto after = std::tuple(snap_.state, snap_.trusted, snap_.moving, snap_.homing,
                                          snap_.fault.has_value());
            if (before == after || !listener_) return;
            listener = listener_;
            copy = snap_;
        }
        post_([listener = std::move(listener), copy = std::move(copy)] { listener(copy); });
    }

    void record(const AxisReadback& rb) {
        update([&](AxisSnapshot& s) {
            s.readback = rb;
            s.position_um = rb.position_um + offset_um_;
        });
    }

    void distrust(const std::string& reason) {
        update([&](AxisSnapshot& s) {
            s.trusted = false;
            s.untrusted_reason = reason;
        });
    }

    void latch_fault(const Error& e, bool link) {
        fault_is_link_ = link;
        update([&](AxisSnapshot& s) {
            s.state = DeviceState::error;
            s.fault = e;
        });
    }

    bool trusted() const {
        std::lock_guard lock(m_);
        return snap_.trusted;
    }

    bool faulted(Error* why) const {
        std::lock_guard lock(m_);
        if (snap_.state != DeviceState::error) return false;
        if (why) *why = snap_.fault.value_or(Error{});
        return true;
    }

    // --- the worker thread -------------------------------------------------------------

    void run() {
        std::unique_lock lock(m_);
        while (!stopping_) {
            cv_.wait_for(lock, s_.poll_period, [this] { return stopping_ || !queue_.empty(); });
            if (stopping_) break;
            if (!queue_.empty()) {
                Command cmd = std::move(queue_.front());
                queue_.pop_front();
                lock.unlock();
                execute(cmd);
                lock.lock();
            } else {
                lock.unlock();
                idle_tick();
                lock.lock();
            }
        }
        std::deque<Command> left = std::move(queue_);
        queue_.clear();
        lock.unlock();
        for (auto& cmd : left) finish_dropped(cmd, errc::cancelled, "stage is shutting down");
        if (c_->connected()) {
            (void)c_->stop();
            c_->disconnect();
        }
    }

    void execute(Command& cmd) {
        idle_reference_.reset();  // positions change on purpose during commands
        std::visit(
            [&](auto& c) {
                using T = std::decay_t<decltype(c)>;
                if constexpr (std::is_same_v<T, OpenCmd>) {
                    deliver_status(std::move(c.done), do_open());
                } else if constexpr (std::is_same_v<T, MoveCmd>) {
                    MoveDone d = do_move(c);
                    clear_motion_flags();
                    deliver(std::move(c.done), std::move(d));
                } else if constexpr (std::is_same_v<T, HomeCmd>) {
                    MoveDone d = do_home(c);
                    clear_motion_flags();
                    deliver(std::move(c.done), std::move(d));
                } else if constexpr (std::is_same_v<T, SyncCmd>) {
                    deliver_status(std::move(c.done), do_sync(c.position_um));
                } else if constexpr (std::is_same_v<T, StopCmd>) {
                    if (opened_ && c_->connected()) stop_and_settle();
                    idle_reference_.reset();
                } else if constexpr (std::is_same_v<T, CloseCmd>) {
                    do_close();
                } else {
                    deliver_status(std::move(c.done), do_recover());
                }
            },
            cmd);
    }

    void clear_motion_flags() {
        {
            std::lock_guard lock(m_);
            motion_queued_ = false;
        }
        update([](AxisSnapshot& s) {
            s.moving = false;
            s.homing = false;
            s.target_um.reset();
        });
    }

    Status connect_now() {
        Status st = c_->connect();
        if (!st) return st;
        // A fresh link: whatever the controller did meanwhile, its position is not ours to
        // trust, and nothing queued before the loss is carried over (there is no queue).
        offset_um_ = 0.0;
        backoff_ = s_.reconnect_initial;
        fault_is_link_ = false;
        update([](AxisSnapshot& s) {
            s.state = DeviceState::active;
            s.fault.reset();
        });
        distrust(was_connected_ ? "reconnected: home or sync" : "connected: home or sync");
        was_connected_ = true;
        if (auto rb = c_->read()) record(rb.value());
        return {};
    }

    Status do_open() {
        opened_ = true;
        if (c_->connected()) return {};
        Status st = connect_now();
        if (!st) {
            latch_fault(st.error(), true);
            next_reconnect_ = Clock::now() + backoff_;
        }
        return st;
    }

    void link_lost(const Error& e) {
        c_->disconnect();
        latch_fault(e, true);
        distrust("link lost: home or sync after reconnect");
        backoff_ = s_.reconnect_initial;
        next_reconnect_ = Clock::now() + backoff_;
    }

    static bool is_link_error(const Error& e) {
        return e.code == errc::disconnected || e.code == errc::not_open;
    }

    void idle_tick() {
        if (!opened_) return;
        if (!c_->connected()) {
            if (Clock::now() < next_reconnect_) return;
            if (!connect_now()) {
                backoff_ = std::min(backoff_ * 2, s_.reconnect_max);
                next_reconnect_ = Clock::now() + backoff_;
            }
            return;
        }
        auto rb = poll();
        if (!rb) return;
        // At rest, the position changes only if the controller lost it (a restart that
        // reset its counter without dropping the link, steps lost to a disturbance).
        if (!rb->busy) {
            const double pos = rb->position_um + offset_um_;
            const double jump = std::max(2.0 * s_.deadband_um, 10.0 * caps_.resolution_um);
            if (idle_reference_ && std::abs(pos - *idle_reference_) > jump && trusted())
                distrust(fmt::format("position changed by {} um while at rest (controller reset?)",
                                     fmt_um(pos - *idle_reference_)));
            idle_reference_ = pos;
        } else {
            idle_reference_.reset();
        }
        (void)c_->keep_alive();
    }

    // One read, recorded, with its position-loss and alarm flags acted on. Every read of
    // the controller goes through here, so that no one-shot flag is ever dropped.
    Result<AxisReadback> poll() {
        auto rb = c_->read();
        if (!rb) {
            if (is_link_error(rb.error())) link_lost(rb.error());
            return rb;
        }
        record(rb.value());
        if (rb->position_lost)
            distrust("controller reports its position lost (power loss or reset)");
        if (rb->alarm && !faulted(nullptr)) {
            latch_fault(
                err(errc::device_alarm, fmt::format("controller alarm code {:#x}", rb->alarm_code)),
                false);
            distrust("controller alarm");
        }
        return rb;
    }

    // Waits one poll period; false when halted (generation changed) or shutting down.
    bool wait_poll(std::uint64_t gen) {
        std::unique_lock lock(m_);
        cv_.wait_for(lock, s_.poll_period, [&] { return stopping_ || halt_gen_ != gen; });
        return !(stopping_ || halt_gen_ != gen);
    }

    bool halted(std::uint64_t gen) const {
        std::lock_guard lock(m_);
        return stopping_ || halt_gen_ != gen;
    }

    // Stops the controller and waits (bounded) until it reports not busy.
    void stop_and_settle() {
        (void)c_->stop();
        const auto until = Clock::now() + std::max(s_.stall_time, std::chrono::milliseconds(500));
        while (Clock::now() < until) {
            auto rb = poll();
            if (!rb) return;
            if (!rb->busy) return;
            std::this_thread::sleep_for(s_.poll_period);
        }
    }

    Status check_ready() const {
        if (!opened_) return err(errc::not_open, "stage not opened");
        Error why;
        if (faulted(&why)) return err(errc::faulted, "in its error state: " + why.message);
        if (!c_->connected()) return err(errc::disconnected, "controller not connected");
        return {};
    }

    // Runs one positioning segment to target_um (user frame) and waits for its end.
    Status segment(double target_um, std::uint64_t gen) {
        const double start_pos = snapshot().position_um.value_or(target_um);
        const double dir = target_um >= start_pos ? 1.0 : -1.0;
        // A halt that came after this command left the queue must still prevent the start.
        if (halted(gen)) return err(errc::cancelled, "halted before the move started");
        if (Status st = c_->start_move(target_um - offset_um_); !st) {
            if (is_link_error(st.error())) {
                link_lost(st.error());
            } else {
                // The controller may have started even though its answer was lost.
                (void)c_->stop();
                distrust("a move start was not confirmed by the controller");
            }
            return st;
        }
        const auto started = Clock::now();
        auto progress_at = started;
        double progress_pos = start_pos;
        const double progress_step = std::max(caps_.resolution_um, 1e-3);
        int polls = 0;
        bool seen_busy = false;
        for (;;) {
            if (!wait_poll(gen)) {
                stop_and_settle();
                return err(errc::cancelled,
                           "halted at " + fmt_um(snapshot().position_um.value_or(0.0)) + " um");
            }
            auto rb = c_->read();
            if (!rb) {
                if (is_link_error(rb.error())) {
                    link_lost(rb.error());
                    return rb.error();
                }
                (void)c_->stop();
                return rb.error();
            }
            ++polls;
            record(rb.value());
            const double pos = rb->position_um + offset_um_;
            if (rb->position_lost) {
                distrust("controller reports its position lost during a move");
                (void)c_->stop();
                return err(errc::position_untrusted,
                           "controller lost its position during the move");
            }
            if (rb->alarm) {
                (void)c_->stop();
                const Error e =
                    err(errc::device_alarm,
                        fmt::format("controller alarm code {:#x} during the move at {} um",
                                    rb->alarm_code, fmt_um(pos)));
                latch_fault(e, false);
                distrust("controller alarm");
                return e;
            }
            if ((dir > 0 && rb->limit_positive) || (dir < 0 && rb->limit_negative)) {
                stop_and_settle();
                distrust("limit switch reached");
                return err(errc::hard_limit,
                           fmt::format("{} limit switch reached at {} um",
                                       dir > 0 ? "positive" : "negative", fmt_um(pos)));
            }
            seen_busy = seen_busy || rb->busy;
            if (!rb->busy &&
                (seen_busy || polls >= 2 || std::abs(pos - target_um) <= s_.deadband_um))
                return {};
            const auto now = Clock::now();
            if (std::abs(pos - progress_pos) > progress_step) {
                progress_pos = pos;
                progress_at = now;
            } else if (now - progress_at > s_.stall_time) {
                stop_and_settle();
                distrust("stall");
                return err(errc::stalled,
                           fmt::format("no progress for {} ms at {} um (target {} um)",
                                       s_.stall_time.count(), fmt_um(pos), fmt_um(target_um)));
            }
            if (now - started > s_.move_timeout) {
                stop_and_settle();
                return err(errc::timeout, fmt::format("move to {} um not finished within {} ms",
                                                      fmt_um(target_um), s_.move_timeout.count()));
            }
        }
    }

    std::string limits_text() const {
        return fmt::format("[{}, {}] um", fmt_um(s_.min_um), fmt_um(s_.max_um));
    }

    MoveDone do_move(MoveCmd& c) {
        MoveDone d;
        d.id = c.id;
        d.axis = s_.axis;
        d.kind = MotionKind::move;
        d.target_um = c.value_um;
        auto fail = [&](Error e) {
            d.result = std::move(e);
            d.position_um = snapshot().position_um;
            return d;
        };
        if (!std::isfinite(c.value_um))
            return fail(err(errc::invalid_argument,
                            fmt::format("{} {} is not a finite number",
                                        c.relative ? "distance" : "target", c.value_um)));
        if (Status st = check_ready(); !st) return fail(st.error());
        if (!trusted())
            return fail(err(
                errc::position_untrusted,
                "position untrusted (" + snapshot().untrusted_reason + "): home or sync first"));
        // A fresh reading: relative moves start from it, null moves are decided on it.
        auto rb = poll();
        if (!rb) return fail(rb.error());
        if (Status st = check_ready(); !st) return fail(st.error());
        if (!rb->ready)
            return fail(err(errc::faulted, "controller not ready (disabled, or not powered)"));
        if (!trusted())
            return fail(err(errc::position_untrusted, "position lost: home or sync first"));
        double pos = rb->position_um + offset_um_;
        const double target = c.relative ? pos + c.value_um : c.value_um;
        d.target_um = target;
        if (target < s_.min_um || target > s_.max_um)
            return fail(err(errc::soft_limit, fmt::format("target {} um outside the soft limits {}",
                                                          fmt_um(target), limits_text())));
        const double side = static_cast<double>(s_.approach);
        const double pre = target - side * s_.backlash_um;
        auto needs_pre = [&](double from) {
            return s_.backlash_um > 0.0 && (target - from) * side < 0.0;
        };
        if (needs_pre(pos) && (pre < s_.min_um || pre > s_.max_um))
            return fail(
                err(errc::soft_limit,
                    fmt::format("target {} um needs its backlash approach from {} um, outside "
                                "the soft limits {}",
                                fmt_um(target), fmt_um(pre), limits_text())));
        if (std::abs(target - pos) <= s_.deadband_um) {
            d.null_move = true;
            d.position_um = pos;
            return d;
        }
        update([&](AxisSnapshot& s) {
            s.moving = true;
            s.target_um = target;
        });
        for (;;) {
            if (needs_pre(pos)) {
                // A retry after an overshoot may need the pre-position even when the first
                // approach did not: it must respect the limits too.
                if (pre < s_.min_um || pre > s_.max_um)
                    return fail(err(errc::soft_limit,
                                    fmt::format("retry towards {} um needs its backlash approach "
                                                "from {} um, outside the soft limits {}",
                                                fmt_um(target), fmt_um(pre), limits_text())));
                if (Status st = segment(pre, c.gen); !st) return fail(st.error());
            }
            if (Status st = segment(target, c.gen); !st) return fail(st.error());
            ++d.approaches;
            auto end = poll();
            if (!end) return fail(end.error());
            if (!trusted())
                return fail(err(errc::position_untrusted, "position lost during the move"));
            pos = end->position_um + offset_um_;
            d.position_um = pos;
            if (std::abs(pos - target) <= s_.deadband_um) return d;
            if (d.approaches > s_.max_retries)
                return fail(err(
                    errc::not_in_position,
                    fmt::format("at {} um after {} approaches, target {} um +- {} um", fmt_um(pos),
                                d.approaches, fmt_um(target), fmt_um(s_.deadband_um))));
            if (halted(c.gen)) return fail(err(errc::cancelled, "halted"));
        }
    }

    MoveDone do_home(HomeCmd& c) {
        MoveDone d;
        d.id = c.id;
        d.axis = s_.axis;
        d.kind = MotionKind::home;
        auto fail = [&](Error e) {
            d.result = std::move(e);
            d.position_um = snapshot().position_um;
            return d;
        };
        if (!caps_.can_home)
            return fail(err(errc::not_supported, c_->describe() + " cannot home; use sync"));
        if (Status st = check_ready(); !st) return fail(st.error());
        bool homed_before = false;
        if (auto rb = poll(); !rb) {
            return fail(rb.error());
        } else if (!rb->ready) {
            return fail(err(errc::faulted, "controller not ready (disabled, or not powered)"));
        } else {
            homed_before = rb->homed;
        }
        distrust("homing");
        update([](AxisSnapshot& s) { s.homing = true; });
        if (halted(c.gen)) return fail(err(errc::cancelled, "halted before homing started"));
        if (Status st = c_->start_home(); !st) {
            if (is_link_error(st.error())) {
                link_lost(st.error());
            } else {
                (void)c_->stop();
            }
            return fail(st.error());
        }
        const auto started = Clock::now();
        int polls = 0;
        bool seen_busy = false;
        for (;;) {
            if (!wait_poll(c.gen)) {
                stop_and_settle();
                return fail(err(errc::cancelled, "homing halted"));
            }
            auto rb = c_->read();
            if (!rb) {
                if (is_link_error(rb.error()))
                    link_lost(rb.error());
                else
                    (void)c_->stop();
                return fail(rb.error());
            }
            ++polls;
            record(rb.value());
            if (rb->alarm) {
                (void)c_->stop();
                const Error e =
                    err(errc::device_alarm,
                        fmt::format("controller alarm code {:#x} during homing", rb->alarm_code));
                latch_fault(e, false);
                return fail(e);
            }
            // Homing counts only once the controller was seen working on it: a command it
            // ignored must not restore trust through a homed flag left from earlier. A
            // homed flag that was clear before the command and is set now is the
            // controller's own word that it homed, even when the whole run fell between
            // two polls (a carriage next to its switch, a fast simulated clock).
            seen_busy = seen_busy || rb->busy || (!homed_before && rb->homed);
            if (!seen_busy && Clock::now() - started > s_.stall_time) {
                (void)c_->stop();
                return fail(err(errc::timeout, fmt::format("homing did not start within {} ms",
                                                           s_.stall_time.count())));
            }
            if (!rb->busy && seen_busy) {
                if (!rb->homed)
                    return fail(err(errc::position_untrusted,
                                    "homing ended without the controller reporting its origin"));
                offset_um_ = 0.0;
                d.position_um = rb->position_um;
                d.approaches = 1;
                update([](AxisSnapshot& s) {
                    s.trusted = true;
                    s.untrusted_reason.clear();
                });
                return d;
            }
            if (Clock::now() - started > s_.home_timeout) {
                stop_and_settle();
                return fail(err(errc::timeout, fmt::format("homing not finished within {} ms",
                                                           s_.home_timeout.count())));
            }
        }
    }

    Status do_sync(std::optional<double> position_um) {
        if (Status st = check_ready(); !st) return st;
        if (position_um && !std::isfinite(*position_um))
            return err(errc::invalid_argument, "sync position is not a finite number");
        auto rb = poll();
        if (!rb) return rb.error();
        if (rb->busy) return err(errc::busy, "cannot sync while the axis moves");
        // A trusted position outside the soft limits would let the next move drive the
        // carriage onto the limit switch: the declared (or confirmed) position must lie
        // inside them, like every target.
        const double declared = position_um.value_or(rb->position_um + offset_um_);
        if (declared < s_.min_um || declared > s_.max_um)
            return err(errc::soft_limit,
                       fmt::format("sync position {} um outside the soft limits {}",
                                   fmt_um(declared), limits_text()));
        if (position_um) {
            if (caps_.can_set_position) {
                if (Status st = c_->set_position(*position_um); !st) {
                    if (is_link_error(st.error())) link_lost(st.error());
                    return st;
                }
                offset_um_ = 0.0;
                // The preset must be read back before the position is trusted.
                rb = poll();
                if (!rb) return rb.error();
            } else {
                offset_um_ = *position_um - rb->position_um;
            }
        }
        record(rb.value());
        update([](AxisSnapshot& s) {
            s.trusted = true;
            s.untrusted_reason.clear();
        });
        return {};
    }

    void do_close() {
        if (c_->connected()) {
            (void)c_->stop();
            c_->disconnect();
        }
        opened_ = false;
        fault_is_link_ = false;
        offset_um_ = 0.0;
        update([](AxisSnapshot& s) {
            s.state = DeviceState::unconfigured;
            s.fault.reset();
        });
        distrust("closed: open, then home or sync");
    }

    Status do_recover() {
        if (!opened_) return err(errc::not_open, "stage not opened");
        if (!c_->connected()) {
            if (Status st = connect_now(); !st) return st;
        }
        if (Status st = c_->reset_alarm(); !st && st.error().code != errc::not_supported) return st;
        auto rb = poll();
        if (!rb) return rb.error();
        if (rb->alarm)
            return err(errc::device_alarm,
                       fmt::format("alarm code {:#x} persists after reset", rb->alarm_code));
        fault_is_link_ = false;
        update([](AxisSnapshot& s) {
            s.state = DeviceState::active;
            s.fault.reset();
        });
        return {};
    }

    const AxisMotionSettings s_;
    std::unique_ptr<AxisController> c_;
    Post post_;
    AxisCapabilities caps_;

    mutable std::mutex m_;
    std::condition_variable cv_;
    std::deque<Command> queue_;   // guarded by m_
    bool motion_queued_ = false;  // guarded by m_
    bool stopping_ = false;       // guarded by m_
    std::uint64_t halt_gen_ = 0;  // guarded by m_; bumped by halt()
    AxisSnapshot snap_;           // guarded by m_
    SnapshotListener listener_;   // guarded by m_

    // Worker thread only.
    bool opened_ = false;
    bool was_connected_ = false;
    bool fault_is_link_ = false;
    double offset_um_ = 0.0;                // user frame = controller frame + offset
    std::optional<double> idle_reference_;  // position at the last poll at rest
    std::chrono::milliseconds backoff_{200};
    Clock::time_point next_reconnect_{};

    std::thread thread_;  // last: started once everything above exists
};

FocusStage::FocusStage(std::vector<AxisSetup> axes, Post post) {
    if (axes.empty() || axes.size() > 3)
        throw std::invalid_argument("stage: needs 1 to 3 axes, got " + std::to_string(axes.size()));
    if (!post) throw std::invalid_argument("stage: a Post function is required");
    std::array<bool, 5> seen{};  // by Axis: z, x, y, tip, tilt
    for (const auto& a : axes) {
        a.motion.validate();
        if (!a.controller)
            throw std::invalid_argument(
                fmt::format("stage axis {}: no controller", to_string(a.motion.axis)));
        auto& s = seen.at(static_cast<std::size_t>(a.motion.axis));
        if (s)
            throw std::invalid_argument(
                fmt::format("stage: axis {} given twice", to_string(a.motion.axis)));
        s = true;
    }
    if (!seen[0]) throw std::invalid_argument("stage: the z (focus) axis is required");
    post_ = post;
    for (auto& a : axes) workers_.push_back(std::make_unique<AxisWorker>(std::move(a), post));
}

FocusStage::~FocusStage() {
    halt_all();
    workers_.clear();
}

namespace {

// "axis z: <message>", unless the message already starts with it.
Error on_axis(Axis axis, const Error& e) {
    const std::string prefix = fmt::format("axis {}: ", to_string(axis));
    if (e.message.rfind(prefix, 0) == 0) return e;
    return make_error(e.code, prefix + e.message);
}

// Completes `done` once `count` axis operations have: with the first error, or ok.
class AxisJoin {
  public:
    AxisJoin(std::size_t count, FocusStage::StatusHandler done)
        : state_(std::make_shared<State>()) {
        state_->left = count;
        state_->done = std::move(done);
    }
    FocusStage::StatusHandler handler(Axis axis) const {
        return [state = state_, axis](Status st) {
            bool last = false;
            {
                std::lock_guard lock(state->m);
                if (!st && !state->first_error) state->first_error = on_axis(axis, st.error());
                last = --state->left == 0;
            }
            if (last && state->done) {
                state->done(state->first_error ? Status(*state->first_error) : Status{});
            }
        };
    }

  private:
    struct State {
        std::mutex m;
        std::size_t left = 0;
        std::optional<Error> first_error;
        FocusStage::StatusHandler done;
    };
    std::shared_ptr<State> state_;
};

}  // namespace

FocusStage::AxisWorker& FocusStage::worker(Axis axis) const {
    for (const auto& w : workers_)
        if (w->settings().axis == axis) return *w;
    throw std::invalid_argument(fmt::format("stage: no axis {}", to_string(axis)));
}

void FocusStage::open(StatusHandler done) {
    const AxisJoin join(workers_.size(), std::move(done));
    for (auto& w : workers_) w->open(join.handler(w->settings().axis));
}

void FocusStage::close() noexcept {
    for (auto& w : workers_) w->close();
}

void FocusStage::recover(StatusHandler done) {
    std::vector<AxisWorker*> faulted;
    bool unconfigured = false;
    for (auto& w : workers_) {
        const DeviceState s = w->snapshot().state;
        if (s == DeviceState::error) faulted.push_back(w.get());
        if (s == DeviceState::unconfigured) unconfigured = true;
    }
    if (faulted.empty()) {
        Status result;
        if (unconfigured) result = make_error(errc::not_open, "stage: recover: not open");
        if (done) post_([done = std::move(done), result = std::move(result)] { done(result); });
        return;
    }
    const AxisJoin join(faulted.size(), std::move(done));
    for (AxisWorker* w : faulted) w->recover(join.handler(w->settings().axis));
}

DeviceState FocusStage::state() const {
    bool unconfigured = false;
    bool all_active = true;
    for (const auto& w : workers_) {
        const DeviceState s = w->snapshot().state;
        if (s == DeviceState::error) return DeviceState::error;
        unconfigured = unconfigured || s == DeviceState::unconfigured;
        all_active = all_active && s == DeviceState::active;
    }
    if (unconfigured) return DeviceState::unconfigured;
    return all_active ? DeviceState::active : DeviceState::inactive;
}

std::optional<Error> FocusStage::fault() const {
    for (const auto& w : workers_) {
        const AxisSnapshot s = w->snapshot();
        if (s.state == DeviceState::error) {
            return on_axis(s.axis,
                           s.fault.value_or(make_error(errc::faulted, "in its error state")));
        }
    }
    return std::nullopt;
}

std::string FocusStage::describe() const {
    std::string out = "focus stage (";
    for (std::size_t i = 0; i < workers_.size(); ++i) {
        if (i > 0) out += ", ";
        out += fmt::format("{}: {}", to_string(workers_[i]->settings().axis),
                           workers_[i]->snapshot().controller);
    }
    return out + ")";
}

namespace {
Error no_such_axis(Axis axis) {
    return make_error(errc::invalid_argument,
                      fmt::format("stage: no axis {} (configured axes only)", to_string(axis)));
}
}  // namespace

std::uint64_t FocusStage::refuse(Axis axis, MotionKind kind, double target_um, MoveHandler done) {
    static std::atomic<std::uint64_t> refused{1ULL << 62};
    MoveDone d;
    d.id = ++refused;
    d.axis = axis;
    d.kind = kind;
    d.target_um = target_um;
    d.result = no_such_axis(axis);
    if (done) post_([done = std::move(done), d] { done(d); });
    return d.id;
}

std::uint64_t FocusStage::move(Axis axis, double target_um, MoveHandler done) {
    if (!has_axis(axis)) return refuse(axis, MotionKind::move, target_um, std::move(done));
    return worker(axis).move(target_um, false, std::move(done));
}
std::uint64_t FocusStage::move_relative(Axis axis, double delta_um, MoveHandler done) {
    if (!has_axis(axis)) return refuse(axis, MotionKind::move, delta_um, std::move(done));
    return worker(axis).move(delta_um, true, std::move(done));
}
std::uint64_t FocusStage::home(Axis axis, MoveHandler done) {
    if (!has_axis(axis)) return refuse(axis, MotionKind::home, 0.0, std::move(done));
    return worker(axis).home(std::move(done));
}
void FocusStage::sync(Axis axis, std::optional<double> position_um, StatusHandler done) {
    if (!has_axis(axis)) {
        if (done) post_([done = std::move(done), e = no_such_axis(axis)] { done(Status(e)); });
        return;
    }
    worker(axis).sync(position_um, std::move(done));
}
void FocusStage::halt(Axis axis) noexcept {
    for (auto& w : workers_)
        if (w->settings().axis == axis) w->halt();
}
void FocusStage::halt_all() noexcept {
    for (auto& w : workers_) w->halt();
}
void FocusStage::recover(Axis axis, StatusHandler done) {
    if (!has_axis(axis)) {
        if (done) post_([done = std::move(done), e = no_such_axis(axis)] { done(Status(e)); });
        return;
    }
    worker(axis).recover(std::move(done));
}

std::vector<Axis> FocusStage::axes() const {
    std::vector<Axis> out;
    for (const auto& w : workers_) out.push_back(w->settings().axis);
    return out;
}
bool FocusStage::has_axis(Axis axis) const noexcept {
    return std::any_of(workers_.begin(), workers_.end(),
                       [&](const auto& w) { return w->settings().axis == axis; });
}
AxisSnapshot FocusStage::snapshot(Axis axis) const {
    return worker(axis).snapshot();
}
const AxisMotionSettings& FocusStage::settings(Axis axis) const {
    return worker(axis).settings();
}
void FocusStage::set_listener(SnapshotListener listener) {
    for (auto& w : workers_) w->set_listener(listener);
}

}  // namespace lidar::drivers
