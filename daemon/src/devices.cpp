// Building the devices from the registry's configured drivers (devices.hpp).
#include "devices.hpp"

#include <stdexcept>

namespace lidar::daemon {

double Devices::time_scale() const noexcept {
    double scale = 1.0;
    for (const auto& [name, backend] : backends) scale = backend->time_scale();
    return scale;
}

namespace {

class Builder {
  public:
    Builder(const config::Config& config, Devices& devices, const drivers::Post& post)
        : config_(config), devices_(devices) {
        ctx_.post = post;
        ctx_.backend = [this](std::string_view name) -> drivers::Backend& { return backend(name); };
    }
    drivers::BuildContext& context() { return ctx_; }

  private:
    drivers::Backend& backend(std::string_view name) {
        for (auto& [have, b] : devices_.backends)
            if (have == name) return *b;
        for (const auto& choice : config_.backends) {
            if (choice.name != name) continue;
            devices_.backends.emplace_back(choice.name, choice.settings->make());
            return *devices_.backends.back().second;
        }
        throw std::invalid_argument("no back-end \"" + std::string(name) + "\" is configured");
    }

    const config::Config& config_;
    Devices& devices_;
    drivers::BuildContext ctx_;
};

}  // namespace

Devices build_devices(const config::Config& config, const drivers::Post& post) {
    Devices d;
    Builder builder(config, d, post);
    std::vector<drivers::AxisSetup> axes;
    for (const config::AxisConfig& a : config.stage.axes) {
        drivers::AxisSetup setup;
        setup.motion = a.motion;
        setup.controller = a.driver.settings->make(builder.context());
        axes.push_back(std::move(setup));
    }
    d.stage = std::make_unique<drivers::FocusStage>(std::move(axes), post);
    d.trigger = config.trigger.driver.settings->make(builder.context());
    d.digitizer = config.digitizer.driver.settings->make(builder.context());
    d.recorder = config.digitizer.driver.settings->recorder();
    return d;
}

}  // namespace lidar::daemon
