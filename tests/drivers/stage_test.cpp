// The motion layer (FocusStage) on the simulated mechanism: soft limits, backlash, the
// deadband retry, move-done for every request, homing, trust and link recovery.
#include <gtest/gtest.h>

#include <chrono>
#include <condition_variable>
#include <future>
#include <lidar/drivers/sim/stage.hpp>
#include <lidar/drivers/stage.hpp>
#include <mutex>
#include <thread>

#include "support/completion.hpp"

namespace lidar::drivers {
namespace {

using namespace std::chrono_literals;
using sim::MechanismFault;
using sim::SimAxisController;
using sim::SimAxisSettings;
using sim::SimStageMechanism;
using testing::wait_status;

// Collects MoveDone notifications; every request must produce exactly one.
class Done {
  public:
    FocusStage::MoveHandler handler() {
        return [this](const MoveDone& d) {
            std::lock_guard lock(m_);
            all_.push_back(d);
            cv_.notify_all();
        };
    }
    MoveDone wait_for(std::uint64_t id, std::chrono::milliseconds limit = 20s) {
        std::unique_lock lock(m_);
        MoveDone out;
        const bool got = cv_.wait_for(lock, limit, [&] {
            for (const auto& d : all_)
                if (d.id == id) {
                    out = d;
                    return true;
                }
            return false;
        });
        if (!got) ADD_FAILURE() << "no MoveDone for move " << id;
        return out;
    }
    std::size_t count(std::uint64_t id) {
        std::lock_guard lock(m_);
        return static_cast<std::size_t>(
            std::count_if(all_.begin(), all_.end(), [&](auto& d) { return d.id == id; }));
    }
    std::size_t total() {
        std::lock_guard lock(m_);
        return all_.size();
    }

  private:
    std::mutex m_;
    std::condition_variable cv_;
    std::vector<MoveDone> all_;
};

struct Rig {
    explicit Rig(SimAxisSettings mech = {}, AxisMotionSettings motion = {},
                 sim::SimAxisControllerSettings link = {}) {
        mechanism = std::make_shared<SimStageMechanism>(mech);
        auto c = std::make_unique<SimAxisController>(mechanism, link);
        controller = c.get();
        motion.poll_period = 5ms;
        motion.reconnect_initial = 10ms;
        motion.reconnect_max = 40ms;
        std::vector<AxisSetup> axes;
        axes.push_back({motion, std::move(c)});
        stage = std::make_unique<FocusStage>(std::move(axes), run_inline());
        EXPECT_TRUE(wait_status([&](auto h) { stage->open(h); }).ok());
    }
    MoveDone move(double target) {
        return done.wait_for(stage->move(Axis::z, target, done.handler()));
    }
    MoveDone home() { return done.wait_for(stage->home(Axis::z, done.handler())); }
    void home_ok() {
        const MoveDone d = home();
        ASSERT_TRUE(d.result.ok()) << d.result.error().describe();
    }

