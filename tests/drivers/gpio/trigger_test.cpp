// GpioTrigger against a fake chip (fake_chip.hpp): polarity, the inhibit input and its
// edge events, pulse width and spacing as they appear on the (fake) wire, safe output on
// disarm/close/destruction, line faults. Timing bounds are deliberately loose (see
// trigger_test_support.hpp): lower bounds are exact properties of the engine, upper
// bounds only exclude gross failures.
#include <gtest/gtest.h>
#include <poll.h>
#include <unistd.h>

#include <algorithm>
#include <lidar/drivers/gpio/trigger.hpp>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>

#include "gpio/fake_chip.hpp"
#include "gpio/trigger_test_support.hpp"

namespace lidar::drivers {
namespace {

using namespace std::chrono_literals;
using testing::EventLog;
using testing::eventually;
using testing::FakeGpio;
using testing::QueuedPost;
using testing::wait_for;
using Kind = TriggerEvent::Kind;

constexpr unsigned trigger_line = 3;
constexpr unsigned inhibit_line = 4;

GpioTriggerSettings fake_settings() {
    GpioTriggerSettings s;
    s.chip = "gpiochip7";
    s.trigger_line = trigger_line;
    s.inhibit_line = inhibit_line;
    s.pulse_width_s = 1e-3;
    s.max_rate_hz = 100.0;
    s.consumer = "lidar-test";
    return s;
}

struct Rig {
    explicit Rig(GpioTriggerSettings settings = fake_settings())
        : gpio(std::make_shared<FakeGpio>()),
          trigger(std::make_unique<GpioTrigger>(std::move(settings), queue.post(),
                                                testing::make_fake_backend(gpio))) {
        trigger->set_listener(log.listener());
    }
    // Physical level of the output when inactive / active.
    [[nodiscard]] int idle_level() const {
        return trigger->settings().trigger_active == GpioActiveLevel::high ? 0 : 1;
    }
    [[nodiscard]] int active_level() const { return 1 - idle_level(); }
    [[nodiscard]] std::size_t pulses_on_wire() const {
        return gpio->edges_to(trigger_line, active_level()).size();
    }
    void set_inhibit(bool asserted) {
        const bool high_active = trigger->settings().inhibit_active == GpioActiveLevel::high;
        gpio->set_input(inhibit_line, asserted == high_active ? 1 : 0);
    }

