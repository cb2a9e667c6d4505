#include "lidar/drivers/sim/trigger.hpp"

#include <atomic>
#include <chrono>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <utility>

namespace lidar::drivers {
namespace detail {

// The simulated lines' state, shared by SimTrigger, its lines and the callables it hands
// out. The inputs and faults are written under the trigger's mutex (change_inputs())
// and read by the lines under it too; atomics make the counters readable from anywhere.
struct SimTriggerHardware {
    std::atomic<bool> inhibit{false};
    std::atomic<unsigned> faults{0};
    std::atomic<bool> output{false};
    std::atomic<std::uint64_t> pulses{0};
    std::atomic<std::uint64_t> pulses_while_inhibited{0};
    // Pulses that followed the previous one sooner than one period of max_rate_hz (device
    // time, with 1 % for the clock's jitter): must stay 0.
    std::atomic<std::uint64_t> pulses_above_max_rate{0};
    std::atomic<double> shortest_interval_s{0.0};  // device seconds; 0 before two pulses

    [[nodiscard]] bool has(sim::SimTriggerFault fault) const noexcept {
        return (faults.load() & static_cast<unsigned>(fault)) != 0U;
    }
};

}  // namespace detail

namespace {

class SimTriggerLines final : public TriggerLines {
  public:
    SimTriggerLines(std::string name, std::shared_ptr<detail::SimTriggerHardware> hardware,
                    std::shared_ptr<const sim::SimClock> clock, double max_rate_hz)
        : name_(std::move(name)),
          hw_(std::move(hardware)),
          clock_(std::move(clock)),
          shortest_allowed_s_(0.99 / max_rate_hz) {}

    Status set_output(bool active) override {
        if (hw_->has(sim::SimTriggerFault::output_write_error)) {
            hw_->output = false;  // the simulated output stage resets to its inactive level
            return make_error(std::make_error_code(std::errc::io_error),
                              name_ + ": trigger output: write failed (injected fault)");
        }
        if (active && !hw_->output.load()) {
            // The output line itself records the pulse, and whether inhibit was asserted now.
            ++hw_->pulses;
            if (hw_->inhibit.load() || hw_->has(sim::SimTriggerFault::stuck_inhibit_asserted)) {
                ++hw_->pulses_while_inhibited;
            }
            const sim::SimClock::time_point now = clock_->now();  // device time
            if (any_pulse_) {
                const double interval_s = std::chrono::duration<double>(now - last_pulse_).count();
                const double shortest = hw_->shortest_interval_s.load();
                if (shortest == 0.0 || interval_s < shortest) hw_->shortest_interval_s = interval_s;
                if (interval_s < shortest_allowed_s_) ++hw_->pulses_above_max_rate;
            }
            last_pulse_ = now;
            any_pulse_ = true;
        }
        hw_->output = active;
        return {};
    }

    Result<bool> read_inhibit() override {
        if (hw_->has(sim::SimTriggerFault::inhibit_read_error)) {
            return make_error(std::make_error_code(std::errc::io_error),
                              name_ + ": inhibit input: read failed (injected fault)");
        }
        if (hw_->has(sim::SimTriggerFault::stuck_inhibit_asserted)) {
            return make_error(errc::device_alarm,
                              name_ +
                                  ": inhibit input stuck asserted: interlock diagnostic "
                                  "(injected fault)");
        }
        return hw_->inhibit.load();
    }

