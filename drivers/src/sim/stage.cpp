// Simulated stage mechanism and its in-process controller (see sim/stage.hpp).
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <lidar/drivers/sim/stage.hpp>
#include <stdexcept>
#include <thread>

namespace lidar::drivers::sim {
namespace {
constexpr double kStepS = 2.5e-4;            // integration step, 0.25 ms
constexpr std::uint32_t kStallAlarm = 0x30;  // "overload / excessive deviation"
constexpr double kHomeBackoffUm = 200.0;     // homing leaves the switch by this much first
}  // namespace

void SimAxisSettings::validate() const {
    auto fail = [](const std::string& m) { throw std::invalid_argument("sim stage: " + m); };
    auto positive = [&](double v, const char* name) {
        if (!std::isfinite(v) || v <= 0.0) fail(fmt::format("{} = {} must be > 0", name, v));
    };
    positive(velocity_um_s, "velocity_um_s");
    positive(home_velocity_um_s, "home_velocity_um_s");
    positive(accel_um_s2, "accel_um_s2");
    positive(steps_per_um, "steps_per_um");
    positive(in_position_um, "in_position_um");
    if (!std::isfinite(backlash_um) || backlash_um < 0.0) fail("backlash_um must be >= 0");
    if (!std::isfinite(noise_um) || noise_um < 0.0) fail("noise_um must be >= 0");
    if (!(travel_min_um < travel_max_um)) fail("travel_min_um must be below travel_max_um");
    if (!(home_switch_um >= travel_min_um && home_switch_um < travel_max_um))
        fail("home_switch_um must lie within the travel");
    if (!(start_position_um > travel_min_um && start_position_um < travel_max_um))
        fail("start_position_um must lie strictly within the travel");
}

namespace {
std::shared_ptr<const SimClock> or_real_time(std::shared_ptr<const SimClock> clock) {
    return clock ? std::move(clock) : SimClock::real_time();
}
}  // namespace

SimStageMechanism::SimStageMechanism(const SimAxisSettings& settings,
                                     std::shared_ptr<const SimClock> clock)
    : s_(settings),
      clock_(or_real_time(std::move(clock))),
      last_(clock_->now()),
      rng_(settings.seed) {
    s_.validate();
    motor_ = s_.start_position_um;
    load_ = motor_;
    counter_offset_ = -motor_;  // counter reads 0 at power-on
    target_counter_ = 0.0;
}

void SimStageMechanism::step_locked(double dt) {
    if (!moving_ && !homing_) return;
    // Homing: off the switch first (when on it), then seek it in the negative direction.
    double target_motor =
        homing_ ? (home_backoff_ ? s_.home_switch_um + kHomeBackoffUm : s_.travel_min_um - 1.0)
                : target_counter_ - counter_offset_;
    const double vmax = homing_ ? s_.home_velocity_um_s : s_.velocity_um_s;
    const double remaining = target_motor - motor_;
    const double dir = remaining >= 0.0 ? 1.0 : -1.0;
    // Speed that still allows a stop at the target, capped at the run speed.
    const double v_cmd =
        dir * std::min(vmax, std::sqrt(2.0 * s_.accel_um_s2 * std::abs(remaining)));
    const double dv = std::clamp(v_cmd - velocity_, -s_.accel_um_s2 * dt, s_.accel_um_s2 * dt);
    velocity_ += dv;
    double next = motor_ + velocity_ * dt;
    if (homing_ && home_backoff_ && next >= target_motor) {
        next = target_motor;
        velocity_ = 0.0;
        home_backoff_ = false;
    }
    if (!homing_ && ((dir > 0 && next >= target_motor) || (dir < 0 && next <= target_motor) ||
                     std::abs(remaining) < 1e-6)) {
        next = target_motor;
        velocity_ = 0.0;
        moving_ = false;
    }
    // Home switch: reached while seeking it in the negative direction.
    if (homing_ && !home_backoff_ && motor_ > s_.home_switch_um && next <= s_.home_switch_um) {
        next = s_.home_switch_um;
        velocity_ = 0.0;
        homing_ = false;
        homed_ = true;
        counter_offset_ = s_.home_offset_um - s_.home_switch_um;
        target_counter_ = s_.home_offset_um;
    }
    // Limit switches stop the motor where they are.
    const bool was_on_limit = limit_pos_ || limit_neg_;
    limit_pos_ = next >= s_.travel_max_um;
    limit_neg_ = next <= s_.travel_min_um;
    if ((limit_pos_ || limit_neg_) && !was_on_limit) ++limit_hits_;
    if (limit_pos_ || limit_neg_) {
        next = std::clamp(next, s_.travel_min_um, s_.travel_max_um);
        velocity_ = 0.0;
        moving_ = false;
        homing_ = false;
    }
    motor_ = next;
    // Backlash: the carriage follows only once the lost motion is taken up.
    const double half = 0.5 * s_.backlash_um;
    if (motor_ - load_ > half) load_ = motor_ - half;
    if (load_ - motor_ > half) load_ = motor_ + half;
}

void SimStageMechanism::advance_locked(TimePoint now) {
    double elapsed = std::chrono::duration<double>(now - last_).count();
    double simulated = 0.0;
    const TimePoint from = last_;
    last_ = now;
    while (elapsed > 0.0 && (moving_ || homing_)) {
        const double dt = std::min(kStepS, elapsed);
        step_locked(dt);
        elapsed -= dt;
        simulated += dt;
        if (!moving_ && !homing_)
            stopped_at_ = from + std::chrono::duration_cast<SimClock::duration>(
                                     std::chrono::duration<double>(simulated));
    }
    if (!moving_ && !homing_) {
        limit_pos_ = motor_ >= s_.travel_max_um;
        limit_neg_ = motor_ <= s_.travel_min_um;
    }
}

std::uint64_t SimStageMechanism::limit_hits() {
    std::lock_guard lock(m_);
    advance_locked(clock_->now());
    return limit_hits_;
}

void SimStageMechanism::command_move(double target_um) {
    std::lock_guard lock(m_);
    advance_locked(clock_->now());
    if (alarm_) return;
    target_counter_ = target_um;
    if (stalled_) {  // the motor is blocked: the controller notices the deviation
        alarm_ = true;
        alarm_code_ = kStallAlarm;
        return;
    }
    if (pending_slip_um_ != 0.0) {  // lost steps: carriage and motor slip, counter does not
        motor_ += pending_slip_um_;
        load_ += pending_slip_um_;
        counter_offset_ -= pending_slip_um_;
        pending_slip_um_ = 0.0;
    }
    moving_ = true;
    homing_ = false;
    ++moves_;
}

void SimStageMechanism::command_stop() {
    std::lock_guard lock(m_);
    advance_locked(clock_->now());
    if (!moving_ && !homing_) return;
    // Decelerating stop: the new target is where a stop at full deceleration ends.
    homing_ = false;
    home_backoff_ = false;
    const double stop_dist = velocity_ * std::abs(velocity_) / (2.0 * s_.accel_um_s2);
    target_counter_ = motor_ + stop_dist + counter_offset_;
    moving_ = true;
}

void SimStageMechanism::command_home() {
    std::lock_guard lock(m_);
    advance_locked(clock_->now());
    if (alarm_) return;
    if (stalled_) {
        alarm_ = true;
        alarm_code_ = kStallAlarm;
        return;
    }
    homed_ = false;
    moving_ = false;
    homing_ = true;
    ++moves_;
    home_backoff_ = motor_ <= s_.home_switch_um + kHomeBackoffUm;
}

void SimStageMechanism::preset_position(double counter_um) {
    std::lock_guard lock(m_);
    advance_locked(clock_->now());
    if (moving_ || homing_) return;
    counter_offset_ = counter_um - motor_;
    target_counter_ = counter_um;
}

void SimStageMechanism::reset_alarm() {
    std::lock_guard lock(m_);
    advance_locked(clock_->now());
    if (broken_) return;
    if (stalled_ && alarm_code_ == kStallAlarm) stalled_ = false;  // the obstruction cleared
    alarm_ = false;
    alarm_code_ = 0;
}

MechanismState SimStageMechanism::state(bool clear_lost) {
    std::lock_guard lock(m_);
    advance_locked(clock_->now());
    MechanismState st;
    double counter = motor_ + counter_offset_;
    if (s_.noise_um > 0.0) counter += std::normal_distribution<double>(0.0, s_.noise_um)(rng_);
    st.counter_um = std::round(counter * s_.steps_per_um) / s_.steps_per_um;
    st.target_um = target_counter_;
    st.busy = moving_ || homing_;
    st.homing = homing_;
    st.in_position =
        !st.busy && std::abs(motor_ + counter_offset_ - target_counter_) <= s_.in_position_um;
    st.alarm = alarm_;
    st.alarm_code = alarm_code_;
    st.limit_positive = limit_pos_;
    st.limit_negative = limit_neg_;
    st.homed = homed_;
    st.position_lost = position_lost_;
    if (clear_lost) position_lost_ = false;
    return st;
}

double SimStageMechanism::physical_position_um() {
    std::lock_guard lock(m_);
    advance_locked(clock_->now());
    return load_;
}

double SimStageMechanism::motor_position_um() {
    std::lock_guard lock(m_);
    advance_locked(clock_->now());
    return motor_;
}

std::uint64_t SimStageMechanism::moves_started() {
    std::lock_guard lock(m_);
    return moves_;
}

std::chrono::steady_clock::time_point SimStageMechanism::last_stop_time() {
    std::lock_guard lock(m_);
    advance_locked(clock_->now());
    if (stopped_at_ == TimePoint{}) return {};
    return clock_->to_real(stopped_at_);
}

void SimStageMechanism::inject(MechanismFault fault, double magnitude) {
    std::lock_guard lock(m_);
    advance_locked(clock_->now());
    switch (fault) {
        case MechanismFault::stall:
            stalled_ = true;
            if (moving_ || homing_) {
                moving_ = homing_ = false;
                velocity_ = 0.0;
                alarm_ = true;
                alarm_code_ = kStallAlarm;
            }
            break;
        case MechanismFault::lost_steps:
            pending_slip_um_ = magnitude;
            break;
        case MechanismFault::alarm:
            moving_ = homing_ = false;
            velocity_ = 0.0;
            alarm_ = true;
            alarm_code_ = static_cast<std::uint32_t>(magnitude);
            break;
        case MechanismFault::broken:
            moving_ = homing_ = false;
            velocity_ = 0.0;
            alarm_ = true;
            alarm_code_ = static_cast<std::uint32_t>(magnitude);
            broken_ = true;
            break;
        case MechanismFault::repair:
            broken_ = false;
            break;
        case MechanismFault::power_loss:
            moving_ = homing_ = false;
            velocity_ = 0.0;
            alarm_ = false;
            alarm_code_ = 0;
            homed_ = false;
            position_lost_ = true;
            counter_offset_ = -motor_;
            target_counter_ = 0.0;
            break;
    }
}

// --- in-process controller --------------------------------------------------------------

SimAxisController::SimAxisController(std::shared_ptr<SimStageMechanism> mechanism,
                                     SimAxisControllerSettings settings)
    : mech_(std::move(mechanism)), s_(std::move(settings)) {
    if (!mech_) throw std::invalid_argument("sim axis controller: no mechanism");
}

std::string SimAxisController::describe() const {
    return "sim " + s_.name;
}

AxisCapabilities SimAxisController::capabilities() const {
    return {s_.can_home, s_.can_set_position, 1.0 / mech_->settings().steps_per_um};
}

Status SimAxisController::link(const char* what) {
    switch (fault_.load()) {
        case LinkFault::none:
            if (!connected_) return make_error(errc::not_open, describe() + ": not connected");
            std::this_thread::sleep_for(s_.response_time);
            return {};
        case LinkFault::timeout:
            std::this_thread::sleep_for(s_.timeout);
            return make_error(errc::timeout, fmt::format("{}: no answer to {}", describe(), what));
        case LinkFault::disconnect:
            connected_ = false;
            return make_error(errc::disconnected,
                              fmt::format("{}: link down during {}", describe(), what));
    }
    return {};
}

Status SimAxisController::connect() {
    if (fault_.load() == LinkFault::disconnect)
        return make_error(errc::disconnected, describe() + ": cannot connect (link down)");
    connected_ = true;
    if (Status st = link("connect"); !st) return st;
    mech_->command_stop();  // never resume an earlier target
    return {};
}

void SimAxisController::disconnect() noexcept {
    connected_ = false;
}
bool SimAxisController::connected() const noexcept {
    return connected_;
}

Result<AxisReadback> SimAxisController::read() {
    if (Status st = link("read"); !st) return st.error();
    const MechanismState m = mech_->state();
    AxisReadback rb;
    rb.position_um = m.counter_um;
    rb.busy = m.busy;
    rb.in_position = m.in_position;
    rb.ready = !m.alarm;
    rb.alarm = m.alarm;
    rb.alarm_code = m.alarm_code;
    rb.limit_positive = m.limit_positive;
    rb.limit_negative = m.limit_negative;
    rb.homed = m.homed;
    rb.position_lost = m.position_lost;
    return rb;
}

Status SimAxisController::start_move(double target_um) {
    if (Status st = link("move"); !st) return st;
    mech_->command_move(target_um);
    return {};
}

Status SimAxisController::stop() {
    if (Status st = link("stop"); !st) return st;
    mech_->command_stop();
    return {};
}

Status SimAxisController::start_home() {
    if (!s_.can_home) return make_error(errc::not_supported, describe() + ": no homing");
    if (Status st = link("home"); !st) return st;
    mech_->command_home();
    return {};
}

Status SimAxisController::set_position(double position_um) {
    if (!s_.can_set_position)
        return make_error(errc::not_supported, describe() + ": no position preset");
    if (Status st = link("set position"); !st) return st;
    mech_->preset_position(position_um);
    return {};
}

Status SimAxisController::reset_alarm() {
    if (Status st = link("alarm reset"); !st) return st;
    mech_->reset_alarm();
    return {};
}

void SimAxisController::set_link_fault(LinkFault fault) {
    fault_ = fault;
}

}  // namespace lidar::drivers::sim
