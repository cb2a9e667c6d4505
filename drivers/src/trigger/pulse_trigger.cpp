#include "lidar/drivers/pulse_trigger.hpp"

#include <poll.h>
#include <sys/eventfd.h>
#include <sys/prctl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <ctime>
#include <sstream>
#include <stdexcept>
#include <system_error>
#include <utility>

namespace lidar::drivers {
namespace {

// The last part of a pulse width is busy-waited rather than slept, so that short widths
// are not stretched by the scheduler's wake-up latency. Real time.
constexpr std::chrono::microseconds spin_margin{50};

std::string number(double value) {
    std::ostringstream out;
    out << value;
    return out.str();
}

int make_eventfd() {
    const int fd = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
    if (fd < 0) throw std::system_error(errno, std::generic_category(), "eventfd");
    return fd;
}

void increment_eventfd(int fd) noexcept {
    const std::uint64_t one = 1;
    ssize_t written = 0;
    do {
        written = ::write(fd, &one, sizeof one);
    } while (written < 0 && errno == EINTR);
    // EAGAIN only when the counter is saturated: the fd is readable anyway.
}

void reset_eventfd(int fd) noexcept {
    std::uint64_t count = 0;
    ssize_t got = 0;
    do {
        got = ::read(fd, &count, sizeof count);
    } while (got < 0 && errno == EINTR);
    // EAGAIN: nothing was pending.
}

}  // namespace

void validate_pulse_timing(const std::string& who, double pulse_width_s, double max_rate_hz) {
    if (!std::isfinite(pulse_width_s) || pulse_width_s < 1e-9 || pulse_width_s > 1.0) {
        throw std::invalid_argument(who + ": pulse_width_s = " + number(pulse_width_s) +
                                    " s must be within [1e-09, 1] s");
    }
    if (!std::isfinite(max_rate_hz) || max_rate_hz <= 0.0 || max_rate_hz > 1e5) {
        throw std::invalid_argument(who + ": max_rate_hz = " + number(max_rate_hz) +
                                    " Hz must be within (0, 100000] Hz");
    }
    if (pulse_width_s * max_rate_hz > 0.5) {
        throw std::invalid_argument(
            who + ": pulse_width_s = " + number(pulse_width_s) +
            " s must be at most half the period at max_rate_hz = " + number(max_rate_hz) +
            " Hz, i.e. <= " + number(0.5 / max_rate_hz) + " s");
    }
}

void PulseTriggerConfig::validate() const {
    if (name.empty()) throw std::invalid_argument("pulse trigger: name must not be empty");
    validate_pulse_timing(name, pulse_width_s, max_rate_hz);
    if (!std::isfinite(time_scale) || time_scale < 1e-3 || time_scale > 1e4) {
        throw std::invalid_argument(name + ": time_scale = " + number(time_scale) +
                                    " must be within [0.001, 10000]");
    }
    if (monitor_interval < std::chrono::milliseconds(1)) {
        throw std::invalid_argument(
            name + ": monitor_interval = " + std::to_string(monitor_interval.count()) +
            " ms must be at least 1 ms");
    }
}

PulseTrigger::PulseTrigger(PulseTriggerConfig config, std::unique_ptr<TriggerLines> lines,
                           Post post)
    : config_(std::move(config)), post_(std::move(post)), hardware_(std::move(lines)) {
    config_.validate();
    if (!hardware_) throw std::invalid_argument(config_.name + ": no trigger lines");
    wake_fd_ = make_eventfd();
    try {
        notify_fd_ = make_eventfd();
    } catch (...) {
        ::close(wake_fd_);
        throw;
    }
}

PulseTrigger::~PulseTrigger() {
    close();
    {
        std::lock_guard lock(listener_->mutex);
        listener_->listener = nullptr;
    }
    if (thread_.joinable()) thread_.join();  // only if close() ran on the pulse thread
    ::close(wake_fd_);
    ::close(notify_fd_);
}

Status PulseTrigger::open() {
    std::lock_guard lock(mutex_);
    if (state_ != DeviceState::unconfigured) {
        return make_error(errc::busy, config_.name + ": already open");
    }
    if (thread_.joinable()) {
        // Left by a close() that ran on the pulse thread itself (from a listener).
        if (thread_.get_id() == std::this_thread::get_id()) {
            return make_error(errc::busy, config_.name + ": cannot reopen from the pulse thread");
        }
        thread_.join();
    }
    if (Status claimed = hardware_->claim(); !claimed) return claimed;
    lines_ = hardware_.get();
    if (Status off = lines_->set_output(false); !off) {
        release_locked();
        return off;
    }
    Result<bool> inhibit = lines_->read_inhibit();
    if (!inhibit) {
        release_locked();
        return inhibit.error();
    }

    inhibit_fd_ = lines_->inhibit_event_fd();
    state_ = DeviceState::inactive;
    inhibited_ = inhibit.value();
    firing_ = false;
    single_pending_ = false;
    quit_ = false;
    pulses_ = 0;
    fault_.reset();
    any_pulse_ = false;
    next_monitor_ = Clock::now() + config_.monitor_interval;
    reset_eventfd(wake_fd_);
    try {
        thread_ = std::thread([this] { run(); });
    } catch (const std::system_error& e) {
        release_locked();
        inhibit_fd_ = -1;
        state_ = DeviceState::unconfigured;
        return make_error(e.code(), config_.name + ": cannot start the pulse thread");
    }
    return {};
}

void PulseTrigger::close() noexcept {
    std::thread engine_thread;
    {
        std::lock_guard lock(mutex_);
        quit_ = true;
        firing_ = false;
        single_pending_ = false;
        // At once, whatever the pulse thread is doing; it writes inactive again on its way out.
        if (lines_) (void)lines_->set_output(false);
        engine_thread = std::move(thread_);
    }
    wake();
    if (engine_thread.joinable()) {
        if (engine_thread.get_id() == std::this_thread::get_id()) {
            // Called by a listener run inline on the pulse thread: it leaves its loop once this
            // returns (quit_ is set) and is joined by open() or the destructor.
            std::lock_guard lock(mutex_);
            thread_ = std::move(engine_thread);
        } else {
            engine_thread.join();
        }
    }
    std::lock_guard lock(mutex_);
    release_locked();
    inhibit_fd_ = -1;
    state_ = DeviceState::unconfigured;
    fault_.reset();
}

void PulseTrigger::release_locked() noexcept {
    if (lines_ == nullptr) return;
    (void)lines_->set_output(false);
    lines_->release();
    lines_ = nullptr;
}

std::string PulseTrigger::describe() const {
    return config_.name;
}

void PulseTrigger::open(Done done) {
    complete(std::move(done), open());
}

void PulseTrigger::recover(Done done) {
    complete(std::move(done), recover());
}

DeviceState PulseTrigger::state() const {
    std::lock_guard lock(mutex_);
    return state_;
}

std::optional<Error> PulseTrigger::fault() const {
    std::lock_guard lock(mutex_);
    return fault_;
}

void PulseTrigger::complete(Done done, Status result) {
    if (!done) return;
    post_([done = std::move(done), result = std::move(result)] { done(result); });
}

Status PulseTrigger::check_can_fire(const char* what) const {
    switch (state_) {
        case DeviceState::active:
            return {};
        case DeviceState::inactive:
            return make_error(errc::not_armed, config_.name + ": " + what + ": not armed");
        case DeviceState::error:
            return make_error(errc::faulted, config_.name + ": " + what + ": in the error state: " +
                                                 (fault_ ? fault_->message : std::string("fault")));
        case DeviceState::unconfigured:
        case DeviceState::finalized:
            break;
    }
    return make_error(errc::not_open, config_.name + ": " + what + ": not open");
}

Status PulseTrigger::arm() {
    std::lock_guard lock(mutex_);
    if (state_ == DeviceState::inactive) state_ = DeviceState::active;
    return check_can_fire("arm");
}

void PulseTrigger::disarm() noexcept {
    Events events;
    {
        std::lock_guard lock(mutex_);
        if (state_ == DeviceState::active) state_ = DeviceState::inactive;
        stop_train_locked();
        single_pending_ = false;
        if (lines_) {
            if (Status off = lines_->set_output(false); !off && state_ != DeviceState::error) {
                enter_error(off.error(), events);
            }
        }
    }
    wake();
    deliver(std::move(events));
}

Status PulseTrigger::start(double rate_hz) {
    Events events;
    Status result;
    {
        std::lock_guard lock(mutex_);
        if (Status can = check_can_fire("start"); !can) return can;
        // Written so that NaN fails too.
        if (!(rate_hz >= kMinTriggerRateHz && rate_hz <= config_.max_rate_hz)) {
            return make_error(errc::invalid_argument,
                              config_.name + ": rate_hz = " + number(rate_hz) + " outside [" +
                                  number(kMinTriggerRateHz) + ", " + number(config_.max_rate_hz) +
                                  "] Hz");
        }
        Result<bool> inhibit = read_inhibit_locked(events);
        if (!inhibit) {
            result = inhibit.error();
        } else if (inhibit.value()) {
            result = make_error(errc::inhibited,
                                config_.name + ": inhibit input asserted: pulse train not started");
        } else {
            firing_ = true;
            single_pending_ = false;
            rate_hz_ = rate_hz;
            train_start_ = Clock::now();
            train_index_ = 0;
        }
    }
    wake();
    deliver(std::move(events));
    return result;
}

void PulseTrigger::stop() noexcept {
    {
        std::lock_guard lock(mutex_);
        stop_train_locked();
        single_pending_ = false;
    }
    wake();
}

Status PulseTrigger::fire_once() {
    Events events;
    Status result;
    {
        std::lock_guard lock(mutex_);
        if (Status can = check_can_fire("fire once"); !can) return can;
        // The inhibit first: when asserted it also stops a running train.
        Result<bool> inhibit = read_inhibit_locked(events);
        if (!inhibit) {
            result = inhibit.error();
        } else if (inhibit.value()) {
            result =
                make_error(errc::inhibited, config_.name + ": inhibit input asserted: no pulse");
        } else if (firing_ || single_pending_) {
            result = make_error(errc::busy, config_.name + ": fire once: " +
                                                (firing_ ? "a pulse train is running"
                                                         : "a single pulse is still pending"));
        } else {
            single_pending_ = true;
        }
    }
    wake();
    deliver(std::move(events));
    return result;
}

Status PulseTrigger::recover() {
    Events events;
    {
        std::lock_guard lock(mutex_);
        if (state_ == DeviceState::unconfigured || lines_ == nullptr) {
            return make_error(errc::not_open, config_.name + ": recover: not open");
        }
        if (state_ != DeviceState::error) return {};
        if (Status off = lines_->set_output(false); !off) return off;
        Result<bool> inhibit = lines_->read_inhibit();
        if (!inhibit) return inhibit.error();
        state_ = DeviceState::inactive;
        fault_.reset();
        if (inhibit.value() != inhibited_) {
            inhibited_ = inhibit.value();
            notify_inhibit_change();
            events.push_back({inhibited_ ? TriggerEvent::Kind::inhibit_asserted
                                         : TriggerEvent::Kind::inhibit_cleared,
                              std::nullopt});
        }
        next_monitor_ = Clock::now() + config_.monitor_interval;
    }
    wake();
    deliver(std::move(events));
    return {};
}

TriggerStatus PulseTrigger::status() const {
    std::lock_guard lock(mutex_);
    TriggerStatus out;
    out.state = state_;
    out.armed = state_ == DeviceState::active;
    out.firing = firing_;
    out.inhibited = inhibited_;
    out.rate_hz = rate_hz_;
    out.pulses = pulses_;
    out.fault = fault_;
    return out;
}

void PulseTrigger::set_listener(Listener listener) {
    std::lock_guard lock(listener_->mutex);
    listener_->listener = std::move(listener);
}

void PulseTrigger::change_inputs(const std::function<void()>& change) {
    Events events;
    {
        std::lock_guard lock(mutex_);
        change();
        if (lines_ && (state_ == DeviceState::inactive || state_ == DeviceState::active)) {
            (void)read_inhibit_locked(events);
        }
    }
    wake();
    deliver(std::move(events));
}

void PulseTrigger::wake() noexcept {
    increment_eventfd(wake_fd_);
}

void PulseTrigger::notify_inhibit_change() noexcept {
    increment_eventfd(notify_fd_);
}

void PulseTrigger::deliver(Events events) noexcept {
    for (TriggerEvent& event : events) {
        try {
            post_([slot = listener_, e = std::move(event)] {
                Listener listener;
                {
                    std::lock_guard lock(slot->mutex);
                    listener = slot->listener;
                }
                if (listener) listener(e);
            });
        } catch (...) {
            // Post failed (out of memory): the event is lost, the status still tells the truth.
        }
    }
}

PulseTrigger::Clock::duration PulseTrigger::real(double device_seconds) const noexcept {
    // Saturates instead of overflowing: a double too large for the clock's integer ticks
    // converts to an undefined (in practice very negative) duration, which would make every
    // pulse due at once. A day is beyond any period or width that start() accepts, and
    // adding it to a steady_clock time point cannot overflow.
    constexpr double longest_s = 86400.0;
    const double real_s = device_seconds / config_.time_scale;
    if (!(real_s < longest_s)) return std::chrono::hours(24);
    if (!(real_s > 0.0)) return Clock::duration::zero();
    return std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(real_s));
}