    std::shared_ptr<SimStageMechanism> mechanism;
    SimAxisController* controller = nullptr;
    Done done;
    std::unique_ptr<FocusStage> stage;
};

TEST(FocusStage, PositionIsUntrustedUntilHomedAndMovesAreRefused) {
    Rig rig;
    EXPECT_FALSE(rig.stage->snapshot(Axis::z).trusted);
    const MoveDone d = rig.move(100.0);
    ASSERT_FALSE(d.result.ok());
    EXPECT_EQ(d.result.error().code, errc::position_untrusted);
    EXPECT_EQ(rig.mechanism->moves_started(), 0u);
    rig.home_ok();
    const AxisSnapshot s = rig.stage->snapshot(Axis::z);
    EXPECT_TRUE(s.trusted);
    EXPECT_NEAR(*s.position_um, 0.0, 0.11);
    EXPECT_NEAR(rig.mechanism->physical_position_um(), 0.0, 0.11);
}

TEST(FocusStage, SoftLimitsRejectWithoutMotion) {
    AxisMotionSettings m;
    m.min_um = -2000;
    m.max_um = 3000;
    Rig rig({}, m);
    rig.home_ok();
    const auto moves = rig.mechanism->moves_started();
    const MoveDone d = rig.move(3000.5);
    ASSERT_FALSE(d.result.ok());
    EXPECT_EQ(d.result.error().code, errc::soft_limit);
    EXPECT_NE(
        d.result.error().message.find("3000.500 um outside the soft limits [-2000.000, 3000.000]"),
        std::string::npos)
        << d.result.error().message;
    EXPECT_EQ(rig.mechanism->moves_started(), moves);
    const MoveDone nan = rig.move(std::nan(""));
    EXPECT_EQ(nan.result.error().code, errc::invalid_argument);
}

TEST(FocusStage, NullMoveStillEndsWithMoveDone) {
    Rig rig;
    rig.home_ok();
    const auto moves = rig.mechanism->moves_started();
    const MoveDone d = rig.move(0.5);  // within the 1 um deadband of 0
    ASSERT_TRUE(d.result.ok());
    EXPECT_TRUE(d.null_move);
    EXPECT_EQ(d.approaches, 0);
    EXPECT_EQ(rig.mechanism->moves_started(), moves);
    EXPECT_EQ(rig.done.count(d.id), 1u);
}

// With 20 um of mechanical backlash the carriage ends 20 um apart depending on the
// direction of arrival; the motion layer's final approach from one side removes that.
TEST(FocusStage, BacklashCompensationApproachesFromOneSide) {
    SimAxisSettings mech;
    mech.backlash_um = 20.0;
    auto arrive = [&](double backlash_comp) {
        AxisMotionSettings m;
        m.backlash_um = backlash_comp;
        Rig rig(mech, m);
        rig.home_ok();
        EXPECT_TRUE(rig.move(1500).result.ok());
        EXPECT_TRUE(rig.move(500).result.ok());  // from above
        const double from_above = rig.mechanism->physical_position_um();
        EXPECT_TRUE(rig.move(-500).result.ok());
        EXPECT_TRUE(rig.move(500).result.ok());  // from below
        const double from_below = rig.mechanism->physical_position_um();
        return from_above - from_below;
    };
    EXPECT_NEAR(arrive(0.0), 20.0, 0.2);  // uncompensated: the full lost motion
    EXPECT_NEAR(arrive(30.0), 0.0, 0.2);  // compensated: same carriage position
}

TEST(FocusStage, BacklashPrePositionMustLieInsideTheSoftLimits) {
    AxisMotionSettings m;
    m.min_um = 0;
    m.max_um = 5000;
    m.backlash_um = 50;
    Rig rig({}, m);
    rig.home_ok();
    ASSERT_TRUE(rig.move(1000).result.ok());
    const MoveDone d = rig.move(20);  // needs -30 first
    ASSERT_FALSE(d.result.ok());
    EXPECT_EQ(d.result.error().code, errc::soft_limit);
    EXPECT_NE(d.result.error().message.find("backlash approach from -30.000 um"),
              std::string::npos);
    EXPECT_NEAR(*rig.stage->snapshot(Axis::z).position_um, 1000.0, 0.11);
}

// The window operations plan in: its edges are reachable whichever side the axis
// approaches from, one step past the edge on the approach side needs a pre-position outside
// the soft limits.
TEST(FocusStage, ThePlannableWindowLeavesRoomForTheBacklashApproach) {
    for (const ApproachSide side : {ApproachSide::positive, ApproachSide::negative}) {
        AxisMotionSettings m;
        m.min_um = 0;
        m.max_um = 5000;
        m.backlash_um = 50;
        m.deadband_um = 1;
        m.approach = side;
        const bool positive = side == ApproachSide::positive;
        EXPECT_DOUBLE_EQ(m.lowest_target_um(), positive ? 51.0 : 1.0);
        EXPECT_DOUBLE_EQ(m.highest_target_um(), positive ? 4999.0 : 4949.0);
        Rig rig({}, m);
        rig.home_ok();
        // Start on the far side of each edge so that the final approach needs its pre-position.
        ASSERT_TRUE(rig.move(4000).result.ok());
        EXPECT_TRUE(rig.move(m.lowest_target_um()).result.ok()) << static_cast<int>(side);
        ASSERT_TRUE(rig.move(1000).result.ok());
        EXPECT_TRUE(rig.move(m.highest_target_um()).result.ok()) << static_cast<int>(side);
        ASSERT_TRUE(rig.move(positive ? 4000 : 1000).result.ok());
        const MoveDone past = rig.move(positive ? m.lowest_target_um() - 2.0 - m.deadband_um
                                                : m.highest_target_um() + 2.0 + m.deadband_um);
        ASSERT_FALSE(past.result.ok());
        EXPECT_EQ(past.result.error().code, errc::soft_limit);
    }
}

// A controller that stops short of its target on its first `short_moves` moves.
class ShortStopping final : public AxisController {
  public:
    ShortStopping(std::unique_ptr<AxisController> inner, int short_moves)
        : inner_(std::move(inner)), short_left_(short_moves) {}
    std::string describe() const override { return "short " + inner_->describe(); }
    AxisCapabilities capabilities() const override { return inner_->capabilities(); }
    Status connect() override { return inner_->connect(); }
    void disconnect() noexcept override { inner_->disconnect(); }
    bool connected() const noexcept override { return inner_->connected(); }
    Result<AxisReadback> read() override { return inner_->read(); }
    Status start_move(double t) override {
        ++starts;
        return inner_->start_move(short_left_-- > 0 ? t - 5.0 : t);
    }
    Status stop() override { return inner_->stop(); }
    Status start_home() override { return inner_->start_home(); }
    Status set_position(double p) override { return inner_->set_position(p); }
    Status reset_alarm() override { return inner_->reset_alarm(); }
    int starts = 0;

