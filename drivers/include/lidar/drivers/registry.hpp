#pragma once
// The driver registry: how a configuration names a driver and how the daemon builds it,
// without either knowing any concrete driver.
//
// Each driver directory (src/modbus, src/usb, src/gpio, src/licel, src/sim) defines one
// entry per device kind it drives, in a file of its own (entry.cpp), and names it in its
// sources.cmake; CMake writes the lists that stage_drivers() & co. return. An entry is a
// name (the `driver = "..."` of the configuration), the key of the driver's own table
// (`[stage.axis.modbus]`), and a reader: given that table as a config::Section (the
// public config-section API, lidar/config/section.hpp), it checks every key and returns
// the driver's settings as a configured driver, an object that builds the device.
// Adding a controller touches its directory and its documentation; nothing in daemon/ or
// config/ (docs/ARCHITECTURE.md has the worked example).
//
// Back-ends are families of drivers that share state: the simulator has one clock for the
// stage, the trigger and the digitizer, and its digitizer sees the carriage the simulated
// stage moves. A back-end has a section of its own ([sim]) and one Backend object per
// instrument, made on first use, through which it also adds its API methods (sim.*) and
// its part of status.get.
//
// Threading: entries are constant data; readers run inside config::parse(); make() runs
// on the daemon's thread before the event loop starts.
#include <chrono>
#include <functional>
#include <lidar/drivers/axis.hpp>
#include <lidar/drivers/executor.hpp>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>

namespace lidar::config {
class Section;
}
namespace lidar::model {
class SignalScene;
}
namespace lidar::proto {
class MethodRegistry;
}
namespace boost::json {
class object;
}

namespace lidar::drivers {

class LaserTrigger;
class Digitizer;

// What the daemon lends a back-end for fault injection of its own (a slow or full disk,
// a stalled event loop): a simulated instrument's tests exercise the whole service.
struct HostFaults {
    std::function<void(double seconds)> set_disk_delay;
    std::function<void(bool full)> set_disk_full;
    std::function<void(std::chrono::milliseconds)> stall_loop;
};

// One per configured back-end and instrument (the daemon owns it, before its devices).
class Backend {
  public:
    virtual ~Backend() = default;
    // Device seconds per real second: 1 on hardware; the simulator's [sim] time_scale.
    [[nodiscard]] virtual double time_scale() const noexcept { return 1.0; }
    // Adds the back-end's API methods (the simulator: sim.control).
    virtual void register_methods(proto::MethodRegistry& registry, HostFaults host) = 0;
    // Adds the back-end's part of status.get (the simulator: its hidden truth).
    virtual void describe(boost::json::object& status) const = 0;
};

class BackendConfig {
  public:
    virtual ~BackendConfig() = default;
    [[nodiscard]] virtual std::unique_ptr<Backend> make() const = 0;
};

// What a driver's reader may consult besides its own table.
struct ReadContext {
    // Range gates, wavelength; the simulated scene. Null for trigger drivers: the scene
    // needs [acquisition], which needs the trigger's max_rate_hz.
    const model::SignalScene* scene = nullptr;
    Axis axis = Axis::z;  // stage drivers: the axis of this [[stage.axis]]
};

// What a configured driver gets to build its device.
struct BuildContext {
    Post post;  // completions onto the daemon's event loop
    // The instrument's back-end of this name, made once on first request.
    std::function<Backend&(std::string_view name)> backend;
};

class AxisDriverConfig {
  public:
    virtual ~AxisDriverConfig() = default;
    [[nodiscard]] virtual std::unique_ptr<AxisController> make(BuildContext& ctx) const = 0;
};

class TriggerDriverConfig {
  public:
    virtual ~TriggerDriverConfig() = default;
    // The laser's highest repetition rate through this trigger (device time).
    [[nodiscard]] virtual double max_rate_hz() const noexcept = 0;
    [[nodiscard]] virtual std::unique_ptr<LaserTrigger> make(BuildContext& ctx) const = 0;
};

// What a recorded raw-data file says of the recorder, when the driver knows it.
struct RecorderInfo {
    std::optional<double> analog_input_range_mv;
    unsigned adc_bits = 0;  // 0: unknown
};

class DigitizerDriverConfig {
  public:
    virtual ~DigitizerDriverConfig() = default;
    [[nodiscard]] virtual RecorderInfo recorder() const { return {}; }
    [[nodiscard]] virtual std::unique_ptr<Digitizer> make(BuildContext& ctx) const = 0;
};

template <class Configured>
struct DriverEntry {
    std::string_view name;   // driver = "modbus"
    std::string_view table;  // its settings: [stage.axis.modbus]
    // Reads (and checks) the driver's table; throws config::ConfigError.
    std::shared_ptr<const Configured> (*read)(config::Section& table, const ReadContext& ctx);
    // The back-end the driver belongs to ("sim"), or empty.
    std::string_view backend = {};
};

using StageDriverEntry = DriverEntry<AxisDriverConfig>;
using TriggerDriverEntry = DriverEntry<TriggerDriverConfig>;
using DigitizerDriverEntry = DriverEntry<DigitizerDriverConfig>;

struct BackendEntry {
    std::string_view name;   // "sim"
    std::string_view table;  // its top-level section: [sim]
    std::shared_ptr<const BackendConfig> (*read)(config::Section& table, const ReadContext& ctx);
};

// Every driver built into this program, in the order the configuration lists them.
std::span<const StageDriverEntry* const> stage_drivers() noexcept;
std::span<const TriggerDriverEntry* const> trigger_drivers() noexcept;
std::span<const DigitizerDriverEntry* const> digitizer_drivers() noexcept;
std::span<const BackendEntry* const> backends() noexcept;

}  // namespace lidar::drivers