PulseTrigger::Clock::time_point PulseTrigger::next_pulse_due() const noexcept {
    if (firing_) {
        Clock::time_point due = train_start_ + real(static_cast<double>(train_index_) / rate_hz_);
        if (any_pulse_) due = std::max(due, last_pulse_ + real(1.0 / rate_hz_));
        return due;
    }
    // A single pulse: as soon as the shortest period since the last pulse has passed.
    if (any_pulse_) return last_pulse_ + real(1.0 / config_.max_rate_hz);
    return Clock::time_point{};
}

void PulseTrigger::stop_train_locked() noexcept {
    firing_ = false;
}

void PulseTrigger::latch_inhibit_locked(Events& events) {
    if (!inhibited_) {
        inhibited_ = true;
        notify_inhibit_change();
        events.push_back({TriggerEvent::Kind::inhibit_asserted, std::nullopt});
    }
    const bool was_firing = firing_;
    stop_train_locked();
    single_pending_ = false;
    if (was_firing) {
        events.push_back({TriggerEvent::Kind::train_stopped,
                          make_error(errc::inhibited,
                                     config_.name + ": pulse train stopped: inhibit asserted")});
    }
}

bool PulseTrigger::drain_inhibit_locked(Events& events) {
    Result<bool> asserting_edge = lines_->drain_inhibit_events();
    if (!asserting_edge) {
        enter_error(asserting_edge.error(), events);
        return false;
    }
    if (asserting_edge.value()) latch_inhibit_locked(events);
    return true;
}

