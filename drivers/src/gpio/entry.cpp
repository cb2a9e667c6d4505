// The registry entry of the GPIO laser trigger: [trigger] driver = "gpiod", its settings
// in [trigger.gpio] (docs/HARDWARE.md, config/README.md).
#include <lidar/config/section.hpp>
#include <lidar/drivers/gpio/trigger.hpp>
#include <lidar/drivers/registry.hpp>

namespace lidar::drivers::entries {

namespace {

using config::above;
using config::closed;

class Configured final : public TriggerDriverConfig {
  public:
    explicit Configured(GpioTriggerSettings s) : s_(std::move(s)) {}
    double max_rate_hz() const noexcept override { return s_.max_rate_hz; }
    std::unique_ptr<LaserTrigger> make(BuildContext& ctx) const override {
        return std::make_unique<GpioTrigger>(s_, ctx.post);
    }

  private:
    GpioTriggerSettings s_;
};

std::shared_ptr<const TriggerDriverConfig> read(config::Section& g, const ReadContext& /*ctx*/) {
    GpioTriggerSettings x;
    const config::Names<GpioActiveLevel> levels = {{"high", GpioActiveLevel::high},
                                                   {"low", GpioActiveLevel::low}};
    x.chip = g.text("chip", x.chip);
    x.trigger_line = g.integer_as<unsigned>("trigger_line", x.trigger_line, 0, 4095);
    x.trigger_active = g.choice("trigger_active", std::optional(x.trigger_active), levels);
    x.pulse_width_s = g.number("pulse_width_s", x.pulse_width_s, closed(1e-9, 1, "s"));
    x.max_rate_hz = g.number("max_rate_hz", x.max_rate_hz, above(0, 1e5, "Hz"));
    x.inhibit_line = g.integer_as<unsigned>("inhibit_line", x.inhibit_line, 0, 4095);
    x.inhibit_active = g.choice("inhibit_active", std::optional(x.inhibit_active), levels);
    x.consumer = g.text("consumer", x.consumer);
    g.finish();
    g.checked([&] { x.validate(); });
    return std::make_shared<Configured>(std::move(x));
}

}  // namespace

extern const TriggerDriverEntry gpiod_trigger{"gpiod", "gpio", &read};

}  // namespace lidar::drivers::entries
