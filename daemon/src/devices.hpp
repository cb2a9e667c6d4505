#pragma once
// The instrument's devices, built from the configuration through the driver registry
// (lidar/drivers/registry.hpp): the daemon knows the device kinds, never a concrete driver.
// Back-ends (families of drivers that share state, such as a simulator) are made on the
// first request of one of their drivers and live as long as the devices.
//
// Threading: built on the daemon's thread before its event loop runs; used on the loop.
#include <lidar/config/config.hpp>
#include <lidar/drivers/digitizer.hpp>
#include <lidar/drivers/registry.hpp>
#include <lidar/drivers/stage.hpp>
#include <lidar/drivers/trigger.hpp>
#include <array>
#include <lidar/drivers/device.hpp>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace lidar::daemon {

struct Devices {
    // First, so that they outlive the devices they wired together.
    std::vector<std::pair<std::string, std::unique_ptr<drivers::Backend>>> backends;
    std::unique_ptr<drivers::FocusStage> stage;
    std::unique_ptr<drivers::LaserTrigger> trigger;
    std::unique_ptr<drivers::Digitizer> digitizer;
    drivers::RecorderInfo recorder;  // what the digitizer's driver knows of the recorder

    // Every device with its name for messages, as one lifecycle (lidar/drivers/device.hpp).
    [[nodiscard]] std::array<std::pair<std::string, drivers::Device*>, 3> all() const {
        return {{{"laser trigger", trigger.get()}, {"stage", stage.get()}, {"digitizer", digitizer.get()}}};
    }
    // Device seconds per real second: the back-ends' (a simulator's time_scale), else 1.
    [[nodiscard]] double time_scale() const noexcept;
    // Some device runs on a back-end (the simulator): for status.get's "simulated".
    [[nodiscard]] bool simulated() const noexcept { return !backends.empty(); }
};

// Builds the stage (every axis), the trigger and the digitizer, in that order (a back-end
// may wire a later device to an earlier one). Throws std::invalid_argument for settings a
// driver refuses.
Devices build_devices(const config::Config& config, const drivers::Post& post);

}  // namespace lidar::daemon