Result<bool> PulseTrigger::read_inhibit_locked(Events& events) {
    Result<bool> level = lines_->read_inhibit();
    if (!level) {
        enter_error(level.error(), events);
        return level;
    }
    const bool asserted = level.value();
    const bool changed = asserted != inhibited_;
    inhibited_ = asserted;
    if (changed) {
        notify_inhibit_change();
        events.push_back(
            {asserted ? TriggerEvent::Kind::inhibit_asserted : TriggerEvent::Kind::inhibit_cleared,
             std::nullopt});
    }
    if (asserted) {
        const bool was_firing = firing_;
        stop_train_locked();
        single_pending_ = false;
        if (was_firing) {
            events.push_back(
                {TriggerEvent::Kind::train_stopped,
                 make_error(errc::inhibited,
                            config_.name + ": pulse train stopped: inhibit asserted")});
        }
    }
    return level;
}

void PulseTrigger::enter_error(Error error, Events& events) noexcept {
    const bool was_firing = firing_;
    stop_train_locked();
    single_pending_ = false;
    if (lines_) (void)lines_->set_output(false);
    state_ = DeviceState::error;
    fault_ = error;
    events.push_back({TriggerEvent::Kind::fault, error});
    if (was_firing) events.push_back({TriggerEvent::Kind::train_stopped, std::move(error)});
}