  private:
    std::unique_ptr<AxisController> inner_;
    int short_left_;
};

TEST(FocusStage, DeadbandRetriesAreBounded) {
    for (const int shorts : {1, 10}) {
        auto mech = std::make_shared<SimStageMechanism>(SimAxisSettings{});
        auto c = std::make_unique<ShortStopping>(std::make_unique<SimAxisController>(mech), shorts);
        ShortStopping* raw = c.get();
        AxisMotionSettings m;
        m.poll_period = 5ms;
        m.max_retries = 2;
        std::vector<AxisSetup> axes;
        axes.push_back({m, std::move(c)});
        FocusStage stage(std::move(axes), run_inline());
        ASSERT_TRUE(wait_status([&](auto h) { stage.open(h); }).ok());
        ASSERT_TRUE(wait_status([&](auto h) { stage.sync(Axis::z, 0.0, h); }).ok());
        Done done;
        const MoveDone d = done.wait_for(stage.move(Axis::z, 800, done.handler()));
        if (shorts == 1) {
            ASSERT_TRUE(d.result.ok()) << d.result.error().describe();
            EXPECT_EQ(d.approaches, 2);
            EXPECT_NEAR(*d.position_um, 800.0, 1.0);
        } else {
            ASSERT_FALSE(d.result.ok());
            EXPECT_EQ(d.result.error().code, errc::not_in_position);
            EXPECT_EQ(d.approaches, 3);
            EXPECT_EQ(raw->starts, 3);
        }
    }
}

TEST(FocusStage, HaltEndsTheMoveCancelledAndASecondMoveIsRefused) {
    Rig rig;
    rig.home_ok();
    const auto id = rig.stage->move(Axis::z, 5000, rig.done.handler());
    std::this_thread::sleep_for(100ms);
    const auto second = rig.stage->move(Axis::z, -100, rig.done.handler());
    const MoveDone refused = rig.done.wait_for(second);
    EXPECT_EQ(refused.result.error().code, errc::busy);
    rig.stage->halt(Axis::z);
    const MoveDone d = rig.done.wait_for(id);
    ASSERT_FALSE(d.result.ok());
    EXPECT_EQ(d.result.error().code, errc::cancelled);
    std::this_thread::sleep_for(100ms);
    const double stopped = rig.mechanism->motor_position_um();
    EXPECT_GT(stopped, 10.0);
    EXPECT_LT(stopped, 4900.0);
    std::this_thread::sleep_for(100ms);
    EXPECT_DOUBLE_EQ(rig.mechanism->motor_position_um(), stopped);  // no residual motion
    EXPECT_EQ(rig.done.count(id), 1u);
    EXPECT_EQ(rig.done.count(second), 1u);
    EXPECT_TRUE(rig.stage->snapshot(Axis::z).trusted);  // a halt does not lose position
}

TEST(FocusStage, StallLatchesAFaultAndDistrustsThePosition) {
    Rig rig;
    rig.home_ok();
    const auto id = rig.stage->move(Axis::z, 4000, rig.done.handler());
    std::this_thread::sleep_for(100ms);
    rig.mechanism->inject(MechanismFault::stall);
    const MoveDone d = rig.done.wait_for(id);
    ASSERT_FALSE(d.result.ok());
    EXPECT_EQ(d.result.error().code, errc::device_alarm);
    EXPECT_NE(d.result.error().message.find("alarm code 0x30"), std::string::npos);
    AxisSnapshot s = rig.stage->snapshot(Axis::z);
    EXPECT_EQ(s.state, DeviceState::error);
    EXPECT_FALSE(s.trusted);
    // Faulted: nothing moves until recovered.
    EXPECT_EQ(rig.move(0).result.error().code, errc::faulted);
    EXPECT_TRUE(wait_status([&](auto h) { rig.stage->recover(Axis::z, h); }).ok());
    s = rig.stage->snapshot(Axis::z);
    EXPECT_EQ(s.state, DeviceState::active);
    EXPECT_FALSE(s.trusted);  // recovering does not restore trust
    EXPECT_EQ(rig.move(0).result.error().code, errc::position_untrusted);
    rig.home_ok();
    EXPECT_TRUE(rig.move(250).result.ok());
}

TEST(FocusStage, AnAlarmThatPersistsAfterResetFailsTheRecovery) {
    Rig rig;
    rig.home_ok();
    rig.mechanism->inject(MechanismFault::broken, 0x42);
    const Status st = wait_status([&](auto h) { rig.stage->recover(Axis::z, h); });
    ASSERT_FALSE(st.ok());
    EXPECT_EQ(st.error().code, errc::device_alarm);
    EXPECT_NE(st.error().message.find("0x42 persists after reset"), std::string::npos)
        << st.error().message;
    rig.mechanism->inject(MechanismFault::repair);
    EXPECT_TRUE(wait_status([&](auto h) { rig.stage->recover(Axis::z, h); }).ok());
    EXPECT_EQ(rig.stage->snapshot(Axis::z).state, DeviceState::active);
}

// A controller that does not detect stalls itself: the motion layer sees no progress.
class SilentStall final : public AxisController {
  public:
    explicit SilentStall(std::shared_ptr<SimStageMechanism> m) : inner_(m) {}
    std::string describe() const override { return "silent"; }
    AxisCapabilities capabilities() const override { return inner_.capabilities(); }
    Status connect() override { return inner_.connect(); }
    void disconnect() noexcept override { inner_.disconnect(); }
    bool connected() const noexcept override { return inner_.connected(); }
    Result<AxisReadback> read() override {
        auto rb = inner_.read();
        if (rb && stuck) {
            rb->alarm = false;
            rb->busy = true;
        }
        return rb;
    }
    Status start_move(double t) override { return inner_.start_move(t); }
    Status stop() override { return inner_.stop(); }
    Status start_home() override { return inner_.start_home(); }
    Status set_position(double p) override { return inner_.set_position(p); }
    Status reset_alarm() override { return inner_.reset_alarm(); }
    std::atomic<bool> stuck{false};

