#include "lidar/drivers/gpio/trigger.hpp"

#include <poll.h>

#include <stdexcept>
#include <utility>

namespace lidar::drivers {
namespace {

int physical(bool active, GpioActiveLevel active_level) {
    return (active == (active_level == GpioActiveLevel::high)) ? 1 : 0;
}

std::string describe_settings(const GpioTriggerSettings& s) {
    return "gpio trigger " + s.chip + " out " + std::to_string(s.trigger_line) + " / inhibit " +
           std::to_string(s.inhibit_line);
}

Error with_context(const std::string& context, const Error& error) {
    return make_error(error.code, context + ": " + error.message);
}

// The trigger's two lines on a chip, in PulseTrigger's logical terms. Owns the backend;
// while claimed also the chip and the requests, the lines declared after the chip so that
// they are released first.
class GpioTriggerLines final : public TriggerLines {
  public:
    GpioTriggerLines(const GpioTriggerSettings& settings, std::unique_ptr<GpioChipBackend> backend)
        : name_(describe_settings(settings)),
          chip_name_(settings.chip),
          consumer_(settings.consumer),
          trigger_line_(settings.trigger_line),
          inhibit_line_(settings.inhibit_line),
          trigger_active_(settings.trigger_active),
          inhibit_active_(settings.inhibit_active),
          backend_(std::move(backend)) {
        if (!backend_) throw std::invalid_argument("gpio trigger: backend must not be null");
    }

    // Opens the chip, requests the output (inactive) and the inhibit input (both edges).
    Status claim() override {
        Result<std::unique_ptr<GpioChip>> chip = backend_->open(chip_name_);
        if (!chip) return with_context(name_, chip.error());
        // Requested inactive from the first instant: no glitch while claiming the line.
        Result<std::unique_ptr<GpioLine>> output = chip.value()->request_output(
            trigger_line_, consumer_, physical(false, trigger_active_));
        if (!output) return with_context(name_ + ": trigger output", output.error());
        Result<std::unique_ptr<GpioLine>> inhibit =
            chip.value()->request_both_edges(inhibit_line_, consumer_);
        if (!inhibit) return with_context(name_ + ": inhibit input", inhibit.error());
        chip_ = std::move(chip).value();
        output_ = std::move(output).value();
        inhibit_ = std::move(inhibit).value();
        return {};
    }

    void release() noexcept override {
        inhibit_.reset();
        output_.reset();
        chip_.reset();
    }

    Status set_output(bool active) override {
        if (Status st = output_->set_value(physical(active, trigger_active_)); !st) {
            return with_context(name_ + ": trigger output", st.error());
        }
        return {};
    }

    Result<bool> read_inhibit() override {
        Result<int> level = inhibit_->get_value();
        if (!level) return with_context(name_ + ": inhibit input", level.error());
        return level.value() == physical(true, inhibit_active_);
    }

    [[nodiscard]] int inhibit_event_fd() const noexcept override {
        return inhibit_ ? inhibit_->event_fd() : -1;
    }

    Result<bool> drain_inhibit_events() override {
        const int fd = inhibit_->event_fd();
        // An edge to the asserted level: rising for an active-high inhibit.
        const bool asserting_rises = inhibit_active_ == GpioActiveLevel::high;
        bool asserted = false;
        // Bounded, so that a chattering input cannot keep the pulse thread here.
        for (int i = 0; i < 64 && fd >= 0; ++i) {
            pollfd p{fd, POLLIN, 0};
            if (::poll(&p, 1, 0) <= 0 || (p.revents & POLLIN) == 0) break;
            Result<GpioEdge> edge = inhibit_->read_event();
            if (!edge) return with_context(name_ + ": inhibit input", edge.error());
            asserted = asserted || edge.value().rising == asserting_rises;
        }
        return asserted;
    }

  private:
    const std::string name_;
    const std::string chip_name_;
    const std::string consumer_;
    const unsigned trigger_line_;
    const unsigned inhibit_line_;
    const GpioActiveLevel trigger_active_;
    const GpioActiveLevel inhibit_active_;
    const std::unique_ptr<GpioChipBackend> backend_;
    std::unique_ptr<GpioChip> chip_;
    std::unique_ptr<GpioLine> output_;
    std::unique_ptr<GpioLine> inhibit_;
};

// Validates first: PulseTrigger is built from what this returns.
PulseTriggerConfig config_for(const GpioTriggerSettings& settings) {
    settings.validate();
    PulseTriggerConfig config;
    config.name = describe_settings(settings);
    config.pulse_width_s = settings.pulse_width_s;
    config.max_rate_hz = settings.max_rate_hz;
    return config;
}

}  // namespace

void GpioTriggerSettings::validate() const {
    const std::string who = "gpio trigger";
    if (chip.empty()) {
        throw std::invalid_argument(who + ": chip must name a GPIO chip (\"gpiochip0\" or a path)");
    }
    if (trigger_line == inhibit_line) {
        throw std::invalid_argument(who + ": inhibit_line = " + std::to_string(inhibit_line) +
                                    " must differ from trigger_line");
    }
    // The kernel keeps 31 characters of a consumer label.
    if (consumer.empty() || consumer.size() > 31) {
        throw std::invalid_argument(who + ": consumer = \"" + consumer +
                                    "\" must have 1 to 31 characters");
    }
    validate_pulse_timing(who, pulse_width_s, max_rate_hz);
}

GpioTrigger::GpioTrigger(GpioTriggerSettings settings, Post post)
    : GpioTrigger(std::move(settings), std::move(post), make_libgpiod_backend()) {}

GpioTrigger::GpioTrigger(GpioTriggerSettings settings, Post post,
                         std::unique_ptr<GpioChipBackend> backend)
    : PulseTrigger(config_for(settings),
                   std::make_unique<GpioTriggerLines>(settings, std::move(backend)),
                   std::move(post)),
      settings_(std::move(settings)) {}

// Closed here already, not only by ~PulseTrigger(): no pulse thread outlives this part.
GpioTrigger::~GpioTrigger() {
    close();
}

}  // namespace lidar::drivers
