// SimClock and the simulated drivers that share one: the stage mechanism's kinematics,
// the trigger's pulse timing and the digitizer's acquisition timing all run in device
// time, so a scaled clock speeds up all three alike. Assertions are on device time (exact
// properties of the simulation: durations and positions that the clock itself stamps);
// wall-clock waits are only deadlines far above the expected time, as the machine is
// shared and loaded.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <future>
#include <lidar/drivers/sim/clock.hpp>
#include <lidar/drivers/sim/digitizer.hpp>
#include <lidar/drivers/sim/stage.hpp>
#include <lidar/drivers/sim/trigger.hpp>
#include <lidar/drivers/stage.hpp>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>

#include "support/completion.hpp"

namespace lidar::drivers::sim {
namespace {

using namespace std::chrono_literals;
using Seconds = std::chrono::duration<double>;

double device_s(SimClock::duration d) {
    return Seconds(d).count();
}

// Polls pred() every millisecond until it holds or `timeout` (real time) passes.
bool wait_for(const std::function<bool()>& pred, std::chrono::milliseconds timeout = 20s) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (!pred()) {
        if (std::chrono::steady_clock::now() > deadline) return pred();
        std::this_thread::sleep_for(1ms);
    }
    return true;
}

TEST(SimClock, TimeScaleOutsideItsRangeIsRefusedByName) {
    for (const double bad : {0.0, -1.0, 1e-4, 2e4, std::numeric_limits<double>::quiet_NaN(),
                             std::numeric_limits<double>::infinity()}) {
        SCOPED_TRACE(bad);
        try {
            SimClock c(bad);
            ADD_FAILURE() << "accepted time_scale " << bad;
        } catch (const std::invalid_argument& e) {
            EXPECT_NE(std::string(e.what()).find("time_scale"), std::string::npos) << e.what();
        }
    }
    EXPECT_NO_THROW((void)SimClock(SimClock::kMinTimeScale));
    EXPECT_NO_THROW((void)SimClock(SimClock::kMaxTimeScale));
}

TEST(SimClock, RealTimeClockReadsTheSteadyClock) {
    const auto clock = SimClock::real_time();
    EXPECT_EQ(clock->time_scale(), 1.0);
    const auto before = std::chrono::steady_clock::now();
    const auto now = clock->now();
    const auto after = std::chrono::steady_clock::now();
    EXPECT_LE(before, now);
    EXPECT_LE(now, after);
}

TEST(SimClock, DeviceTimeRunsAtTheScaleAndMapsBackToRealTime) {
    const SimClock clock(20.0);
    // Durations: exact up to the nanosecond.
    EXPECT_EQ(clock.to_real(SimClock::duration(1s)), SimClock::duration(50ms));
    EXPECT_EQ(clock.from_real(SimClock::duration(50ms)), SimClock::duration(1s));
    // Time points: the epoch is the same instant on both time lines.
    EXPECT_EQ(clock.from_real(clock.epoch()), clock.epoch());
    const auto real = clock.epoch() + 123ms;
    EXPECT_EQ(clock.from_real(real), clock.epoch() + 20 * 123ms);
    EXPECT_EQ(clock.to_real(clock.from_real(real)), real);

    const auto real0 = std::chrono::steady_clock::now();
    const double s0 = clock.seconds();
    std::this_thread::sleep_for(10ms);
    const double s1 = clock.seconds();
    const auto real1 = std::chrono::steady_clock::now();
    EXPECT_GE(s1 - s0, 20.0 * 0.010);
    EXPECT_LE(s1 - s0, 20.0 * Seconds(real1 - real0).count());
}

TEST(SimClock, ScaledDurationsSaturateInsteadOfOverflowing) {
    const SimClock fast(SimClock::kMaxTimeScale);
    const auto huge = SimClock::duration(std::numeric_limits<SimClock::duration::rep>::max() / 2);
    EXPECT_GT(fast.from_real(huge), SimClock::duration::zero());
    EXPECT_LT(fast.from_real(-huge), SimClock::duration::zero());
    const SimClock slow(SimClock::kMinTimeScale);
    EXPECT_GT(slow.to_real(huge), SimClock::duration::zero());
}

// --- the stage mechanism ----------------------------------------------------------------

// The trapezoidal profile of a 5000 um move at 5000 um/s and 50 000 um/s^2: 0.1 s of
// acceleration over 250 um, 0.9 s at speed, 0.1 s of braking; 1.1 s in all. The
// mechanism's integrator (0.25 ms steps, braking on the stopping-distance law) follows it
// within 1 um and ends 5 ms sooner.
constexpr double kDistanceUm = 5000.0;
constexpr double kSpeedUmS = 5000.0;
constexpr double kAccelUmS2 = 50000.0;
constexpr double kMoveS = kDistanceUm / kSpeedUmS + kSpeedUmS / kAccelUmS2;

double trapezoid_um(double t) {
    const double ramp_s = kSpeedUmS / kAccelUmS2;
    if (t <= 0.0) return 0.0;
    if (t < ramp_s) return 0.5 * kAccelUmS2 * t * t;
    if (t < kMoveS - ramp_s) return 0.5 * kSpeedUmS * ramp_s + kSpeedUmS * (t - ramp_s);
    if (t < kMoveS) return kDistanceUm - 0.5 * kAccelUmS2 * (kMoveS - t) * (kMoveS - t);
    return kDistanceUm;
}

SimAxisSettings move_settings() {
    SimAxisSettings s;
    s.velocity_um_s = kSpeedUmS;
    s.accel_um_s2 = kAccelUmS2;
    s.start_position_um = 0.0;
    return s;
}

struct TimedMove {
    SimClock::time_point commanded_after;   // device time, just before the command
    SimClock::time_point commanded_before;  // device time, just after it
    std::chrono::steady_clock::time_point real_commanded_after;
    std::chrono::steady_clock::time_point real_commanded_before;
};

// Commands the move and checks, sample by sample, that the carriage follows the
// trapezoid in device time: each sample is bracketed by two readings of the clock, and the
// integrator advances to an instant between them.
TimedMove move_and_follow(SimStageMechanism& m, int* samples) {
    const SimClock& clock = *m.clock();
    TimedMove t;
    t.real_commanded_after = std::chrono::steady_clock::now();
    t.commanded_after = clock.from_real(t.real_commanded_after);
    m.command_move(kDistanceUm);
    t.real_commanded_before = std::chrono::steady_clock::now();
    t.commanded_before = clock.from_real(t.real_commanded_before);
    *samples = 0;
    const auto deadline = std::chrono::steady_clock::now() + 30s;
    while (std::chrono::steady_clock::now() < deadline) {
        const SimClock::time_point a = clock.now();
        const double p = m.physical_position_um();
        const SimClock::time_point b = clock.now();
        // Monotonic profile: the position lies between the profile's values at the
        // earliest and the latest device time the sample can stand for.
        const double lo = trapezoid_um(device_s(a - t.commanded_before)) - 2.0;
        const double hi = trapezoid_um(device_s(b - t.commanded_after)) + 2.0;
        EXPECT_GE(p, lo) << "at " << device_s(a - t.commanded_after) << " s device time";
        EXPECT_LE(p, hi) << "at " << device_s(b - t.commanded_after) << " s device time";
        ++*samples;
        if (!m.state().busy) break;
        std::this_thread::sleep_for(1ms);
    }
    return t;
}

TEST(SimStageMechanismClock, AMoveAtTimeScale20TakesATwentiethOfTheRealTime) {
    auto clock = std::make_shared<const SimClock>(20.0);
    SimStageMechanism fast(move_settings(), clock);
    ASSERT_EQ(fast.clock(), clock);
    int samples = 0;
    const TimedMove t = move_and_follow(fast, &samples);
    ASSERT_FALSE(fast.state().busy) << "the move did not end";
    EXPECT_GE(samples, 2);
    EXPECT_DOUBLE_EQ(fast.physical_position_um(), kDistanceUm);

    // The instant of rest is computed by the mechanism, not observed by the test: in device
    // time the move lasts what the kinematics say, in real time a twentieth of it.
    const auto stop_real = fast.last_stop_time();
    const auto stop_device = clock->from_real(stop_real);
    const double lasted_device_s = device_s(stop_device - t.commanded_after);
    EXPECT_GE(lasted_device_s, kMoveS - 0.010);
    EXPECT_LE(device_s(stop_device - t.commanded_before), kMoveS + 0.002);
    const double lasted_real_s = Seconds(stop_real - t.real_commanded_after).count();
    EXPECT_GE(lasted_real_s, (kMoveS - 0.010) / 20.0);
    EXPECT_LE(Seconds(stop_real - t.real_commanded_before).count(), (kMoveS + 0.002) / 20.0);
}

TEST(SimStageMechanismClock, RealTimeAndScaledMechanismsShareTheirDeviceTimeKinematics) {
    // The same move without a clock (real time, as lidar-sim-stage runs by default) and at
    // time scale 20: the same trajectory and the same duration, in device time.
    SimStageMechanism real_time(move_settings());
    EXPECT_EQ(real_time.clock()->time_scale(), 1.0);
    SimStageMechanism fast(move_settings(), std::make_shared<const SimClock>(20.0));
    int samples = 0;
    const TimedMove r = move_and_follow(real_time, &samples);
    ASSERT_FALSE(real_time.state().busy);
    const TimedMove f = move_and_follow(fast, &samples);
    ASSERT_FALSE(fast.state().busy);
    // Real-time clock: device time is steady_clock time, so last_stop_time() is too.
    const double real_s = device_s(real_time.last_stop_time() - r.commanded_after);
    const double fast_s =
        device_s(fast.clock()->from_real(fast.last_stop_time()) - f.commanded_after);
    EXPECT_NEAR(real_s, kMoveS, 0.012);
    EXPECT_NEAR(fast_s, kMoveS, 0.012);
    EXPECT_DOUBLE_EQ(real_time.physical_position_um(), fast.physical_position_um());
}

TEST(SimStageMechanismClock, FocusStageMovesOnAScaledMechanism) {
    // The motion layer polls in real time; the mechanism it drives moves in device time.
    auto clock = std::make_shared<const SimClock>(20.0);
    auto mech = std::make_shared<SimStageMechanism>(move_settings(), clock);
    AxisMotionSettings motion;
    motion.poll_period = 5ms;
    std::vector<AxisSetup> axes;
    axes.push_back({motion, std::make_unique<SimAxisController>(mech)});
    FocusStage stage(std::move(axes), run_inline());
    ASSERT_TRUE(testing::wait_status([&](auto done) { stage.open(std::move(done)); }).ok());
    ASSERT_TRUE(
        testing::wait_status([&](auto done) { stage.sync(Axis::z, 0.0, std::move(done)); }).ok());
    const double device0 = clock->seconds();
    std::promise<MoveDone> p;
    stage.move(Axis::z, 4000.0, [&](const MoveDone& d) { p.set_value(d); });
    auto f = p.get_future();
    ASSERT_EQ(f.wait_for(testing::kNoHang), std::future_status::ready);
    const MoveDone d = f.get();
    ASSERT_TRUE(d.result.ok()) << d.result.error().describe();
    EXPECT_NEAR(mech->physical_position_um(), 4000.0, motion.deadband_um);
    // 4000 um takes 0.9 s of device time at the least.
    EXPECT_GE(clock->seconds() - device0, 4000.0 / kSpeedUmS + kSpeedUmS / kAccelUmS2 - 0.010);
}

// --- trigger and digitizer on one clock ---------------------------------------------------

SimDigitizerSettings digitizer_settings() {
    SimDigitizerSettings s;
    s.truth.s0_um = 1000.0;
    s.fixed_position = {2000.0, 0.0, 0.0};
    s.time_scale = 0.0;  // replaced by the clock's
    s.seed = 5;
    return s;
}

TEST(SimSharedClock, TriggerAndDigitizerReportTheClockTheyWereGiven) {
    auto clock = std::make_shared<const SimClock>(10.0);
    SimTriggerSettings ts;
    ts.time_scale = 1.0;  // replaced by the clock's
    SimTrigger trigger(ts, run_inline(), clock);
    SimDigitizer digitizer(digitizer_settings(), run_inline(), clock);
    EXPECT_EQ(trigger.clock(), clock);
    EXPECT_EQ(digitizer.clock(), clock);
    EXPECT_EQ(trigger.settings().time_scale, 10.0);
    EXPECT_EQ(digitizer.settings().time_scale, 10.0);
    const double t = trigger.simulated_time_s();
    EXPECT_GE(clock->seconds(), t);
    EXPECT_LE(t, trigger.simulated_clock()());

    // Without a clock each has its own, at its settings' scale; the digitizer none at 0.
    SimTrigger own(ts, run_inline());
    EXPECT_EQ(own.clock()->time_scale(), 1.0);
    SimDigitizer instant(digitizer_settings(), run_inline());
    EXPECT_EQ(instant.clock(), nullptr);
}

TEST(SimSharedClock, AnAcquisitionLastsItsShotsInDeviceTime) {
    // No pulse counter: the digitizer paces the reference laser's 4000 Hz on the clock.
    auto clock = std::make_shared<const SimClock>(10.0);
    SimDigitizer digitizer(digitizer_settings(), run_inline(), clock);
    ASSERT_TRUE(testing::open_sync(digitizer).ok());
    const std::uint32_t shots = 4000;  // 1 s of device time
    const double t0 = clock->seconds();
    auto f = testing::acquire_async(digitizer, shots, 20s);
    const Result<AcquiredProfile> p = testing::wait(f);
    const double t1 = clock->seconds();
    ASSERT_TRUE(p.ok()) << p.error().describe();
    EXPECT_EQ(p->shots, shots);
    EXPECT_GE(t1 - t0, shots / 4000.0);
}

TEST(SimSharedClock, TheDigitizerSumsTheTriggersPulsesInDeviceTime) {
    auto clock = std::make_shared<const SimClock>(10.0);
    SimTriggerSettings ts;
    ts.max_rate_hz = 200.0;
    SimTrigger trigger(ts, run_inline(), clock);
    SimDigitizerSettings ds = digitizer_settings();
    ds.pulse_counter = trigger.pulse_counter();
    SimDigitizer digitizer(ds, run_inline(), clock);
    ASSERT_TRUE(trigger.open().ok());
    ASSERT_TRUE(trigger.arm().ok());
    ASSERT_TRUE(testing::open_sync(digitizer).ok());

    const double rate_hz = 200.0;  // device time: 2000 pulses per real second
    const std::uint32_t shots = 100;
    auto f = testing::acquire_async(digitizer, shots, 20s);
    const double t0 = clock->seconds();
    ASSERT_TRUE(trigger.start(rate_hz).ok());
    const Result<AcquiredProfile> p = testing::wait(f);
    const double t1 = clock->seconds();
    trigger.stop();
    ASSERT_TRUE(p.ok()) << p.error().describe();
    EXPECT_EQ(p->shots, shots);
    // Pulses are never closer than one period of device time: 100 of them span 99 periods.
    EXPECT_GE(t1 - t0, (shots - 1) / rate_hz);
    EXPECT_EQ(trigger.pulses_above_max_rate(), 0U);
    EXPECT_GE(trigger.shortest_pulse_interval_s(), 0.99 / rate_hz);
    EXPECT_TRUE(wait_for([&] { return !trigger.status().firing; }));
}

}  // namespace
}  // namespace lidar::drivers::sim