void PulseTrigger::monitor_locked(Events& events) {
    if (state_ != DeviceState::inactive && state_ != DeviceState::active) return;
    if (!read_inhibit_locked(events)) return;
    // No pulse is in flight here (pulses are emitted on this thread): re-writing the
    // inactive level is harmless and finds a lost chip while idle.
    if (Status off = lines_->set_output(false); !off) enter_error(off.error(), events);
}

void PulseTrigger::pulse_locked(std::unique_lock<std::mutex>& lock, Events& events) {
    const bool train = firing_;
    // The pre-pulse check: state (checked by the caller, under this same lock) and the
    // inhibit input, read now from the line itself.
    Result<bool> inhibit = read_inhibit_locked(events);
    if (!inhibit || inhibit.value() || state_ != DeviceState::active) return;
    Status on = lines_->set_output(true);
    const Clock::time_point went_active = Clock::now();
    if (!on) {
        enter_error(on.error(), events);
        return;
    }
    ++pulses_;
    if (train) {
        // Next slot: the one after this pulse's, or the first one still ahead if this pulse
        // was late by more than a period (missed slots are skipped, not caught up).
        const double slots_elapsed =
            std::chrono::duration<double>(went_active - train_start_).count() * config_.time_scale *
            rate_hz_;
        const auto now_index =
            slots_elapsed > 0.0 ? static_cast<std::uint64_t>(std::floor(slots_elapsed)) : 0U;
        train_index_ = std::max(train_index_ + 1, now_index + 1);
    } else {
        single_pending_ = false;
    }
    last_pulse_ = went_active;
    any_pulse_ = true;

    // Hold the active level for the pulse width without the lock, so that commands are not
    // held up; any wake-up is checked for a reason to end the pulse early.
    const Clock::time_point pulse_end = went_active + real(config_.pulse_width_s);
    bool woken = false;
    lock.unlock();
    for (;;) {
        unsigned got = wait_timed_out;
        if (pulse_end - Clock::now() > spin_margin) got = wait_until(pulse_end - spin_margin);
        if (got == wait_timed_out) {
            while (Clock::now() < pulse_end) {
                // Busy-wait the last few microseconds.
            }
            break;
        }
        woken = true;
        lock.lock();
        // Safety reasons end a pulse early; stop() does not (the pulse in flight completes
        // its width rather than leaving a runt that the laser may or may not take).
        bool cut = quit_ || state_ != DeviceState::active;
        if (!cut && (got & wait_inhibit_edge) != 0U) {
            cut = !drain_inhibit_locked(events) || inhibited_;
        }
        if (!cut) {
            Result<bool> level = lines_->read_inhibit();
            cut = !level || level.value();
        }
        lock.unlock();
        if (cut) break;
    }
    lock.lock();
    if (lines_) {
        if (Status off = lines_->set_output(false); !off && state_ != DeviceState::error) {
            enter_error(off.error(), events);
        }
    }
    // Report whatever ended the pulse early (inhibit edge, read error) at once.
    if (woken && !quit_ && state_ == DeviceState::active) (void)read_inhibit_locked(events);
}

