#pragma once
// Device: the lifecycle of lifecycle.hpp as one interface, which every device of the
// instrument implements (FocusStage, LaserTrigger, Digitizer), in the manner of a
// ros2_control hardware interface: the daemon opens, recovers, closes and describes its
// devices in one loop whatever they are, and each device keeps its own richer interface
// (moves, pulse trains, acquisitions) beside it.
//
// Completion: open() and recover() complete through a handler, because a stage or a
// digitizer connects on its own thread. done(Status) runs exactly once, through the Post
// given to the device at construction (so never inside the call when Post queues, as the
// daemon's does), with an error naming the device when it failed. A device whose open is
// synchronous (the laser trigger) has its result at once and still delivers it through
// Post.
//
// Threading: every member may be called from any thread and returns at once; state(),
// fault() and describe() read a consistent snapshot. None of them throws except
// std::bad_alloc.
#include <functional>
#include <lidar/drivers/lifecycle.hpp>
#include <lidar/drivers/result.hpp>
#include <optional>
#include <string>

namespace lidar::drivers {

class Device {
  public:
    using Done = std::function<void(Status)>;

    virtual ~Device() = default;
    Device() = default;
    Device(const Device&) = delete;
    Device& operator=(const Device&) = delete;

    // unconfigured (or error) -> operational: claims the lines, connects the links. done()
    // gets the first error; the device is then in its error state (or still unconfigured
    // when nothing could be claimed) and says why in fault().
    virtual void open(Done done) = 0;
    // -> unconfigured: motion stopped, outputs safe, links and lines released. A device
    // whose links are served by its own threads (the stage) finishes this there, in order
    // with what was queued before; open() again after close() is allowed.
    virtual void close() noexcept = 0;
    // error -> operational once the cause has cleared (alarms reset, links reconnected;
    // for a stage, every axis in its error state). done(ok) at once when nothing is in
    // error; errc::not_open when the device was never opened (or was closed); otherwise
    // the first error, the device staying in its error state.
    virtual void recover(Done done) = 0;

    // The device's DeviceState (for a stage: error if any axis is in error, else
    // unconfigured if any axis is, else active when all are).
    [[nodiscard]] virtual DeviceState state() const = 0;
    // Why the device is in its error state; nullopt otherwise.
    [[nodiscard]] virtual std::optional<Error> fault() const = 0;
    // What the device is, for messages and logs: "gpio trigger gpiochip0 out 17 /
    // inhibit 18", "licel 10.0.0.2:2055 TR0", "focus stage (z: sim z)".
    [[nodiscard]] virtual std::string describe() const = 0;
};

}  // namespace lidar::drivers
