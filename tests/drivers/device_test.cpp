// The one device lifecycle (device.hpp) on every kind of device: the stage over its axes,
// the laser trigger (simulated and GPIO) and the digitizer. Each is driven only through a
// Device&, as a daemon's fault.clear would loop over them: open, a fault, recover while
// the cause persists (refused) and once it cleared, close, and the states, faults and
// descriptions on the way. Completions must come through Post, never inside the call.
#include <gtest/gtest.h>

#include <chrono>
#include <lidar/drivers/device.hpp>
#include <lidar/drivers/gpio/trigger.hpp>
#include <lidar/drivers/sim/digitizer.hpp>
#include <lidar/drivers/sim/stage.hpp>
#include <lidar/drivers/sim/trigger.hpp>
#include <lidar/drivers/stage.hpp>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "gpio/fake_chip.hpp"
#include "gpio/trigger_test_support.hpp"

namespace lidar::drivers {
namespace {

using namespace std::chrono_literals;
using testing::QueuedPost;
using testing::wait_for;

// Runs a Device operation and the queue until it completes; the completion must not run
// inside the call (QueuedPost only runs handlers on run_pending()).
std::optional<Status> complete(QueuedPost& queue,
                               const std::function<void(Device::Done)>& operation) {
    std::optional<Status> result;
    operation([&](Status st) { result = std::move(st); });
    EXPECT_FALSE(result.has_value()) << "completed inside the call, not through Post";
    if (!queue.run_until([&] { return result.has_value(); }, 20s)) return std::nullopt;
    return result;
}

Status open(QueuedPost& queue, Device& d) {
    auto st = complete(queue, [&](Device::Done done) { d.open(std::move(done)); });
    return st ? *st : make_error(errc::timeout, "test: open() did not complete");
}

Status recover(QueuedPost& queue, Device& d) {
    auto st = complete(queue, [&](Device::Done done) { d.recover(std::move(done)); });
    return st ? *st : make_error(errc::timeout, "test: recover() did not complete");
}

bool contains(const std::string& text, const std::string& part) {
    return text.find(part) != std::string::npos;
}

// --- laser trigger ----------------------------------------------------------------------

TEST(DeviceLifecycle, SimTriggerOpensFaultsRecoversAndCloses) {
    QueuedPost queue;
    sim::SimTriggerSettings s;
    s.name = "sim trigger t1";
    sim::SimTrigger trigger(s, queue.post());
    Device& d = trigger;
    EXPECT_EQ(d.describe(), "sim trigger t1");
    EXPECT_EQ(d.state(), DeviceState::unconfigured);
    EXPECT_EQ(recover(queue, d).error().code, errc::not_open);

    ASSERT_TRUE(open(queue, d).ok());
    EXPECT_EQ(d.state(), DeviceState::inactive);
    EXPECT_FALSE(d.fault().has_value());
    EXPECT_TRUE(recover(queue, d).ok());  // nothing in error
    EXPECT_EQ(open(queue, d).error().code, errc::busy);

    trigger.inject_fault(sim::SimTriggerFault::inhibit_read_error);
    ASSERT_TRUE(wait_for([&] { return d.state() == DeviceState::error; }));
    ASSERT_TRUE(d.fault().has_value());
    EXPECT_TRUE(contains(d.fault()->message, "inhibit input")) << d.fault()->message;
    EXPECT_FALSE(recover(queue, d).ok());  // the cause persists
    EXPECT_EQ(d.state(), DeviceState::error);
    trigger.clear_fault();
    ASSERT_TRUE(recover(queue, d).ok());
    EXPECT_EQ(d.state(), DeviceState::inactive);
    EXPECT_FALSE(d.fault().has_value());

    d.close();
    EXPECT_EQ(d.state(), DeviceState::unconfigured);
    EXPECT_EQ(trigger.pulses_emitted(), 0U);
}

TEST(DeviceLifecycle, GpioTriggerOpenErrorsComeThroughTheHandler) {
    QueuedPost queue;
    auto gpio = std::make_shared<testing::FakeGpio>();
    GpioTriggerSettings s;
    s.chip = "gpiochip7";
    s.trigger_line = 3;
    s.inhibit_line = 4;
    s.pulse_width_s = 1e-3;
    s.consumer = "lidar-test";
    GpioTrigger trigger(s, queue.post(), testing::make_fake_backend(gpio));
    Device& d = trigger;
    EXPECT_EQ(d.describe(), "gpio trigger gpiochip7 out 3 / inhibit 4");
    gpio->fail_open(ENOENT);
    const Status failed = open(queue, d);
    ASSERT_FALSE(failed.ok());
    EXPECT_TRUE(contains(failed.error().message, "gpiochip7")) << failed.error().message;
    EXPECT_EQ(d.state(), DeviceState::unconfigured);
    EXPECT_FALSE(gpio->requested(3));
    gpio->fail_open(0);
    ASSERT_TRUE(open(queue, d).ok());
    EXPECT_TRUE(gpio->requested(3));
    EXPECT_EQ(gpio->level(3), 0);  // inactive
    d.close();
    EXPECT_FALSE(gpio->requested(3));
}

// --- digitizer --------------------------------------------------------------------------

sim::SimDigitizerSettings instant_digitizer() {
    sim::SimDigitizerSettings s;
    s.truth.s0_um = 1000.0;
    s.fixed_position = {2000.0, 0.0, 0.0};
    s.time_scale = 0.0;
    return s;
}

TEST(DeviceLifecycle, SimDigitizerRecoversByReopeningOnceTheLinkIsBack) {
    QueuedPost queue;
    sim::SimDigitizer digitizer(instant_digitizer(), queue.post());
    Device& d = digitizer;
    EXPECT_EQ(d.describe(), "sim digitizer");
    EXPECT_EQ(recover(queue, d).error().code, errc::not_open);
    ASSERT_TRUE(open(queue, d).ok());
    EXPECT_EQ(d.state(), DeviceState::active);
    EXPECT_TRUE(recover(queue, d).ok());

    digitizer.inject_disconnect();
    std::optional<Result<AcquiredProfile>> got;
    digitizer.acquire({100, 5s}, [&](Result<AcquiredProfile> r) { got = std::move(r); });
    ASSERT_TRUE(queue.run_until([&] { return got.has_value(); }));
    EXPECT_EQ(got->error().code, errc::disconnected);
    EXPECT_EQ(d.state(), DeviceState::error);
    ASSERT_TRUE(d.fault().has_value());
    EXPECT_EQ(d.fault()->code, errc::disconnected);

    EXPECT_EQ(recover(queue, d).error().code, errc::disconnected);  // still cut
    digitizer.clear_faults();
    ASSERT_TRUE(recover(queue, d).ok());
    EXPECT_EQ(d.state(), DeviceState::active);
    EXPECT_FALSE(d.fault().has_value());
    d.close();
    EXPECT_EQ(d.state(), DeviceState::unconfigured);
}

// --- focus stage ------------------------------------------------------------------------

struct TwoAxisStage {
    explicit TwoAxisStage(QueuedPost& queue) {
        std::vector<AxisSetup> axes;
        for (const Axis a : {Axis::z, Axis::x}) {
            auto mech = std::make_shared<sim::SimStageMechanism>(sim::SimAxisSettings{});
            sim::SimAxisControllerSettings link;
            link.name = std::string(to_string(a));
            AxisMotionSettings motion;
            motion.axis = a;
            motion.poll_period = 5ms;
            axes.push_back({motion, std::make_unique<sim::SimAxisController>(mech, link)});
            mechanisms.push_back(mech);
        }
        stage = std::make_unique<FocusStage>(std::move(axes), queue.post());
    }
    std::vector<std::shared_ptr<sim::SimStageMechanism>> mechanisms;
    std::unique_ptr<FocusStage> stage;
};

TEST(DeviceLifecycle, StageRecoversEveryAxisInErrorAndClosesAllOfThem) {
    QueuedPost queue;
    TwoAxisStage rig(queue);
    Device& d = *rig.stage;
    EXPECT_EQ(d.describe(), "focus stage (z: sim z, x: sim x)");
    EXPECT_EQ(d.state(), DeviceState::unconfigured);
    EXPECT_EQ(recover(queue, d).error().code, errc::not_open);
    ASSERT_TRUE(open(queue, d).ok());
    EXPECT_EQ(d.state(), DeviceState::active);
    EXPECT_TRUE(recover(queue, d).ok());  // nothing in error

    // A drive that no reset clears: recover fails naming the axis, the stage stays in error.
    rig.mechanisms[1]->inject(sim::MechanismFault::broken, 0x42);
    ASSERT_TRUE(wait_for([&] { return d.state() == DeviceState::error; }));
    ASSERT_TRUE(d.fault().has_value());
    EXPECT_EQ(d.fault()->code, errc::device_alarm);
    EXPECT_EQ(d.fault()->message.rfind("axis x: ", 0), 0U) << d.fault()->message;
    const Status persists = recover(queue, d);
    ASSERT_FALSE(persists.ok());
    EXPECT_EQ(persists.error().message.rfind("axis x: ", 0), 0U) << persists.error().message;
    EXPECT_EQ(d.state(), DeviceState::error);
    EXPECT_EQ(rig.stage->snapshot(Axis::z).state, DeviceState::active);

    // Both axes in error, one repaired and one with a plain alarm: one recover() clears both.
    rig.mechanisms[1]->inject(sim::MechanismFault::repair);
    rig.mechanisms[0]->inject(sim::MechanismFault::alarm, 0x30);
    ASSERT_TRUE(wait_for([&] { return rig.stage->snapshot(Axis::z).state == DeviceState::error; }));
    ASSERT_TRUE(recover(queue, d).ok());
    EXPECT_EQ(d.state(), DeviceState::active);
    EXPECT_FALSE(d.fault().has_value());

    // close(): every axis unconfigured, untrusted, and moves refused until open() again.
    // Each axis closes on its own thread.
    d.close();
    for (const Axis a : {Axis::z, Axis::x}) {
        ASSERT_TRUE(
            wait_for([&] { return rig.stage->snapshot(a).state == DeviceState::unconfigured; }));
        EXPECT_FALSE(rig.stage->snapshot(a).trusted);
    }
    EXPECT_EQ(d.state(), DeviceState::unconfigured);
    EXPECT_EQ(recover(queue, d).error().code, errc::not_open);
    std::optional<MoveDone> refused;
    rig.stage->move(Axis::z, 10.0, [&](const MoveDone& m) { refused = m; });
    ASSERT_TRUE(queue.run_until([&] { return refused.has_value(); }));
    EXPECT_EQ(refused->result.error().code, errc::not_open);
    ASSERT_TRUE(open(queue, d).ok());
    EXPECT_EQ(d.state(), DeviceState::active);
}

// --- all of them, as fault.clear would -------------------------------------------------

TEST(DeviceLifecycle, OneLoopRecoversEveryDeviceInError) {
    QueuedPost queue;
    TwoAxisStage rig(queue);
    sim::SimTrigger trigger(sim::SimTriggerSettings{}, queue.post());
    sim::SimDigitizer digitizer(instant_digitizer(), queue.post());
    const std::vector<Device*> devices = {rig.stage.get(), &trigger, &digitizer};
    for (Device* d : devices) ASSERT_TRUE(open(queue, *d).ok()) << d->describe();

    // A fault on each, then each cause removed.
    rig.mechanisms[0]->inject(sim::MechanismFault::alarm, 0x30);
    trigger.inject_fault(sim::SimTriggerFault::stuck_inhibit_asserted);
    digitizer.inject_disconnect();
    std::optional<Result<AcquiredProfile>> got;
    digitizer.acquire({10, 5s}, [&](Result<AcquiredProfile> r) { got = std::move(r); });
    ASSERT_TRUE(queue.run_until([&] { return got.has_value(); }));
    for (Device* d : devices) {
        ASSERT_TRUE(wait_for([&] { return d->state() == DeviceState::error; })) << d->describe();
    }
    trigger.clear_fault();
    digitizer.clear_faults();

    std::size_t left = 0;
    std::vector<std::string> failed;
    for (Device* d : devices) {
        if (d->state() != DeviceState::error) continue;
        ++left;
        d->recover([&left, &failed, where = d->describe()](Status st) {
            if (!st) failed.push_back(where + ": " + st.error().describe());
            --left;
        });
    }
    EXPECT_EQ(left, 3U);
    ASSERT_TRUE(queue.run_until([&] { return left == 0; }, 20s));
    EXPECT_TRUE(failed.empty()) << failed.front();
    for (Device* d : devices) {
        EXPECT_NE(d->state(), DeviceState::error) << d->describe();
        EXPECT_FALSE(d->fault().has_value()) << d->describe();
    }
    for (Device* d : devices) d->close();
}

}  // namespace
}  // namespace lidar::drivers