unsigned PulseTrigger::wait_until(Clock::time_point until) noexcept {
    pollfd fds[2] = {{wake_fd_, POLLIN, 0}, {inhibit_fd_, POLLIN, 0}};
    const nfds_t count = (inhibit_fd_ >= 0 && watch_inhibit_fd_) ? 2U : 1U;
    for (;;) {
        const Clock::time_point now = Clock::now();
        const Clock::duration left = until > now ? until - now : Clock::duration::zero();
        const auto seconds = std::chrono::duration_cast<std::chrono::seconds>(left);
        const auto nanoseconds =
            std::chrono::duration_cast<std::chrono::nanoseconds>(left - seconds);
        timespec timeout{};
        timeout.tv_sec = static_cast<std::time_t>(seconds.count());
        timeout.tv_nsec = static_cast<long>(nanoseconds.count());
        const int ready = ::ppoll(fds, count, &timeout, nullptr);
        if (ready < 0) {
            if (errno == EINTR) continue;
            std::this_thread::sleep_until(until);  // cannot happen with valid fds; no busy loop
            return wait_timed_out;
        }
        if (ready == 0) {
            if (Clock::now() < until) continue;
            return wait_timed_out;
        }
        unsigned got = wait_timed_out;
        if (fds[0].revents != 0) {
            reset_eventfd(wake_fd_);
            got |= wait_woken;
        }
        if (count == 2U && fds[1].revents != 0) got |= wait_inhibit_edge;
        return got;
    }
}