  private:
    std::string name_;
    std::shared_ptr<detail::SimTriggerHardware> hw_;
    std::shared_ptr<const sim::SimClock> clock_;
    double shortest_allowed_s_;
    // Called with the trigger's mutex held, one call at a time: no atomics needed here.
    sim::SimClock::time_point last_pulse_{};
    bool any_pulse_ = false;
};

std::string number(double value) {
    std::ostringstream out;
    out << value;
    return out.str();
}

}  // namespace

namespace sim {

void SimTriggerSettings::validate() const {
    if (name.empty()) throw std::invalid_argument("sim trigger: name must not be empty");
    if (!std::isfinite(time_scale) || time_scale < 1e-3 || time_scale > 1e4) {
        throw std::invalid_argument(name + ": time_scale = " + number(time_scale) +
                                    " must be within [0.001, 10000]");
    }
    validate_pulse_timing(name, pulse_width_s, max_rate_hz);
}

// What the private constructor builds the PulseTrigger and the SimTrigger from: the
// settings, validated before anything else, the clock, and the simulated hardware that
// the lines and the SimTrigger share.
struct SimTrigger::Parts {
    SimTriggerSettings settings;
    std::shared_ptr<const SimClock> clock;
    std::shared_ptr<detail::SimTriggerHardware> hardware;

    Parts(SimTriggerSettings s, std::shared_ptr<const SimClock> c)
        : settings(std::move(s)),
          clock(std::move(c)),
          hardware(std::make_shared<detail::SimTriggerHardware>()) {
        if (clock) settings.time_scale = clock->time_scale();
        settings.validate();
        if (!clock) clock = std::make_shared<const SimClock>(settings.time_scale);
    }

    [[nodiscard]] PulseTriggerConfig config() const {
        PulseTriggerConfig config;
        config.name = settings.name;
        config.pulse_width_s = settings.pulse_width_s;
        config.max_rate_hz = settings.max_rate_hz;
        config.time_scale = clock->time_scale();
        return config;
    }

    [[nodiscard]] std::unique_ptr<TriggerLines> lines() const {
        return std::make_unique<SimTriggerLines>(settings.name, hardware, clock,
                                                 settings.max_rate_hz);
    }
};

SimTrigger::SimTrigger(SimTriggerSettings settings, Post post,
                       std::shared_ptr<const SimClock> clock)
    : SimTrigger(Parts(std::move(settings), std::move(clock)), std::move(post)) {}

SimTrigger::SimTrigger(Parts parts, Post post)
    : PulseTrigger(parts.config(), parts.lines(), std::move(post)),
      settings_(std::move(parts.settings)),
      clock_(std::move(parts.clock)),
      hardware_(std::move(parts.hardware)) {}

// Closed here already, not only by ~PulseTrigger(): no pulse thread outlives this part.
SimTrigger::~SimTrigger() {
    close();
}

void SimTrigger::set_inhibit(bool asserted) {
    change_inputs([&] { hardware_->inhibit = asserted; });
}

bool SimTrigger::inhibit_input() const noexcept {
    return hardware_->inhibit.load();
}

void SimTrigger::inject_fault(SimTriggerFault faults) {
    change_inputs([&] { hardware_->faults |= static_cast<unsigned>(faults); });
}

void SimTrigger::clear_fault() {
    change_inputs([&] { hardware_->faults = 0U; });
}

std::uint64_t SimTrigger::pulses_emitted() const noexcept {
    return hardware_->pulses.load();
}

std::uint64_t SimTrigger::pulses_above_max_rate() const noexcept {
    return hardware_->pulses_above_max_rate.load();
}

double SimTrigger::shortest_pulse_interval_s() const noexcept {
    return hardware_->shortest_interval_s.load();
}

std::uint64_t SimTrigger::pulses_while_inhibited() const noexcept {
    return hardware_->pulses_while_inhibited.load();
}

bool SimTrigger::output_active() const noexcept {
    return hardware_->output.load();
}

std::function<std::uint64_t()> SimTrigger::pulse_counter() const {
    return [hw = hardware_] { return hw->pulses.load(); };
}

double SimTrigger::simulated_time_s() const noexcept {
    return clock_->seconds();
}

std::function<double()> SimTrigger::simulated_clock() const {
    return [clock = clock_] { return clock->seconds(); };
}

}  // namespace sim
}  // namespace lidar::drivers