  private:
    SimAxisController inner_;
};

TEST(FocusStage, NoProgressWhileBusyIsAStall) {
    auto mech = std::make_shared<SimStageMechanism>(SimAxisSettings{});
    auto c = std::make_unique<SilentStall>(mech);
    SilentStall* raw = c.get();
    AxisMotionSettings m;
    m.poll_period = 5ms;
    m.stall_time = 200ms;
    std::vector<AxisSetup> axes;
    axes.push_back({m, std::move(c)});
    FocusStage stage(std::move(axes), run_inline());
    ASSERT_TRUE(wait_status([&](auto h) { stage.open(h); }).ok());
    ASSERT_TRUE(wait_status([&](auto h) { stage.sync(Axis::z, 0.0, h); }).ok());
    Done done;
    const auto id = stage.move(Axis::z, 4000, done.handler());
    std::this_thread::sleep_for(100ms);
    mech->inject(MechanismFault::stall);
    raw->stuck = true;
    const MoveDone d = done.wait_for(id);
    ASSERT_FALSE(d.result.ok());
    EXPECT_EQ(d.result.error().code, errc::stalled);
    EXPECT_FALSE(stage.snapshot(Axis::z).trusted);
}

TEST(FocusStage, PowerLossWhileIdleDistrustsThePosition) {
    Rig rig;
    rig.home_ok();
    ASSERT_TRUE(rig.move(700).result.ok());
    rig.mechanism->inject(MechanismFault::power_loss);
    for (int i = 0; i < 200 && rig.stage->snapshot(Axis::z).trusted; ++i)
        std::this_thread::sleep_for(5ms);
    const AxisSnapshot s = rig.stage->snapshot(Axis::z);
    EXPECT_FALSE(s.trusted);
    EXPECT_NE(s.untrusted_reason.find("power loss"), std::string::npos) << s.untrusted_reason;
    EXPECT_EQ(rig.move(800).result.error().code, errc::position_untrusted);
}

TEST(FocusStage, LostLinkFailsTheMoveAndReconnectsWithoutResumingIt) {
    Rig rig;
    rig.home_ok();
    const auto id = rig.stage->move(Axis::z, 4500, rig.done.handler());
    std::this_thread::sleep_for(100ms);
    rig.controller->set_link_fault(sim::LinkFault::disconnect);
    // The link is gone, so nobody tells the controller to stop; it finishes its own
    // move, as real hardware would. What matters is that nothing new is sent later.
    const MoveDone d = rig.done.wait_for(id);
    ASSERT_FALSE(d.result.ok());
    EXPECT_EQ(d.result.error().code, errc::disconnected);
    EXPECT_EQ(rig.stage->snapshot(Axis::z).state, DeviceState::error);
    const auto refused = rig.move(100);
    EXPECT_FALSE(refused.result.ok());
    std::this_thread::sleep_for(1500ms);  // the controller completes its move meanwhile
    const auto moves = rig.mechanism->moves_started();
    const double parked = rig.mechanism->motor_position_um();
    rig.controller->set_link_fault(sim::LinkFault::none);
    AxisSnapshot s;
    for (int i = 0; i < 400; ++i) {
        s = rig.stage->snapshot(Axis::z);
        if (s.state == DeviceState::active) break;
        std::this_thread::sleep_for(5ms);
    }
    EXPECT_EQ(s.state, DeviceState::active);
    EXPECT_FALSE(s.trusted);
    EXPECT_NE(s.untrusted_reason.find("reconnected"), std::string::npos);
    std::this_thread::sleep_for(100ms);
    EXPECT_EQ(rig.mechanism->moves_started(), moves);  // the refused 100 never ran
    EXPECT_DOUBLE_EQ(rig.mechanism->motor_position_um(), parked);
}

TEST(FocusStage, LinkTimeoutFailsTheMove) {
    Rig rig;
    rig.home_ok();
    rig.controller->set_link_fault(sim::LinkFault::timeout);
    const MoveDone d = rig.move(300);
    ASSERT_FALSE(d.result.ok());
    EXPECT_EQ(d.result.error().code, errc::timeout);
    rig.controller->set_link_fault(sim::LinkFault::none);
    EXPECT_TRUE(rig.move(300).result.ok());
}

TEST(FocusStage, SyncDeclaresThePositionAndRestoresTrust) {
    sim::SimAxisControllerSettings no_preset;
    no_preset.can_set_position = false;
    Rig rig({}, {}, no_preset);
    ASSERT_TRUE(wait_status([&](auto h) { rig.stage->sync(Axis::z, 2000.0, h); }).ok());
    AxisSnapshot s = rig.stage->snapshot(Axis::z);
    EXPECT_TRUE(s.trusted);
    EXPECT_NEAR(*s.position_um, 2000.0, 0.11);
    const double physical = rig.mechanism->physical_position_um();
    ASSERT_TRUE(rig.move(2500).result.ok());
    EXPECT_NEAR(rig.mechanism->physical_position_um() - physical, 500.0, 0.2);
}

// A sync outside the soft limits would make a position trusted from which the next move
// drives onto the limit switch: refused, and the axis stays as it was.
TEST(FocusStage, SyncOutsideTheSoftLimitsIsRefused) {
    for (const bool can_preset : {true, false}) {
        SCOPED_TRACE(can_preset ? "controller presets" : "offset in the motion layer");
        sim::SimAxisControllerSettings link;
        link.can_set_position = can_preset;
        Rig rig({}, {}, link);  // soft limits +-5000 um
        for (const double p : {9000.0, -9000.0, 5000.5, 1e15, 1e308, -1e308}) {
            SCOPED_TRACE(p);
            const Status st = wait_status([&](auto h) { rig.stage->sync(Axis::z, p, h); });
            ASSERT_FALSE(st.ok());
            EXPECT_EQ(st.error().code, errc::soft_limit);
            EXPECT_NE(st.error().message.find("soft limits"), std::string::npos);
            EXPECT_FALSE(rig.stage->snapshot(Axis::z).trusted);
        }
        EXPECT_TRUE(wait_status([&](auto h) { rig.stage->sync(Axis::z, 5000.0, h); }).ok());
        EXPECT_EQ(rig.mechanism->moves_started(), 0U);
    }
}

// Confirming the reported position (no value) is held to the same limits.
TEST(FocusStage, ConfirmingAPositionOutsideTheSoftLimitsIsRefused) {
    AxisMotionSettings m;
    m.min_um = 1000.0;
    m.max_um = 3000.0;
    SimAxisSettings at_zero;
    at_zero.start_position_um = 0.0;
    Rig rig(at_zero, m);
    const Status st = wait_status([&](auto h) { rig.stage->sync(Axis::z, std::nullopt, h); });
    ASSERT_FALSE(st.ok());
    EXPECT_EQ(st.error().code, errc::soft_limit);
    EXPECT_FALSE(rig.stage->snapshot(Axis::z).trusted);
}

// A sync sent while homing runs would be executed after it and declare the homed carriage
// to be elsewhere: refused at once.
TEST(FocusStage, SyncDuringHomingIsRefused) {
    SimAxisSettings away;
    away.start_position_um = 2500.0;  // homing takes about a second
    Rig rig(away);
    const std::uint64_t id = rig.stage->home(Axis::z, rig.done.handler());
    const Status st = wait_status([&](auto h) { rig.stage->sync(Axis::z, 2500.0, h); });
    ASSERT_FALSE(st.ok());
    EXPECT_EQ(st.error().code, errc::busy);
    const MoveDone d = rig.done.wait_for(id);
    ASSERT_TRUE(d.result.ok()) << d.result.error().describe();
    EXPECT_NEAR(*rig.stage->snapshot(Axis::z).position_um, rig.mechanism->physical_position_um(),
                1.0);
}

// The simulated mechanism counts runs onto a limit switch (the soak's invariant), once
// per arrival, not per poll while it stays there.
TEST(SimStageMechanism, CountsEachRunOntoALimitSwitch) {
    SimAxisSettings s;
    s.travel_max_um = 2000.0;
    s.start_position_um = 1500.0;
    SimStageMechanism m(s);
    EXPECT_EQ(m.limit_hits(), 0U);
    m.command_move(1000.0);  // counter 0 at power-on: physical 2500, beyond the switch
    for (int i = 0; i < 200 && m.state(false).busy; ++i) std::this_thread::sleep_for(5ms);
    EXPECT_TRUE(m.state(false).limit_positive);
    (void)m.state(false);
    EXPECT_EQ(m.limit_hits(), 1U);
    m.command_move(m.state(false).counter_um - 500.0);
    for (int i = 0; i < 200 && m.state(false).busy; ++i) std::this_thread::sleep_for(5ms);
    EXPECT_FALSE(m.state(false).limit_positive);
    EXPECT_EQ(m.limit_hits(), 1U);
}

TEST(FocusStage, EveryRequestGetsExactlyOneMoveDone) {
    Rig rig;
    rig.home_ok();
    std::vector<std::uint64_t> ids;
    std::mt19937 rng(7);
    for (int i = 0; i < 30; ++i) {
        ids.push_back(rig.stage->move(
            Axis::z, std::uniform_real_distribution<double>(-500, 500)(rng), rig.done.handler()));
        if (i % 3 == 0) rig.stage->halt(Axis::z);
        std::this_thread::sleep_for(std::chrono::milliseconds(rng() % 40));
    }
    for (auto id : ids) rig.done.wait_for(id);
    std::this_thread::sleep_for(50ms);
    for (auto id : ids) EXPECT_EQ(rig.done.count(id), 1u) << id;
}

TEST(FocusStage, DestructionMidMoveStopsAndReportsCancelled) {
    Done done;
    std::uint64_t id = 0;
    auto mech = std::make_shared<SimStageMechanism>(SimAxisSettings{});
    {
        AxisMotionSettings m;
        m.poll_period = 5ms;
        std::vector<AxisSetup> axes;
        axes.push_back({m, std::make_unique<SimAxisController>(mech)});
        FocusStage stage(std::move(axes), run_inline());
        ASSERT_TRUE(wait_status([&](auto h) { stage.open(h); }).ok());
        ASSERT_TRUE(wait_status([&](auto h) { stage.sync(Axis::z, 0.0, h); }).ok());
        id = stage.move(Axis::z, 4000, done.handler());
        std::this_thread::sleep_for(80ms);
    }
    EXPECT_EQ(done.count(id), 1u);
    EXPECT_EQ(done.wait_for(id).result.error().code, errc::cancelled);
    std::this_thread::sleep_for(300ms);
    const double p = mech->motor_position_um();
    std::this_thread::sleep_for(100ms);
    EXPECT_DOUBLE_EQ(mech->motor_position_um(), p);
    EXPECT_LT(p, 3900.0);
}

TEST(FocusStage, BadSettingsNameTheField) {
    auto make = [](AxisMotionSettings m) {
        std::vector<AxisSetup> axes;
        axes.push_back({m, std::make_unique<SimAxisController>(
                               std::make_shared<SimStageMechanism>(SimAxisSettings{}))});
        FocusStage stage(std::move(axes), run_inline());
    };
    AxisMotionSettings m;
    m.deadband_um = 0;
    try {
        make(m);
        FAIL() << "no exception";
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("deadband_um"), std::string::npos) << e.what();
    }
    m = {};
    m.min_um = 10;
    m.max_um = 5;
    EXPECT_THROW(make(m), std::invalid_argument);
    m = {};
    m.axis = Axis::x;
    EXPECT_THROW(make(m), std::invalid_argument);  // no z axis
}

}  // namespace
}  // namespace lidar::drivers