void PulseTrigger::run() noexcept {
    // 1 ns timer slack for this thread: wake-ups come on time instead of up to 50 us late.
    (void)::prctl(PR_SET_TIMERSLACK, 1UL, 0UL, 0UL, 0UL);
    for (;;) {
        try {
            loop();
            return;
        } catch (...) {
            // Only std::bad_alloc (an event or a message could not be built): make the
            // output safe and go to the error state without a message, then carry on.
            std::lock_guard lock(mutex_);
            if (lines_) (void)lines_->set_output(false);
            stop_train_locked();
            single_pending_ = false;
            if (state_ == DeviceState::inactive || state_ == DeviceState::active) {
                state_ = DeviceState::error;
            }
            if (quit_) return;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
}

void PulseTrigger::loop() {
    std::unique_lock lock(mutex_);
    while (!quit_) {
        Events events;
        const bool pulse_wanted = state_ == DeviceState::active && (firing_ || single_pending_);
        const Clock::time_point until =
            pulse_wanted ? std::min(next_pulse_due(), next_monitor_) : next_monitor_;
        // In the error state the inhibit fd is not watched: nothing drains it until recover().
        watch_inhibit_fd_ = state_ != DeviceState::error;
        lock.unlock();
        const unsigned got = wait_until(until);
        lock.lock();
        if (quit_) break;

        if (state_ != DeviceState::error && lines_) {
            if ((got & wait_inhibit_edge) != 0U) {
                if (drain_inhibit_locked(events)) (void)read_inhibit_locked(events);
            } else if ((got & wait_woken) != 0U) {
                // A command or a simulated input change: learn the inhibit level now.
                (void)read_inhibit_locked(events);
            }
        }
        if (Clock::now() >= next_monitor_) {
            monitor_locked(events);
            next_monitor_ = Clock::now() + config_.monitor_interval;
        }
        if (state_ == DeviceState::active && (firing_ || single_pending_) &&
            Clock::now() >= next_pulse_due()) {
            pulse_locked(lock, events);
        }
        if (!events.empty()) {
            lock.unlock();
            deliver(std::move(events));
            lock.lock();
        }
    }
    // Leaving: close() writes the inactive level and releases the lines after the join.
    if (lines_) (void)lines_->set_output(false);
}

}  // namespace lidar::drivers
