#pragma once
// GpioTrigger: the laser trigger on a GPIO output line and the laser-inhibit input on a
// second line of the same chip, through libgpiod 1.6 (v1 API). A PulseTrigger
// (pulse_trigger.hpp) over the chip's two lines: the safety contract of
// lidar/drivers/trigger.hpp, the lifecycle and the pulse timing are PulseTrigger's; this
// type only claims and drives the lines and keeps its settings.
//
// Output: requested with its inactive level as default value, so it never glitches
// active while being claimed. disarm(), stop(), close() and the destructor leave it
// inactive; close() and the destructor also release it. If the process dies, the kernel
// releases the line when it closes the request's file descriptor; the pin then reverts to
// whatever the GPIO controller does with a free line (usually an undriven input), so the
// board must hold the trigger line at its inactive level with a pull resistor.
//
// Timing is software timing on the trigger's own thread: pulse widths and periods carry
// the scheduler's jitter (tens of microseconds on an idle machine, more on a loaded one).
// The period is never shortened by it (see pulse_trigger.hpp); the width is never
// shorter than pulse_width_s except when a pulse is cut short by inhibit, disarm,
// close or a fault.
//
// Threading and errors: as LaserTrigger. open() errors carry gpio_category() codes and
// name the chip and the line. The constructors throw std::invalid_argument for bad
// settings; nothing else throws.
#include <cstdint>
#include <lidar/drivers/gpio/chip.hpp>
#include <lidar/drivers/pulse_trigger.hpp>
#include <memory>
#include <string>

namespace lidar::drivers {

enum class GpioActiveLevel : std::uint8_t { high, low };

struct GpioTriggerSettings {
    // The chip: a path ("/dev/gpiochip0"), a name ("gpiochip0"), a label or a number.
    std::string chip = "gpiochip0";
    unsigned trigger_line = 0;                               // offset of the output on the chip
    GpioActiveLevel trigger_active = GpioActiveLevel::high;  // level that fires the laser
    double pulse_width_s = 10e-6;                            // active time of one pulse
    double max_rate_hz = 100.0;                              // highest rate start() accepts
    unsigned inhibit_line = 1;                               // offset of the inhibit input
    GpioActiveLevel inhibit_active = GpioActiveLevel::high;  // level that means "inhibit"
    std::string consumer = "lidar-focusd";  // label the kernel shows for both lines

    // Throws std::invalid_argument naming the field and the allowed range.
    void validate() const;
};

class GpioTrigger final : public PulseTrigger {
  public:
    // Uses libgpiod. Throws std::invalid_argument for bad settings; touches no device.
    GpioTrigger(GpioTriggerSettings settings, Post post);
    // Uses the given backend (a fake chip in tests). Same throws.
    GpioTrigger(GpioTriggerSettings settings, Post post, std::unique_ptr<GpioChipBackend> backend);
    ~GpioTrigger() override;  // close(): output inactive, lines released

    // describe() (PulseTrigger): "gpio trigger gpiochip0 out 17 / inhibit 18".
    [[nodiscard]] const GpioTriggerSettings& settings() const noexcept { return settings_; }

  private:
    GpioTriggerSettings settings_;
};

}  // namespace lidar::drivers