namespace lidar::drivers {
namespace {

// A simulated axis with hooks, for the races and lost replies the review found.
class HookedAxis final : public AxisController {
  public:
    explicit HookedAxis(std::shared_ptr<SimStageMechanism> mech) : inner_(std::move(mech)) {}
    std::string describe() const override { return "hooked"; }
    AxisCapabilities capabilities() const override { return inner_.capabilities(); }
    Status connect() override { return inner_.connect(); }
    void disconnect() noexcept override { inner_.disconnect(); }
    bool connected() const noexcept override { return inner_.connected(); }
    Result<AxisReadback> read() override {
        if (const int ms = read_delay_ms.exchange(0); ms > 0)
            std::this_thread::sleep_for(std::chrono::milliseconds(ms));
        auto rb = inner_.read();
        if (rb && lose_on_idle_read && !rb->busy) {
            rb->position_lost = true;
            lose_on_idle_read = false;
        }
        if (rb && always_homed) rb->homed = true;
        if (rb && homed_at_once) {
            rb->busy = false;  // the whole run fell between two polls
            rb->homed = true;
        }
        return rb;
    }
    Status start_move(double t) override {
        std::lock_guard lock(m);
        starts.push_back(t);
        if (fail_next_start) {
            fail_next_start = false;
            (void)inner_.start_move(t);  // the controller did start; only the reply was lost
            return make_error(errc::timeout, "hooked: no answer to the start");
        }
        return inner_.start_move(t + overshoot_um);
    }
    Status stop() override {
        ++stops;
        return inner_.stop();
    }
    Status start_home() override {
        ++homes;
        if (home_between_polls) {
            homed_at_once = true;
            return {};
        }
        return ignore_home ? Status{} : inner_.start_home();
    }
    Status set_position(double p) override { return inner_.set_position(p); }
    Status reset_alarm() override { return inner_.reset_alarm(); }