    QueuedPost queue;
    EventLog log;
    std::shared_ptr<FakeGpio> gpio;
    std::unique_ptr<GpioTrigger> trigger;
};

void expect_invalid(const GpioTriggerSettings& s, const std::string& field) {
    try {
        s.validate();
        ADD_FAILURE() << "accepted settings with a bad " << field;
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
    EXPECT_THROW(
        GpioTrigger(s, run_inline(), testing::make_fake_backend(std::make_shared<FakeGpio>())),
        std::invalid_argument);
}

TEST(GpioTriggerSettings, BadSettingsThrowNamingTheField) {
    EXPECT_NO_THROW(fake_settings().validate());
    auto s = fake_settings();
    s.chip = "";
    expect_invalid(s, "chip");
    s = fake_settings();
    s.inhibit_line = s.trigger_line;
    expect_invalid(s, "inhibit_line");
    s = fake_settings();
    s.pulse_width_s = -1e-6;
    expect_invalid(s, "pulse_width_s");
    s = fake_settings();
    s.pulse_width_s = 6e-3;  // more than half of the 10 ms period at 100 Hz
    expect_invalid(s, "pulse_width_s");
    s = fake_settings();
    s.max_rate_hz = 0.0;
    expect_invalid(s, "max_rate_hz");
    s = fake_settings();
    s.max_rate_hz = 1e6;
    expect_invalid(s, "max_rate_hz");
    s = fake_settings();
    s.consumer = "";
    expect_invalid(s, "consumer");
    s = fake_settings();
    s.consumer = std::string(40, 'x');
    expect_invalid(s, "consumer");
}

TEST(GpioTrigger, OpenClaimsTheOutputInactiveAndTheInhibitInput) {
    Rig rig;
    EXPECT_EQ(rig.trigger->status().state, DeviceState::unconfigured);
    ASSERT_TRUE(rig.trigger->open().ok());
    EXPECT_EQ(rig.trigger->status().state, DeviceState::inactive);
    EXPECT_TRUE(rig.gpio->requested(trigger_line));
    EXPECT_TRUE(rig.gpio->requested(inhibit_line));
    EXPECT_EQ(rig.gpio->consumer(trigger_line), "lidar-test");
    // Requested with its inactive level as default value, never driven active.
    EXPECT_EQ(rig.gpio->default_value(trigger_line), 0);
    EXPECT_EQ(rig.gpio->level(trigger_line), 0);
    EXPECT_EQ(rig.pulses_on_wire(), 0U);
    EXPECT_EQ(rig.trigger->open().error().code, errc::busy);
}

TEST(GpioTrigger, NoPulseUnlessArmed) {
    Rig rig;
    EXPECT_EQ(rig.trigger->start(10.0).error().code, errc::not_open);
    EXPECT_EQ(rig.trigger->fire_once().error().code, errc::not_open);
    ASSERT_TRUE(rig.trigger->open().ok());
    EXPECT_EQ(rig.trigger->start(10.0).error().code, errc::not_armed);
    EXPECT_EQ(rig.trigger->fire_once().error().code, errc::not_armed);
    std::this_thread::sleep_for(50ms);
    EXPECT_EQ(rig.pulses_on_wire(), 0U);
    ASSERT_TRUE(rig.trigger->arm().ok());
    EXPECT_TRUE(rig.trigger->status().armed);
    ASSERT_TRUE(rig.trigger->fire_once().ok());
    EXPECT_TRUE(wait_for([&] { return rig.pulses_on_wire() == 1U; }));
    EXPECT_TRUE(wait_for([&] { return rig.trigger->status().pulses == 1U; }));
}

TEST(GpioTrigger, RateOutOfRangeIsAnInvalidArgument) {
    Rig rig;
    ASSERT_TRUE(rig.trigger->open().ok());
    ASSERT_TRUE(rig.trigger->arm().ok());
    EXPECT_EQ(rig.trigger->start(0.0).error().code, errc::invalid_argument);
    EXPECT_EQ(rig.trigger->start(-5.0).error().code, errc::invalid_argument);
    EXPECT_EQ(rig.trigger->start(100.1).error().code, errc::invalid_argument);
    EXPECT_EQ(rig.trigger->start(std::numeric_limits<double>::quiet_NaN()).error().code,
              errc::invalid_argument);
    EXPECT_FALSE(rig.trigger->status().firing);
    EXPECT_EQ(rig.pulses_on_wire(), 0U);
}

TEST(GpioTrigger, PulseWidthIsHonouredOnTheWire) {
    Rig rig;  // 1 ms pulses
    ASSERT_TRUE(rig.trigger->open().ok());
    ASSERT_TRUE(rig.trigger->arm().ok());
    ASSERT_TRUE(rig.trigger->start(50.0).ok());
    ASSERT_TRUE(wait_for([&] { return rig.pulses_on_wire() >= 5U; }));
    rig.trigger->stop();
    std::this_thread::sleep_for(10ms);
    const auto widths = rig.gpio->widths_at(trigger_line, 1);
    ASSERT_GE(widths.size(), 5U);
    for (const auto w : widths) {
        // Never shorter than asked (nothing cuts these pulses short); at most 1 ms + 30 ms of
        // scheduling delay on a loaded machine.
        EXPECT_GE(w, 1ms);
        EXPECT_LE(w, 31ms);
    }
}

TEST(GpioTrigger, PulsesNeverComeFasterThanTheRate) {
    auto s = fake_settings();
    s.max_rate_hz = 400.0;
    s.pulse_width_s = 100e-6;
    Rig rig(s);
    ASSERT_TRUE(rig.trigger->open().ok());
    ASSERT_TRUE(rig.trigger->arm().ok());
    ASSERT_TRUE(rig.trigger->start(400.0).ok());
    ASSERT_TRUE(wait_for([&] { return rig.pulses_on_wire() >= 60U; }));
    rig.trigger->stop();
    const auto edges = rig.gpio->edges_to(trigger_line, 1);
    // A late pulse delays the next one instead of bunching them: every gap is at least one
    // period (2.5 ms), to the nanosecond (deadlines are rounded down to whole nanoseconds).
    for (std::size_t i = 1; i < edges.size(); ++i) {
        EXPECT_GE(edges[i] - edges[i - 1], 2500us - 1us) << "pulse " << i;
    }
}

TEST(GpioTrigger, ActiveLowOutputRestsHighAndPulsesLow) {
    auto s = fake_settings();
    s.trigger_active = GpioActiveLevel::low;
    Rig rig(s);
    ASSERT_TRUE(rig.trigger->open().ok());
    EXPECT_EQ(rig.gpio->default_value(trigger_line), 1);
    EXPECT_EQ(rig.gpio->level(trigger_line), 1);
    ASSERT_TRUE(rig.trigger->arm().ok());
    ASSERT_TRUE(rig.trigger->fire_once().ok());
    ASSERT_TRUE(wait_for([&] { return rig.gpio->widths_at(trigger_line, 0).size() == 1U; }));
    EXPECT_GE(rig.gpio->widths_at(trigger_line, 0).front(), 1ms);
    EXPECT_EQ(rig.gpio->edges_to(trigger_line, 1).size(), 1U);  // back to high, once
    rig.trigger->close();
    EXPECT_EQ(rig.gpio->level(trigger_line), 1);
}

TEST(GpioTrigger, ActiveLowInhibitIsAssertedWhenLow) {
    auto s = fake_settings();
    s.inhibit_active = GpioActiveLevel::low;
    Rig rig(s);
    rig.gpio->set_input(inhibit_line, 0);  // asserted
    ASSERT_TRUE(rig.trigger->open().ok());
    EXPECT_TRUE(rig.trigger->status().inhibited);
    ASSERT_TRUE(rig.trigger->arm().ok());
    EXPECT_EQ(rig.trigger->start(20.0).error().code, errc::inhibited);
    rig.gpio->set_input(inhibit_line, 1);  // clear
    ASSERT_TRUE(wait_for([&] { return !rig.trigger->status().inhibited; }));
    ASSERT_TRUE(rig.trigger->start(20.0).ok());
    ASSERT_TRUE(wait_for([&] { return rig.pulses_on_wire() >= 2U; }));
    rig.gpio->set_input(inhibit_line, 0);  // asserted again
    ASSERT_TRUE(wait_for([&] { return !rig.trigger->status().firing; }));
    EXPECT_TRUE(rig.trigger->status().inhibited);
}

TEST(GpioTrigger, InhibitEdgeStopsTheTrainAndClearingDoesNotRestartIt) {
    Rig rig;
    ASSERT_TRUE(rig.trigger->open().ok());
    ASSERT_TRUE(rig.trigger->arm().ok());
    ASSERT_TRUE(rig.trigger->start(100.0).ok());
    ASSERT_TRUE(wait_for([&] { return rig.pulses_on_wire() >= 3U; }));

    rig.set_inhibit(true);
    const std::size_t at_assert = rig.pulses_on_wire();
    ASSERT_TRUE(wait_for([&] { return !rig.trigger->status().firing; }));
    std::this_thread::sleep_for(50ms);  // five periods
    // At most the pulse whose inhibit check came just before the edge.
    EXPECT_LE(rig.pulses_on_wire(), at_assert + 1U);
    EXPECT_EQ(rig.gpio->level(trigger_line), 0);
    EXPECT_TRUE(rig.trigger->status().inhibited);

    // The daemon's event loop can watch the inhibit through inhibit_event_fd().
    pollfd p{rig.trigger->inhibit_event_fd(), POLLIN, 0};
    EXPECT_EQ(::poll(&p, 1, 1000), 1);

    const std::size_t before_clear = rig.pulses_on_wire();
    rig.set_inhibit(false);
    ASSERT_TRUE(wait_for([&] { return !rig.trigger->status().inhibited; }));
    std::this_thread::sleep_for(50ms);
    EXPECT_EQ(rig.pulses_on_wire(), before_clear);  // clearing does not restart the train
    EXPECT_FALSE(rig.trigger->status().firing);

    ASSERT_TRUE(rig.queue.run_until([&] { return rig.log.count(Kind::inhibit_cleared) == 1U; }));
    EXPECT_EQ(rig.log.count(Kind::inhibit_asserted), 1U);
    EXPECT_EQ(rig.log.count(Kind::train_stopped), 1U);
    for (const auto id : rig.log.threads) EXPECT_EQ(id, std::this_thread::get_id());
}

TEST(GpioTrigger, BriefInhibitPulseStillStopsTheTrain) {
    Rig rig;
    ASSERT_TRUE(rig.trigger->open().ok());
    ASSERT_TRUE(rig.trigger->arm().ok());
    ASSERT_TRUE(rig.trigger->start(100.0).ok());
    ASSERT_TRUE(wait_for([&] { return rig.pulses_on_wire() >= 2U; }));
    // Asserted and cleared again before the pulse thread can read the level: the queued
    // edge events still tell it.
    rig.set_inhibit(true);
    rig.set_inhibit(false);
    const std::size_t at_pulse = rig.pulses_on_wire();
    ASSERT_TRUE(wait_for([&] { return !rig.trigger->status().firing; }));
    std::this_thread::sleep_for(50ms);
    EXPECT_LE(rig.pulses_on_wire(), at_pulse + 1U);  // the one checked before the edge
    ASSERT_TRUE(rig.queue.run_until([&] { return rig.log.count(Kind::train_stopped) == 1U; }));
    EXPECT_EQ(rig.log.count(Kind::inhibit_asserted), 1U);
}

TEST(GpioTrigger, DisarmStopsTheTrainAndLeavesTheOutputInactive) {
    Rig rig;
    ASSERT_TRUE(rig.trigger->open().ok());
    ASSERT_TRUE(rig.trigger->arm().ok());
    ASSERT_TRUE(rig.trigger->start(100.0).ok());
    ASSERT_TRUE(wait_for([&] { return rig.pulses_on_wire() >= 3U; }));
    rig.trigger->disarm();
    // disarm() itself drives the output inactive, before it returns.
    EXPECT_EQ(rig.gpio->level(trigger_line), 0);
    const std::size_t at_disarm = rig.pulses_on_wire();
    std::this_thread::sleep_for(50ms);
    EXPECT_EQ(rig.pulses_on_wire(), at_disarm);
    EXPECT_EQ(rig.gpio->level(trigger_line), 0);
    EXPECT_EQ(rig.trigger->status().state, DeviceState::inactive);
    EXPECT_FALSE(rig.trigger->status().firing);
}

TEST(GpioTrigger, CloseAndDestructionLeaveTheOutputInactiveAndReleased) {
    Rig rig;
    ASSERT_TRUE(rig.trigger->open().ok());
    ASSERT_TRUE(rig.trigger->arm().ok());
    ASSERT_TRUE(rig.trigger->start(100.0).ok());
    ASSERT_TRUE(wait_for([&] { return rig.pulses_on_wire() >= 2U; }));
    rig.trigger->close();
    EXPECT_EQ(rig.gpio->level(trigger_line), 0);
    EXPECT_FALSE(rig.gpio->requested(trigger_line));
    EXPECT_FALSE(rig.gpio->requested(inhibit_line));
    EXPECT_FALSE(rig.gpio->chip_open());
    EXPECT_EQ(rig.trigger->status().state, DeviceState::unconfigured);

    // Reopened and destroyed in the middle of a train (many short pulses, so that the
    // destruction likely lands inside one).
    ASSERT_TRUE(rig.trigger->open().ok());
    ASSERT_TRUE(rig.trigger->arm().ok());
    ASSERT_TRUE(rig.trigger->start(100.0).ok());
    ASSERT_TRUE(wait_for([&] { return rig.pulses_on_wire() >= 4U; }));
    rig.trigger.reset();
    EXPECT_EQ(rig.gpio->level(trigger_line), 0);
    EXPECT_FALSE(rig.gpio->requested(trigger_line));
    EXPECT_FALSE(rig.gpio->chip_open());
    const auto changes = rig.gpio->changes(trigger_line);
    ASSERT_FALSE(changes.empty());
    EXPECT_EQ(changes.back().level, 0);  // the last level the wire saw
}

TEST(GpioTrigger, OutputWriteFailureEntersTheErrorStateAndRecovers) {
    Rig rig;
    ASSERT_TRUE(rig.trigger->open().ok());
    ASSERT_TRUE(rig.trigger->arm().ok());
    ASSERT_TRUE(rig.trigger->start(100.0).ok());
    ASSERT_TRUE(wait_for([&] { return rig.pulses_on_wire() >= 2U; }));
    rig.gpio->fail_set_value(EIO);
    ASSERT_TRUE(wait_for([&] { return rig.trigger->status().state == DeviceState::error; }));
    const std::size_t at_fault = rig.pulses_on_wire();
    const TriggerStatus st = rig.trigger->status();
    EXPECT_FALSE(st.firing);
    EXPECT_FALSE(st.armed);
    ASSERT_TRUE(st.fault.has_value());
    EXPECT_EQ(&st.fault->code.category(), &gpio_category());
    EXPECT_EQ(st.fault->code, std::errc::io_error);
    EXPECT_NE(st.fault->message.find("gpiochip7"), std::string::npos) << st.fault->message;
    EXPECT_NE(st.fault->message.find("line 3"), std::string::npos) << st.fault->message;

    // The two events are posted one after the other (fault, then train_stopped): wait
    // for both, not only the first.
    ASSERT_TRUE(rig.queue.run_until([&] {
        return rig.log.count(Kind::fault) >= 1U && rig.log.count(Kind::train_stopped) >= 1U;
    }));
    EXPECT_EQ(rig.log.count(Kind::fault), 1U);
    EXPECT_EQ(rig.log.error_of(Kind::fault).code, std::errc::io_error);
    EXPECT_EQ(rig.log.count(Kind::train_stopped), 1U);

    EXPECT_EQ(rig.trigger->arm().error().code, errc::faulted);
    EXPECT_EQ(rig.trigger->start(10.0).error().code, errc::faulted);
    EXPECT_EQ(rig.trigger->fire_once().error().code, errc::faulted);
    EXPECT_FALSE(rig.trigger->recover().ok());  // the line still fails
    EXPECT_EQ(rig.trigger->status().state, DeviceState::error);

    std::this_thread::sleep_for(30ms);
    EXPECT_EQ(rig.pulses_on_wire(), at_fault);
    rig.gpio->fail_set_value(0);
    ASSERT_TRUE(rig.trigger->recover().ok());
    EXPECT_EQ(rig.trigger->status().state, DeviceState::inactive);
    EXPECT_FALSE(rig.trigger->status().fault.has_value());
    EXPECT_EQ(rig.gpio->level(trigger_line), 0);
    ASSERT_TRUE(rig.trigger->arm().ok());
    ASSERT_TRUE(rig.trigger->fire_once().ok());
    EXPECT_TRUE(wait_for([&] { return rig.pulses_on_wire() == at_fault + 1U; }));
}

TEST(GpioTrigger, InhibitReadFailureWhileIdleEntersTheErrorState) {
    Rig rig;
    ASSERT_TRUE(rig.trigger->open().ok());
    ASSERT_TRUE(rig.trigger->arm().ok());
    rig.gpio->fail_get_value(ENODEV);  // e.g. a USB GPIO expander unplugged
    ASSERT_TRUE(wait_for([&] { return rig.trigger->status().state == DeviceState::error; }));
    const auto fault = rig.trigger->status().fault;
    ASSERT_TRUE(fault.has_value());
    EXPECT_EQ(fault->code, std::errc::no_such_device);
    EXPECT_NE(fault->message.find("inhibit"), std::string::npos) << fault->message;
    EXPECT_NE(fault->message.find("line 4"), std::string::npos) << fault->message;
    EXPECT_EQ(rig.pulses_on_wire(), 0U);
    rig.gpio->fail_get_value(0);
    EXPECT_TRUE(rig.trigger->recover().ok());
}

TEST(GpioTrigger, OpenErrorsNameTheChipAndTheLine) {
    {
        Rig rig;
        rig.gpio->fail_open(ENOENT);
        const Status st = rig.trigger->open();
        ASSERT_FALSE(st.ok());
        EXPECT_EQ(st.error().code, std::errc::no_such_file_or_directory);
        EXPECT_NE(st.error().message.find("gpiochip7"), std::string::npos) << st.error().message;
        EXPECT_EQ(rig.trigger->status().state, DeviceState::unconfigured);
    }
    {
        // A second trigger on the same lines finds them busy.
        Rig rig;
        ASSERT_TRUE(rig.trigger->open().ok());
        GpioTrigger other(fake_settings(), run_inline(), testing::make_fake_backend(rig.gpio));
        const Status st = other.open();
        ASSERT_FALSE(st.ok());
        EXPECT_EQ(st.error().code, std::errc::device_or_resource_busy);
        EXPECT_NE(st.error().message.find("trigger output"), std::string::npos)
            << st.error().message;
        EXPECT_NE(st.error().message.find("line 3"), std::string::npos) << st.error().message;
        EXPECT_EQ(other.status().state, DeviceState::unconfigured);
        EXPECT_TRUE(rig.gpio->requested(trigger_line));  // the first one still holds it
    }
    {
        auto s = fake_settings();
        s.inhibit_line = 99;  // beyond the fake chip's 32 lines
        Rig rig(s);
        const Status st = rig.trigger->open();
        ASSERT_FALSE(st.ok());
        EXPECT_NE(st.error().message.find("inhibit input"), std::string::npos)
            << st.error().message;
        EXPECT_FALSE(rig.gpio->requested(trigger_line));  // the output was given back
        EXPECT_FALSE(rig.gpio->chip_open());
    }
}

TEST(GpioTrigger, ErrorsDescribeThemselvesInTheGpioCategory) {
    const Error e{make_gpio_error_code(EBUSY), "gpiochip0 line 17: cannot request it"};
    EXPECT_EQ(std::string(e.code.category().name()), "lidar.gpio");
    EXPECT_EQ(e.code, std::errc::device_or_resource_busy);
    EXPECT_NE(e.describe().find("gpiochip0 line 17"), std::string::npos);
}

}  // namespace
}  // namespace lidar::drivers
