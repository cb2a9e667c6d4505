// SimTrigger: the safety contract of trigger.hpp, tested on the pulse engine that the GPIO
// driver shares. The simulated output line counts every pulse and, at the instant of each
// one, whether the inhibit input was asserted, so "no pulse while inhibited" is checked
// where it matters: on the wire. Timing bounds are loose (trigger_test_support.hpp).
#include <gtest/gtest.h>
#include <poll.h>

#include <atomic>
#include <limits>
#include <lidar/drivers/sim/trigger.hpp>
#include <memory>
#include <random>
#include <stdexcept>
#include <string>
#include <thread>

#include "gpio/trigger_test_support.hpp"

namespace lidar::drivers {
namespace {

using namespace std::chrono_literals;
using testing::EventLog;
using testing::QueuedPost;
using testing::wait_for;
using Kind = TriggerEvent::Kind;
using sim::SimTrigger;
using sim::SimTriggerFault;
using sim::SimTriggerSettings;

SimTriggerSettings sim_settings(double time_scale = 1.0) {
    SimTriggerSettings s;
    s.name = "sim trigger";
    s.pulse_width_s = 10e-6;
    s.max_rate_hz = 100.0;
    s.time_scale = time_scale;
    return s;
}

struct Rig {
    explicit Rig(SimTriggerSettings settings = sim_settings())
        : trigger(std::make_unique<SimTrigger>(std::move(settings), queue.post())) {
        trigger->set_listener(log.listener());
    }
    void open_and_arm() {
        ASSERT_TRUE(trigger->open().ok());
        ASSERT_TRUE(trigger->arm().ok());
    }
    QueuedPost queue;
    EventLog log;
    std::unique_ptr<SimTrigger> trigger;
};

void expect_invalid(const SimTriggerSettings& s, const std::string& field) {
    try {
        s.validate();
        ADD_FAILURE() << "accepted settings with a bad " << field;
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
    EXPECT_THROW(SimTrigger(s, run_inline()), std::invalid_argument);
}

TEST(SimTriggerSettings, BadSettingsThrowNamingTheField) {
    EXPECT_NO_THROW(sim_settings().validate());
    auto s = sim_settings();
    s.name = "";
    expect_invalid(s, "name");
    s = sim_settings();
    s.time_scale = 0.0;
    expect_invalid(s, "time_scale");
    s = sim_settings();
    s.time_scale = std::numeric_limits<double>::infinity();
    expect_invalid(s, "time_scale");
    s = sim_settings();
    s.pulse_width_s = 0.0;
    expect_invalid(s, "pulse_width_s");
    s = sim_settings();
    s.max_rate_hz = -1.0;
    expect_invalid(s, "max_rate_hz");
}

TEST(SimTrigger, NoPulseUnlessArmed) {
    Rig rig(sim_settings(100.0));
    EXPECT_EQ(rig.trigger->arm().error().code, errc::not_open);
    EXPECT_EQ(rig.trigger->start(50.0).error().code, errc::not_open);
    ASSERT_TRUE(rig.trigger->open().ok());
    EXPECT_EQ(rig.trigger->start(50.0).error().code, errc::not_armed);
    EXPECT_EQ(rig.trigger->fire_once().error().code, errc::not_armed);
    std::this_thread::sleep_for(30ms);
    EXPECT_EQ(rig.trigger->pulses_emitted(), 0U);

    ASSERT_TRUE(rig.trigger->arm().ok());
    ASSERT_TRUE(rig.trigger->start(50.0).ok());
    ASSERT_TRUE(wait_for([&] { return rig.trigger->pulses_emitted() >= 10U; }));
    rig.trigger->disarm();
    EXPECT_FALSE(rig.trigger->output_active());  // disarm() drives the output inactive itself
    const std::uint64_t at_disarm = rig.trigger->pulses_emitted();
    std::this_thread::sleep_for(30ms);  // 150 periods at 50 Hz x 100
    EXPECT_EQ(rig.trigger->pulses_emitted(), at_disarm);
    EXPECT_EQ(rig.trigger->start(50.0).error().code, errc::not_armed);
    EXPECT_EQ(rig.trigger->status().state, DeviceState::inactive);
}

TEST(SimTrigger, FireOnceEmitsOnePulse) {
    Rig rig;
    rig.open_and_arm();
    ASSERT_TRUE(rig.trigger->fire_once().ok());
    ASSERT_TRUE(wait_for([&] { return rig.trigger->status().pulses == 1U; }));
    std::this_thread::sleep_for(20ms);
    EXPECT_EQ(rig.trigger->pulses_emitted(), 1U);
    EXPECT_FALSE(rig.trigger->output_active());
    ASSERT_TRUE(rig.trigger->start(10.0).ok());
    EXPECT_EQ(rig.trigger->fire_once().error().code, errc::busy);
}

TEST(SimTrigger, RateOutOfRangeIsAnInvalidArgument) {
    Rig rig;
    rig.open_and_arm();
    EXPECT_EQ(rig.trigger->start(0.0).error().code, errc::invalid_argument);
    EXPECT_EQ(rig.trigger->start(1000.0).error().code, errc::invalid_argument);
    EXPECT_FALSE(rig.trigger->status().firing);
    EXPECT_EQ(rig.trigger->pulses_emitted(), 0U);
}

// Vanishing, negative and non-finite rates are refused before anything fires: the period
// of 1e-300 Hz once overflowed the clock and fired as fast as the thread could run.
TEST(SimTrigger, RatesOutsideTheAcceptedRangeFireNothing) {
    Rig rig;
    rig.open_and_arm();
    for (const double rate : {1e-300, 2e-11, 1e-4, 0.0, -0.0, -1.0, 1e308, 1e9,
                              std::numeric_limits<double>::quiet_NaN(),
                              std::numeric_limits<double>::infinity(),
                              -std::numeric_limits<double>::infinity(),
                              std::numeric_limits<double>::denorm_min()}) {
        SCOPED_TRACE("rate_hz " + std::to_string(rate));
        const Status st = rig.trigger->start(rate);
        ASSERT_FALSE(st.ok());
        EXPECT_EQ(st.error().code, errc::invalid_argument);
        EXPECT_NE(st.error().message.find("rate_hz"), std::string::npos) << st.error().message;
    }
    std::this_thread::sleep_for(50ms);
    EXPECT_FALSE(rig.trigger->status().firing);
    EXPECT_EQ(rig.trigger->pulses_emitted(), 0U);
}

// The slowest accepted rate fires its first pulse, then waits its (long) period.
TEST(SimTrigger, SlowestAcceptedRateFiresOncePerPeriod) {
    Rig rig;
    rig.open_and_arm();
    ASSERT_TRUE(rig.trigger->start(kMinTriggerRateHz).ok());
    std::this_thread::sleep_for(200ms);
    EXPECT_TRUE(rig.trigger->status().firing);
    EXPECT_LE(rig.trigger->pulses_emitted(), 1U);
    rig.trigger->stop();
}

// The simulated output line measures every interval between pulses: at the maximum rate,
// and across trains stopped and started again at once, none is shorter than one period.
TEST(SimTrigger, NoPulseFollowsSoonerThanThePeriodOfTheMaximumRate) {
    Rig rig(sim_settings(20.0));  // max 100 Hz device time, 2000 Hz real
    rig.open_and_arm();
    ASSERT_TRUE(rig.trigger->start(100.0).ok());
    std::this_thread::sleep_for(150ms);
    for (int i = 0; i < 20; ++i) {
        rig.trigger->stop();
        ASSERT_TRUE(rig.trigger->start(i % 2 == 0 ? 100.0 : 57.0).ok());
        std::this_thread::sleep_for(3ms);
    }
    rig.trigger->stop();
    EXPECT_GT(rig.trigger->pulses_emitted(), 50U);
    EXPECT_EQ(rig.trigger->pulses_above_max_rate(), 0U);
    EXPECT_GE(rig.trigger->shortest_pulse_interval_s(), 0.99 / 100.0);
}

TEST(SimTrigger, StartWhileInhibitedIsRefused) {
    Rig rig;
    rig.trigger->set_inhibit(true);
    rig.open_and_arm();
    EXPECT_TRUE(rig.trigger->status().inhibited);
    const Status st = rig.trigger->start(50.0);
    ASSERT_FALSE(st.ok());
    EXPECT_EQ(st.error().code, errc::inhibited);
    EXPECT_NE(st.error().message.find("inhibit"), std::string::npos);
    EXPECT_EQ(rig.trigger->fire_once().error().code, errc::inhibited);
    std::this_thread::sleep_for(30ms);
    EXPECT_EQ(rig.trigger->pulses_emitted(), 0U);
    EXPECT_FALSE(rig.trigger->status().firing);
}

TEST(SimTrigger, InhibitStopsTheTrainAtOnceAndClearingDoesNotRestartIt) {
    Rig rig(sim_settings(100.0));  // 100 Hz x 100: a 100 us period in real time
    rig.open_and_arm();
    ASSERT_TRUE(rig.trigger->start(100.0).ok());
    ASSERT_TRUE(wait_for([&] { return rig.trigger->pulses_emitted() >= 50U; }));

    rig.trigger->set_inhibit(true);
    // Stopped when set_inhibit(true) returns, and not one more pulse after it.
    const std::uint64_t at_assert = rig.trigger->pulses_emitted();
    EXPECT_FALSE(rig.trigger->status().firing);
    std::this_thread::sleep_for(20ms);  // 200 periods
    EXPECT_EQ(rig.trigger->pulses_emitted(), at_assert);
    EXPECT_FALSE(rig.trigger->output_active());
    EXPECT_TRUE(rig.trigger->status().inhibited);

    rig.trigger->set_inhibit(false);
    ASSERT_TRUE(wait_for([&] { return !rig.trigger->status().inhibited; }));
    std::this_thread::sleep_for(20ms);
    EXPECT_EQ(rig.trigger->pulses_emitted(), at_assert);  // not restarted
    EXPECT_FALSE(rig.trigger->status().firing);
    EXPECT_EQ(rig.trigger->pulses_while_inhibited(), 0U);

    ASSERT_TRUE(rig.queue.run_until([&] { return rig.log.count(Kind::inhibit_cleared) == 1U; }));
    EXPECT_EQ(rig.log.count(Kind::inhibit_asserted), 1U);
    ASSERT_EQ(rig.log.count(Kind::train_stopped), 1U);
    EXPECT_EQ(rig.log.error_of(Kind::train_stopped).code, errc::inhibited);
    for (const auto id : rig.log.threads) EXPECT_EQ(id, std::this_thread::get_id());

    // The event loop's view: the notification fd is readable after the changes.
    pollfd p{rig.trigger->inhibit_event_fd(), POLLIN, 0};
    EXPECT_EQ(::poll(&p, 1, 1000), 1);

    ASSERT_TRUE(rig.trigger->start(100.0).ok());  // only start() starts it again
    EXPECT_TRUE(wait_for([&] { return rig.trigger->pulses_emitted() > at_assert; }));
}

TEST(SimTrigger, BriefInhibitPulseStillStopsTheTrain) {
    Rig rig(sim_settings(100.0));
    rig.open_and_arm();
    ASSERT_TRUE(rig.trigger->start(100.0).ok());
    ASSERT_TRUE(wait_for([&] { return rig.trigger->pulses_emitted() >= 5U; }));
    rig.trigger->set_inhibit(true);
    rig.trigger->set_inhibit(false);  // far shorter than a period
    const std::uint64_t after = rig.trigger->pulses_emitted();
    std::this_thread::sleep_for(20ms);
    EXPECT_EQ(rig.trigger->pulses_emitted(), after);
    EXPECT_FALSE(rig.trigger->status().firing);
    EXPECT_FALSE(rig.trigger->status().inhibited);
}

// Many seeded random schedules of inhibit assert/clear, start, stop and single pulses at a
// high time scale (100 Hz x 100 = a pulse every 100 us of real time): no pulse may leave
// while the inhibit input is asserted, none after it asserted until start() or
// fire_once() is called again, and start()/fire_once() must be refused while it is.
TEST(SimTriggerSafety, NoPulseWhileInhibitedOverRandomSchedules) {
    std::uint64_t total_pulses = 0;
    for (std::uint32_t seed = 1; seed <= 20; ++seed) {
        SCOPED_TRACE("seed " + std::to_string(seed));
        std::mt19937 random(seed);
        std::uniform_int_distribution<int> action(0, 5);
        std::uniform_int_distribution<int> pause_us(0, 2000);
        std::uniform_real_distribution<double> rate(10.0, 100.0);

        Rig rig(sim_settings(100.0));
        rig.open_and_arm();
        bool inhibited = false;
        bool may_pulse = false;  // a start() or fire_once() since the last inhibit
        std::uint64_t frozen = 0;
        for (int step = 0; step < 30; ++step) {
            switch (action(random)) {
                case 0:
                case 1:
                    rig.trigger->set_inhibit(true);
                    inhibited = true;
                    may_pulse = false;
                    frozen = rig.trigger->pulses_emitted();
                    break;
                case 2:
                    rig.trigger->set_inhibit(false);
                    inhibited = false;
                    break;
                case 3:
                case 4: {
                    const Status st = rig.trigger->start(rate(random));
                    if (inhibited) {
                        ASSERT_FALSE(st.ok());
                        EXPECT_EQ(st.error().code, errc::inhibited);
                    } else {
                        ASSERT_TRUE(st.ok()) << st.error().describe();
                        may_pulse = true;
                    }
                    break;
                }
                default:
                    if (inhibited) {
                        EXPECT_EQ(rig.trigger->fire_once().error().code, errc::inhibited);
                    } else {
                        rig.trigger->stop();
                    }
                    break;
            }
            std::this_thread::sleep_for(std::chrono::microseconds(pause_us(random)));
            if (inhibited || !may_pulse) {
                EXPECT_EQ(rig.trigger->pulses_emitted(), frozen) << "step " << step;
            }
            if (!may_pulse) frozen = rig.trigger->pulses_emitted();
        }
        rig.trigger->set_inhibit(true);
        const std::uint64_t last = rig.trigger->pulses_emitted();
        ASSERT_TRUE(wait_for([&] { return !rig.trigger->status().firing; }));
        std::this_thread::sleep_for(5ms);
        EXPECT_EQ(rig.trigger->pulses_emitted(), last);
        EXPECT_EQ(rig.trigger->pulses_while_inhibited(), 0U);
        total_pulses += rig.trigger->pulses_emitted();
    }
    // The schedules did fire (otherwise the test would prove nothing).
    EXPECT_GT(total_pulses, 100U);
}

TEST(SimTrigger, PulseCountFollowsRateTimesDuration) {
    for (const double time_scale : {1.0, 20.0}) {
        SCOPED_TRACE("time_scale " + std::to_string(time_scale));
        Rig rig(sim_settings(time_scale));
        rig.open_and_arm();
        const double rate_hz = 50.0;
        const double t0 = rig.trigger->simulated_time_s();
        ASSERT_TRUE(rig.trigger->start(rate_hz).ok());
        std::this_thread::sleep_for(400ms);
        rig.trigger->stop();
        const double t1 = rig.trigger->simulated_time_s();
        std::this_thread::sleep_for(5ms);
        const auto pulses = static_cast<double>(rig.trigger->pulses_emitted());
        const double expected = rate_hz * (t1 - t0);  // 20 or 400 pulses
        // Upper bound exact (pulses are never closer than one period; +1 for the pulse at
        // t0; 1e-6 relative for the nanosecond rounding of deadlines). Lower bound loose: a
        // loaded machine may skip slots, but not more than half of them.
        EXPECT_LE(pulses, expected * (1.0 + 1e-6) + 1.0);
        EXPECT_GE(pulses, 0.5 * expected);
        EXPECT_EQ(rig.trigger->status().pulses, rig.trigger->pulses_emitted());
    }
}

TEST(SimTrigger, SimulatedClockRunsAtTheTimeScale) {
    Rig rig(sim_settings(100.0));
    const auto clock = rig.trigger->simulated_clock();
    const auto real0 = std::chrono::steady_clock::now();
    const double sim0 = clock();
    std::this_thread::sleep_for(20ms);
    const double sim1 = rig.trigger->simulated_time_s();
    const auto real1 = std::chrono::steady_clock::now();
    EXPECT_GE(sim1 - sim0, 100.0 * 0.020);
    EXPECT_LE(sim1 - sim0, 100.0 * std::chrono::duration<double>(real1 - real0).count());
}

TEST(SimTrigger, PulseCounterIsReadableFromAnotherThreadAndOutlivesTheTrigger) {
    Rig rig(sim_settings(50.0));
    rig.open_and_arm();
    const auto counter = rig.trigger->pulse_counter();
    std::atomic<bool> done{false};
    std::atomic<bool> monotonic{true};
    std::thread digitizer([&] {
        std::uint64_t previous = 0;
        while (!done) {
            const std::uint64_t now = counter();
            if (now < previous) monotonic = false;
            previous = now;
            std::this_thread::sleep_for(100us);
        }
    });
    ASSERT_TRUE(rig.trigger->start(100.0).ok());
    EXPECT_TRUE(wait_for([&] { return counter() >= 100U; }));
    done = true;
    digitizer.join();
    EXPECT_TRUE(monotonic);
    rig.trigger.reset();  // destroyed mid-train
    const std::uint64_t last = counter();
    std::this_thread::sleep_for(10ms);
    EXPECT_EQ(counter(), last);
}

TEST(SimTrigger, CloseLeavesTheOutputInactiveAndCanReopen) {
    Rig rig(sim_settings(100.0));
    rig.open_and_arm();
    ASSERT_TRUE(rig.trigger->start(100.0).ok());
    ASSERT_TRUE(wait_for([&] { return rig.trigger->pulses_emitted() >= 20U; }));
    rig.trigger->close();
    EXPECT_FALSE(rig.trigger->output_active());
    EXPECT_EQ(rig.trigger->status().state, DeviceState::unconfigured);
    const std::uint64_t at_close = rig.trigger->pulses_emitted();
    std::this_thread::sleep_for(10ms);
    EXPECT_EQ(rig.trigger->pulses_emitted(), at_close);
    EXPECT_EQ(rig.trigger->start(10.0).error().code, errc::not_open);
    ASSERT_TRUE(rig.trigger->open().ok());
    EXPECT_EQ(rig.trigger->status().pulses, 0U);  // since open()
    EXPECT_EQ(rig.trigger->status().state, DeviceState::inactive);
}

struct FaultCase {
    const char* name;
    SimTriggerFault fault;
    std::error_code code;
    const char* words;  // expected in the message
};

class SimTriggerFaults : public ::testing::TestWithParam<FaultCase> {};

TEST_P(SimTriggerFaults, EndInTheErrorStateWithoutPulsesAndRecoverOnceCleared) {
    const FaultCase& c = GetParam();
    for (const bool during_train : {true, false}) {
        SCOPED_TRACE(during_train ? "during a train" : "while idle");
        Rig rig(sim_settings(20.0));
        rig.open_and_arm();
        if (during_train) {
            ASSERT_TRUE(rig.trigger->start(100.0).ok());
            ASSERT_TRUE(wait_for([&] { return rig.trigger->pulses_emitted() >= 10U; }));
        }
        rig.trigger->inject_fault(c.fault);
        ASSERT_TRUE(wait_for([&] { return rig.trigger->status().state == DeviceState::error; }));
        const std::uint64_t at_fault = rig.trigger->pulses_emitted();
        const TriggerStatus st = rig.trigger->status();
        EXPECT_FALSE(st.firing);
        EXPECT_FALSE(st.armed);
        ASSERT_TRUE(st.fault.has_value());
        EXPECT_EQ(st.fault->code, c.code);
        EXPECT_NE(st.fault->message.find(c.words), std::string::npos) << st.fault->message;
        EXPECT_FALSE(rig.trigger->output_active());

        // Delivered through Post, on the thread that runs the queue.
        ASSERT_TRUE(rig.queue.run_until([&] { return rig.log.count(Kind::fault) == 1U; }));
        EXPECT_EQ(rig.log.error_of(Kind::fault).code, c.code);
        EXPECT_EQ(rig.log.count(Kind::train_stopped), during_train ? 1U : 0U);

        EXPECT_EQ(rig.trigger->start(50.0).error().code, errc::faulted);
        EXPECT_EQ(rig.trigger->fire_once().error().code, errc::faulted);
        EXPECT_EQ(rig.trigger->arm().error().code, errc::faulted);
        EXPECT_FALSE(rig.trigger->recover().ok());  // not cleared yet
        std::this_thread::sleep_for(20ms);
        EXPECT_EQ(rig.trigger->pulses_emitted(), at_fault);
        EXPECT_EQ(rig.trigger->status().state, DeviceState::error);

        rig.trigger->clear_fault();
        ASSERT_TRUE(rig.trigger->recover().ok());
        EXPECT_EQ(rig.trigger->status().state, DeviceState::inactive);
        EXPECT_FALSE(rig.trigger->status().fault.has_value());
        ASSERT_TRUE(rig.trigger->arm().ok());
        ASSERT_TRUE(rig.trigger->fire_once().ok());
        EXPECT_TRUE(wait_for([&] { return rig.trigger->pulses_emitted() == at_fault + 1U; }));
        EXPECT_EQ(rig.trigger->pulses_while_inhibited(), 0U);
    }
}

INSTANTIATE_TEST_SUITE_P(
    SimTriggerFaultKinds, SimTriggerFaults,
    ::testing::Values(FaultCase{"inhibit_read_error", SimTriggerFault::inhibit_read_error,
                                std::make_error_code(std::errc::io_error),
                                "inhibit input: read failed"},
                      FaultCase{"stuck_inhibit_asserted", SimTriggerFault::stuck_inhibit_asserted,
                                make_error_code(errc::device_alarm), "stuck asserted"},
                      FaultCase{"output_write_error", SimTriggerFault::output_write_error,
                                std::make_error_code(std::errc::io_error),
                                "trigger output: write failed"}),
    [](const ::testing::TestParamInfo<FaultCase>& param) { return std::string(param.param.name); });

}  // namespace
}  // namespace lidar::drivers