    std::mutex m;
    std::vector<double> starts;
    std::atomic<int> stops{0};
    std::atomic<int> homes{0};
    std::atomic<int> read_delay_ms{0};
    std::atomic<bool> fail_next_start{false};
    std::atomic<bool> lose_on_idle_read{false};
    std::atomic<bool> ignore_home{false};
    std::atomic<bool> always_homed{false};
    std::atomic<bool> home_between_polls{false};  // start_home() completes before the next read
    std::atomic<bool> homed_at_once{false};
    double overshoot_um = 0.0;

  private:
    SimAxisController inner_;
};

struct HookedRig {
    explicit HookedRig(AxisMotionSettings m = {}) {
        mechanism = std::make_shared<SimStageMechanism>(SimAxisSettings{});
        auto c = std::make_unique<HookedAxis>(mechanism);
        axis = c.get();
        m.poll_period = 5ms;
        m.stall_time = 300ms;
        std::vector<AxisSetup> axes;
        axes.push_back({m, std::move(c)});
        stage = std::make_unique<FocusStage>(std::move(axes), run_inline());
        EXPECT_TRUE(wait_status([&](auto h) { stage->open(h); }).ok());
        EXPECT_TRUE(wait_status([&](auto h) { stage->sync(Axis::z, 0.0, h); }).ok());
    }
    std::shared_ptr<SimStageMechanism> mechanism;
    HookedAxis* axis = nullptr;
    Done done;
    std::unique_ptr<FocusStage> stage;
};

TEST(FocusStageReview, HaltDuringThePreMoveReadPreventsTheStart) {
    HookedRig rig;
    rig.axis->read_delay_ms = 150;  // the move's fresh reading takes a while
    const auto id = rig.stage->move(Axis::z, 1000, rig.done.handler());
    std::this_thread::sleep_for(60ms);
    rig.stage->halt(Axis::z);
    const MoveDone d = rig.done.wait_for(id);
    EXPECT_EQ(d.result.error().code, errc::cancelled);
    std::lock_guard lock(rig.axis->m);
    EXPECT_TRUE(rig.axis->starts.empty());
    EXPECT_EQ(rig.mechanism->moves_started(), 0u);
}

TEST(FocusStageReview, ARetryNeverPrePositionsOutsideTheSoftLimits) {
    AxisMotionSettings m;
    m.min_um = 0;
    m.max_um = 1000;
    m.backlash_um = 10;
    m.max_retries = 4;
    HookedRig rig(m);
    rig.axis->overshoot_um = 3.0;  // every approach ends 3 um beyond the target
    const MoveDone d = rig.done.wait_for(rig.stage->move(Axis::z, 5, rig.done.handler()));
    ASSERT_FALSE(d.result.ok());
    EXPECT_EQ(d.result.error().code, errc::soft_limit) << d.result.error().describe();
    std::lock_guard lock(rig.axis->m);
    for (double t : rig.axis->starts) EXPECT_GE(t, 0.0) << "a start below the soft limit";
}

TEST(FocusStageReview, AnUnconfirmedStartIsStoppedAndDistrusted) {
    HookedRig rig;
    rig.axis->fail_next_start = true;
    const MoveDone d = rig.done.wait_for(rig.stage->move(Axis::z, 3000, rig.done.handler()));
    EXPECT_EQ(d.result.error().code, errc::timeout);
    EXPECT_GE(rig.axis->stops.load(), 1);
    EXPECT_FALSE(rig.stage->snapshot(Axis::z).trusted);
    std::this_thread::sleep_for(200ms);
    EXPECT_LT(rig.mechanism->motor_position_um() - 1234.0, 1500.0);  // stopped, not at 3000
}

TEST(FocusStageReview, HaltWhileIdleStillSendsAStop) {
    HookedRig rig;
    const int before = rig.axis->stops.load();
    rig.stage->halt(Axis::z);
    for (int i = 0; i < 100 && rig.axis->stops.load() == before; ++i)
        std::this_thread::sleep_for(5ms);
    EXPECT_GT(rig.axis->stops.load(), before);
}

TEST(FocusStageReview, PositionLossOnTheFinalReadIsNotSwallowed) {
    HookedRig rig;
    rig.axis->lose_on_idle_read = false;
    const auto id = rig.stage->move(Axis::z, 400, rig.done.handler());
    std::this_thread::sleep_for(20ms);
    rig.axis->lose_on_idle_read = true;  // the first read at rest reports the loss
    const MoveDone d = rig.done.wait_for(id);
    EXPECT_FALSE(d.result.ok());
    EXPECT_FALSE(rig.stage->snapshot(Axis::z).trusted);
}

TEST(FocusStageReview, AHomeCommandTheControllerIgnoresDoesNotRestoreTrust) {
    HookedRig rig;
    rig.axis->ignore_home = true;
    rig.axis->always_homed = true;  // a homed flag left over from earlier
    const MoveDone d = rig.done.wait_for(rig.stage->home(Axis::z, rig.done.handler()));
    ASSERT_FALSE(d.result.ok());
    EXPECT_EQ(d.result.error().code, errc::timeout);
    EXPECT_FALSE(rig.stage->snapshot(Axis::z).trusted);
}

TEST(FocusStageReview, AHomeThatEndsBeforeTheFirstPollRestoresTrust) {
    HookedRig rig;
    rig.axis->home_between_polls = true;  // homed was clear before the command, set after it
    const MoveDone d = rig.done.wait_for(rig.stage->home(Axis::z, rig.done.handler()));
    ASSERT_TRUE(d.result.ok()) << d.result.error().describe();
    EXPECT_TRUE(rig.stage->snapshot(Axis::z).trusted);
}

TEST(FocusStageReview, APositionJumpAtRestIsDistrusted) {
    HookedRig rig;
    ASSERT_TRUE(rig.done.wait_for(rig.stage->move(Axis::z, 600, rig.done.handler())).result.ok());
    std::this_thread::sleep_for(50ms);
    // A controller restart that keeps the link and reports nothing: the counter reads 0.
    rig.mechanism->inject(MechanismFault::power_loss);
    rig.axis->lose_on_idle_read = false;
    for (int i = 0; i < 200 && rig.stage->snapshot(Axis::z).trusted; ++i)
        std::this_thread::sleep_for(5ms);
    const AxisSnapshot s = rig.stage->snapshot(Axis::z);
    EXPECT_FALSE(s.trusted);
}

TEST(FocusStageReview, UnknownAxisCompletesWithAnError) {
    HookedRig rig;
    const MoveDone d = rig.done.wait_for(rig.stage->move(Axis::y, 10, rig.done.handler()));
    EXPECT_EQ(d.result.error().code, errc::invalid_argument);
    EXPECT_EQ(wait_status([&](auto h) { rig.stage->sync(Axis::x, 0.0, h); }).error().code,
              errc::invalid_argument);
}

}  // namespace
}  // namespace lidar::drivers
