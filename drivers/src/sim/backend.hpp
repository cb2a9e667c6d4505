#pragma once
// SimBackend: the simulated instrument, a back-end of the driver registry (registry.hpp).
// It builds the simulated devices wired together as the real ones are by physics: the
// digitizer sees the fiber where the stage mechanisms put the carriage and sums the pulses
// the trigger emits; all of them run on the one simulated clock of [sim] time_scale. Its
// control API (sim.control) injects faults into them and observes them, for dry runs and
// the end-to-end tests.
//
// Threading: built on the daemon's thread before the loop runs; control() on the loop.
#include <boost/json/object.hpp>
#include <lidar/drivers/registry.hpp>
#include <lidar/drivers/sim/clock.hpp>
#include <lidar/drivers/sim/digitizer.hpp>
#include <lidar/drivers/sim/stage.hpp>
#include <lidar/drivers/sim/trigger.hpp>
#include <lidar/proto/result.hpp>
#include <memory>
#include <utility>
#include <vector>

namespace lidar::drivers::sim {

struct SimBackendSettings {
    double time_scale = 1.0;  // device seconds per real second, [1e-3, 1e4]
    DigitizerTruth truth;     // [sim.truth]: the receiver's hidden alignment
};

class SimBackend final : public Backend {
  public:
    // Throws std::invalid_argument for a time_scale outside [1e-3, 1e4].
    explicit SimBackend(SimBackendSettings settings)
        : s_(std::move(settings)), clock_(std::make_shared<const SimClock>(s_.time_scale)) {}

    [[nodiscard]] double time_scale() const noexcept override { return s_.time_scale; }
    void register_methods(proto::MethodRegistry& registry, HostFaults host) override;
    void describe(boost::json::object& status) const override;

    std::unique_ptr<AxisController> make_axis(Axis axis, const SimAxisSettings& mechanism,
                                              SimAxisControllerSettings link);
    std::unique_ptr<LaserTrigger> make_trigger(SimTriggerSettings settings, const Post& post);
    // After the stage and the trigger: it takes their position and pulse count.
    std::unique_ptr<Digitizer> make_digitizer(SimDigitizerSettings settings, const Post& post);

    // sim.control: {"action": ..., ...} (proto/API.md).
    proto::Result<boost::json::object> control(const boost::json::object& params);

  private:
    proto::Result<boost::json::object> status() const;
    proto::Result<boost::json::object> stage_fault(const boost::json::object& params);
    proto::Result<boost::json::object> digitizer_fault(const boost::json::object& params);
    proto::Result<boost::json::object> host_fault(const std::string& action,
                                                  const boost::json::object& params);

    SimBackendSettings s_;
    std::shared_ptr<const SimClock> clock_;  // the instrument's one clock
    HostFaults host_;
    std::vector<std::pair<Axis, std::shared_ptr<SimStageMechanism>>> mechanisms_;
    SimTrigger* trigger_ = nullptr;      // owned by the daemon's devices, which this outlives
    SimDigitizer* digitizer_ = nullptr;  // likewise
};

}  // namespace lidar::drivers::sim
