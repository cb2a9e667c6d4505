// PulseTrigger, the trigger of both GpioTrigger and SimTrigger, over scripted lines that
// change the inhibit input without telling anyone (no edge event, no wake-up, a monitor
// that never runs): only the trigger's own read before every pulse can see it.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <lidar/drivers/pulse_trigger.hpp>
#include <memory>

#include "gpio/trigger_test_support.hpp"

namespace lidar::drivers {
namespace {

using namespace std::chrono_literals;

// The inhibit input asserts, silently, the moment pulse number `assert_after` ends.
struct SilentLinesState {
    std::uint64_t assert_after = 5;
    std::atomic<std::uint64_t> pulses{0};
    std::atomic<std::uint64_t> pulses_while_inhibited{0};
    std::atomic<std::uint64_t> reads{0};
    std::atomic<bool> output{false};
    std::atomic<bool> inhibit{false};
};

class SilentLines final : public TriggerLines {
  public:
    explicit SilentLines(std::shared_ptr<SilentLinesState> s) : s_(std::move(s)) {}
    Status set_output(bool active) override {
        if (active && !s_->output) {
            ++s_->pulses;
            if (s_->inhibit) ++s_->pulses_while_inhibited;
        }
        if (!active && s_->output && s_->pulses >= s_->assert_after) s_->inhibit = true;
        s_->output = active;
        return {};
    }
    Result<bool> read_inhibit() override {
        ++s_->reads;
        return s_->inhibit.load();
    }

  private:
    std::shared_ptr<SilentLinesState> s_;
};

PulseTriggerConfig quiet_config() {
    PulseTriggerConfig c;
    c.name = "test engine";
    c.pulse_width_s = 10e-6;
    c.max_rate_hz = 1000.0;
    c.monitor_interval = std::chrono::milliseconds(60000);  // never, within the test
    return c;
}

TEST(GpioPulseEngine, ReadsTheInhibitItselfBeforeEveryPulse) {
    auto state = std::make_shared<SilentLinesState>();
    testing::QueuedPost queue;
    PulseTrigger engine(quiet_config(), std::make_unique<SilentLines>(state), queue.post());
    ASSERT_TRUE(engine.open().ok());
    ASSERT_TRUE(engine.arm().ok());
    ASSERT_TRUE(engine.start(1000.0).ok());
    ASSERT_TRUE(testing::wait_for([&] { return !engine.status().firing; }));
    std::this_thread::sleep_for(30ms);  // 30 periods
    EXPECT_EQ(state->pulses, 5U);
    EXPECT_EQ(state->pulses_while_inhibited, 0U);
    EXPECT_TRUE(engine.status().inhibited);
    EXPECT_FALSE(state->output);
    // One read at open, one at start, and one before each of the 6 pulse attempts at least.
    EXPECT_GE(state->reads, 8U);
}

TEST(GpioPulseEngine, SlotsMissedAreSkippedNotBurst) {
    // A 1 kHz train whose thread is held up for 50 ms (by holding the lines through a
    // change_inputs() that sleeps): afterwards the pulses resume one period apart instead
    // of emitting the 50 missed ones at once.
    auto state = std::make_shared<SilentLinesState>();
    state->assert_after = 1000000;
    testing::QueuedPost queue;
    PulseTrigger engine(quiet_config(), std::make_unique<SilentLines>(state), queue.post());
    ASSERT_TRUE(engine.open().ok());
    ASSERT_TRUE(engine.arm().ok());
    ASSERT_TRUE(engine.start(1000.0).ok());
    ASSERT_TRUE(testing::wait_for([&] { return state->pulses >= 10U; }));
    std::uint64_t before = 0;
    engine.change_inputs([&] {
        before = state->pulses;
        std::this_thread::sleep_for(50ms);
    });
    const auto released = std::chrono::steady_clock::now();
    std::this_thread::sleep_for(5ms);
    const std::uint64_t after = state->pulses;
    const double elapsed_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - released).count();
    engine.stop();
    // One pulse per 1-ms period since the release (however long this thread really slept,
    // on a loaded machine), plus the one due at once and the one in flight; a burst of the
    // missed slots would add 50 at once.
    EXPECT_LE(static_cast<double>(after - before), std::floor(elapsed_ms) + 2.0)
        << "after " << elapsed_ms << " ms";
}

}  // namespace
}  // namespace lidar::drivers
