// The registry entry of the Pololu Tic stage driver: [[stage.axis]] driver = "tic-usb",
// its settings in [stage.axis.tic] (docs/HARDWARE.md, config/README.md).
#include <lidar/config/section.hpp>
#include <lidar/drivers/registry.hpp>
#include <lidar/drivers/usb/tic.hpp>

namespace lidar::drivers::entries {

namespace {

using config::closed;

class Configured final : public AxisDriverConfig {
  public:
    explicit Configured(TicSettings s) : s_(std::move(s)) {}
    std::unique_ptr<AxisController> make(BuildContext& /*ctx*/) const override {
        return make_tic_axis(s_);
    }

  private:
    TicSettings s_;
};

std::shared_ptr<const AxisDriverConfig> read(config::Section& s, const ReadContext& /*ctx*/) {
    TicSettings t;
    t.serial_number = s.text("serial_number", t.serial_number);
    t.product_ids = s.u16s("product_ids", t.product_ids, 1);
    t.steps_per_um = s.number("steps_per_um", t.steps_per_um, closed(0, 1e6, "microsteps/um"));
    t.command_timeout = s.millis("command_timeout_ms", t.command_timeout, 0, 60'000);
    t.control_transfer_timeout =
        s.millis("control_transfer_timeout_ms", t.control_transfer_timeout, 1, 10'000);
    t.homing_direction = s.choice<TicHomingDirection>(
        "homing_direction", t.homing_direction,
        {{"reverse", TicHomingDirection::reverse}, {"forward", TicHomingDirection::forward}});
    s.finish();
    s.checked([&] { t.validate(); });
    return std::make_shared<Configured>(std::move(t));
}

}  // namespace

extern const StageDriverEntry tic_stage{"tic-usb", "tic", &read};

}  // namespace lidar::drivers::entries
