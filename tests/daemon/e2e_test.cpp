// lidar-focusd end to end: the real daemon binary on simulated hardware, on a temporary
// socket and state directory, driven through its JSON-RPC API exactly as lidarctl does.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <boost/json.hpp>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <lidar/core/version.hpp>
#include <lidar/proto/message.hpp>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "e2e_support.hpp"

namespace {

using namespace lidar::e2e;
namespace json = boost::json;
namespace fs = std::filesystem;
using namespace std::chrono_literals;

TEST(Daemon, CalibrationRecoversTheHiddenFocusWithinThreeSigma) {
    // Half the default shot budget: sigma grows by about sqrt(2), which the 3-sigma check
    // takes into account; the release's own budget is validated in tests/validation.
    Daemon d(temp_dir("calibrate"),
             {"--set", "sim.truth.s0_um=1340", "--set", "calibration.budget_shots=100000"});
    Client c(d.socket());
    ASSERT_TRUE(c.connected()) << d.log();
    prepare(c);
    const auto start = c.call("focus.calibrate");
    const auto id = operation_of(start);
    ASSERT_TRUE(c.wait_note("operation.progress", id, 30s)) << d.log();
    const auto done = c.wait_note("operation.done", id, 120s);
    ASSERT_TRUE(done) << d.log();
    const auto& p = done->at("params").as_object();
    ASSERT_TRUE(p.at("ok").as_bool()) << json::serialize(p);
    const auto& r = p.at("result").as_object();
    const double s0 = num(r.at("s0_um"));
    const double sigma = num(r.at("sigma_um"));
    EXPECT_TRUE(r.at("ok").as_bool()) << json::serialize(r);
    EXPECT_GT(sigma, 0.0);
    EXPECT_LT(std::abs(s0 - 1340.0), 3.0 * sigma) << "s0 " << s0 << " sigma " << sigma;
    // The stage went to the target and the result is in the history.
    const auto status = result(c.call("status.get"));
    EXPECT_NEAR(
        num(status.at("stage").as_object().at("axes").as_array()[0].as_object().at("position_um")),
        num(r.at("target_position_um")), 2.0);
    EXPECT_EQ(result(c.call("focus.history")).at("calibrations").as_array().size(), 1u);
    // The model, asked without q, uses where the fiber is now: the target's q (away from the
    // infinity focus for max-capture, so that the default is told apart from q = 0).
    ASSERT_GT(std::abs(num(r.at("target_q_um"))), 10.0) << json::serialize(r);
    json::object z;
    z["z_m"] = json::array{1000.0};
    const auto eta = result(c.call("model.efficiency", z));
    EXPECT_NEAR(num(eta.at("q_um")), num(r.at("target_q_um")), 2.0) << json::serialize(eta);
    EXPECT_EQ(d.terminate(), 0);
}

TEST(Daemon, NoPulseLeavesWhileInhibited) {
    Daemon d(temp_dir("inhibit"));
    Client c(d.socket());
    ASSERT_TRUE(c.connected()) << d.log();
    ASSERT_TRUE(c.call("laser.arm").contains("result"));
    ASSERT_TRUE(c.call("laser.start").contains("result"));
    std::this_thread::sleep_for(200ms);
    json::object inhibit;
    inhibit["action"] = "set_inhibit";
    inhibit["value"] = true;
    ASSERT_TRUE(c.call("sim.control", inhibit).contains("result"));
    json::object st;
    st["action"] = "status";
    const auto before = result(c.call("sim.control", st));
    std::this_thread::sleep_for(500ms);
    const auto after = result(c.call("sim.control", st));
    EXPECT_GT(before.at("pulses_emitted").to_number<std::int64_t>(), 0);
    EXPECT_EQ(after.at("pulses_emitted"), before.at("pulses_emitted"));
    EXPECT_EQ(after.at("pulses_while_inhibited").to_number<std::int64_t>(), 0);
    const auto laser = result(c.call("status.get")).at("laser").as_object();
    EXPECT_FALSE(laser.at("firing").as_bool());
    EXPECT_TRUE(laser.at("inhibited").as_bool());
    // Starting again is refused while inhibited.
    EXPECT_EQ(error_code(c.call("laser.start")), -32004);
    EXPECT_EQ(d.terminate(), 0);
}

TEST(Daemon, AFaultMidCalibrationStopsTriggerAndStageAndIsReported) {
    Daemon d(temp_dir("fault"));
    Client c(d.socket());
    ASSERT_TRUE(c.connected()) << d.log();
    prepare(c);
    const auto id = operation_of(c.call("focus.calibrate"));
    // Wait until it is moving or acquiring, then make the stage controller alarm.
    for (int i = 0; i < 50; ++i) {
        auto p = c.wait_note("operation.progress", id, 30s);
        ASSERT_TRUE(p);
        if (std::string(p->at("params").as_object().at("step").as_string()).find("acquiring") !=
            std::string::npos)
            break;
    }
    ASSERT_TRUE(inject_stage_fault(c, "alarm"));
    const auto done = c.wait_note("operation.done", id, 30s);
    ASSERT_TRUE(done) << d.log();
    EXPECT_FALSE(done->at("params").as_object().at("ok").as_bool());
    EXPECT_TRUE(c.wait_note("fault", std::nullopt, 5s));
    const auto status = result(c.call("status.get"));
    EXPECT_EQ(status.at("state").as_string(), "fault");
    EXPECT_FALSE(status.at("laser").as_object().at("armed").as_bool());
    EXPECT_FALSE(status.at("laser").as_object().at("firing").as_bool());
    EXPECT_FALSE(
        status.at("stage").as_object().at("axes").as_array()[0].as_object().at("moving").as_bool());
    // Faulted: nothing moves or fires until fault.clear.
    json::object move;
    move["position_um"] = 100.0;
    EXPECT_EQ(error_code(c.call("stage.move", move)), -32003);
    EXPECT_EQ(error_code(c.call("laser.arm")), -32003);
    EXPECT_EQ(d.terminate(), 0);
}

TEST(Daemon, AClientLeavingMidCalibrationDoesNotDisturbIt) {
    Daemon d(temp_dir("leave"), quick_calibration());
    {
        Client a(d.socket());
        ASSERT_TRUE(a.connected()) << d.log();
        prepare(a);
        const auto id = operation_of(a.call("focus.calibrate"));
        ASSERT_TRUE(a.wait_note("operation.progress", id, 30s));
    }  // a disconnects
    Client b(d.socket());
    const auto until = std::chrono::steady_clock::now() + 120s;
    json::object status;
    // Until the calibration is in the status: the monitor's first dither cycle may already
    // be the operation by then (3 s of real time after it), so "no operation" is no sign.
    while (std::chrono::steady_clock::now() < until) {
        status = result(b.call("status.get"));
        if (!status.at("calibration").is_null()) break;
        std::this_thread::sleep_for(100ms);
    }
    ASSERT_FALSE(status.at("calibration").is_null()) << d.log();
    EXPECT_NE(status.at("state").as_string(), "fault");
    EXPECT_EQ(d.terminate(), 0);
}

TEST(Daemon, MalformedUnknownAndOversizedRequestsGetTheirErrorsAndOthersAreServed) {
    Daemon d(temp_dir("bad"), {"--set", "api.max_message_bytes=4096"});
    Client c(d.socket());
    ASSERT_TRUE(c.connected()) << d.log();
    c.send_raw("{not json\n");
    auto r = c.response(0);
    EXPECT_EQ(error_code(r), -32700);
    EXPECT_EQ(error_code(c.call("no.such.method")), -32601);
    json::object bad;
    bad["position_um"] = "far";
    const auto refused = c.call("stage.move", bad);
    EXPECT_EQ(error_code(refused), -32602);
    EXPECT_EQ(refused.at("error").at("message").as_string(),
              "parameter 'position_um' must be a number, got string");
    json::object misspelt;
    misspelt["positon_um"] = 10.0;
    EXPECT_EQ(c.call("stage.move", misspelt).at("error").at("message").as_string(),
              "unknown parameter 'positon_um' (stage.move takes: axis, position_um)");
    EXPECT_TRUE(c.call("status.get").contains("result"));  // the connection stays usable
    Client big(d.socket());
    big.send_raw(std::string(8000, 'x'));
    auto over = big.response(0, 5s);
    EXPECT_EQ(error_code(over), -32006);
    EXPECT_TRUE(big.closed_by_peer());
    Client other(d.socket());
    EXPECT_TRUE(other.call("status.get").contains("result"));
    // The version and commit the binary was built with: what --version prints.
    const auto version = c.call("version.get");
    ASSERT_TRUE(version.contains("result")) << version;
    EXPECT_EQ(version.at("result").at("version").as_string(), lidar::package_version());
    EXPECT_EQ(version.at("result").at("commit").as_string(), lidar::git_commit());
    EXPECT_EQ(d.terminate(), 0);
}

TEST(Daemon, TcpWithoutTheTokenCannotMoveOrFire) {
    const auto dir = temp_dir("tcp");
    fs::create_directories(dir);
    const auto token = dir / "token";
    { std::ofstream(token) << "0123456789abcdef0123\n"; }
    fs::permissions(token, fs::perms::owner_read | fs::perms::owner_write);  // a secret: 0600
    const int port = free_tcp_port();
    Daemon d(dir, {"--set", "api.tcp_enabled=true", "--set", "api.tcp_port=" + std::to_string(port),
                   "--set", "api.operator_token_file=" + token.string()});
    std::this_thread::sleep_for(200ms);
    Client t(port);
    ASSERT_TRUE(t.connected()) << d.log();
    EXPECT_TRUE(t.call("status.get").contains("result"));
    json::object move;
    move["position_um"] = 10.0;
    EXPECT_EQ(error_code(t.call("stage.move", move)), -32002);
    EXPECT_EQ(error_code(t.call("laser.arm")), -32002);
    EXPECT_EQ(error_code(t.call("laser.start")), -32002);
    json::object sim_status;
    sim_status["action"] = "status";
    EXPECT_EQ(error_code(t.call("sim.control", sim_status)), -32002);
    json::object wrong;
    wrong["token"] = "not-the-token-at-all";
    EXPECT_EQ(error_code(t.call("session.authenticate", wrong)), -32002);
    EXPECT_EQ(error_code(t.call("laser.arm")), -32002);
    json::object right;
    right["token"] = "0123456789abcdef0123";
    EXPECT_TRUE(t.call("session.authenticate", right).contains("result"));
    EXPECT_TRUE(t.call("laser.arm").contains("result"));
    EXPECT_EQ(d.terminate(), 0);
}

TEST(Daemon, SigtermMidMoveHaltsTheStageAndSavesStateAndARestartReloadsTheCalibration) {
    const auto dir = temp_dir("restart");
    double s0 = 0.0;
    // 1 mm/s of device time, 20 mm/s of real time: the 8-mm move below takes about 0.4 s,
    // so the SIGTERM 150 ms after its start lands mid-move.
    static_assert(kTimeScale == 20, "the velocity below assumes it");
    auto args = quick_calibration();
    args.insert(args.end(), {"--set", "stage.axis.0.sim.velocity_um_s=1000"});
    {
        Daemon d(dir, args);
        Client c(d.socket());
        ASSERT_TRUE(c.connected()) << d.log();
        prepare(c);
        const auto id = operation_of(c.call("focus.calibrate"));
        const auto done = c.wait_note("operation.done", id, 120s);
        ASSERT_TRUE(done && done->at("params").as_object().at("ok").as_bool()) << d.log();
        s0 = num(done->at("params").as_object().at("result").as_object().at("s0_um"));
        json::object far;
        far["position_um"] = -4500.0;
        c.call("stage.move", far);
        std::this_thread::sleep_for(150ms);
        EXPECT_EQ(d.terminate(), 0) << d.log();
        const std::string log = d.log();
        EXPECT_NE(log.find("trigger disarmed, stage halted, state saved"), std::string::npos)
            << log;
    }
    // The stage reference was saved short of the target: the move was halted.
    std::ifstream stage(dir / "state" / "stage.json");
    ASSERT_TRUE(stage.good());
    const json::value saved = json::parse(std::string(std::istreambuf_iterator<char>(stage), {}));
    const std::string text = json::serialize(saved);
    EXPECT_EQ(text.find("-4500"), std::string::npos) << text;
    Daemon again(dir, args);
    Client c(again.socket());
    ASSERT_TRUE(c.connected()) << again.log();
    const auto history = result(c.call("focus.history")).at("calibrations").as_array();
    ASSERT_EQ(history.size(), 1u);
    EXPECT_DOUBLE_EQ(num(history[0].as_object().at("s0_um")), s0);
    // Restored positions are not trusted until homed or synced.
    const auto axis =
        result(c.call("status.get")).at("stage").as_object().at("axes").as_array()[0].as_object();
    EXPECT_FALSE(axis.at("trusted").as_bool());
    EXPECT_EQ(again.terminate(), 0);
}

TEST(Daemon, RepliesKeepTheOrderOfTheRequestsAcrossAnAsynchronousOne) {
    Daemon d(temp_dir("order"));
    Client c(d.socket());
    ASSERT_TRUE(c.connected()) << d.log();
    // stage.sync is answered once the controller has taken the position. The requests
    // pipelined behind it wait for it, and a notification gets no answer.
    json::object at;
    at["position_um"] = 1000.0;
    json::object again;
    again["position_um"] = 1500.0;
    c.send_raw(
        lidar::proto::request_line(1, "stage.sync", at) +
        lidar::proto::request_line(2, "status.get", nullptr) +
        "{\"jsonrpc\":\"2.0\",\"method\":\"stage.sync\",\"params\":{\"position_um\":1500.0}}\n" +
        lidar::proto::request_line(3, "version.get", nullptr) +
        lidar::proto::request_line(4, "stage.sync", again) +
        lidar::proto::request_line(5, "status.get", nullptr));
    const auto until = std::chrono::steady_clock::now() + 20s;
    std::vector<json::object> replies;
    for (int i = 0; i < 5; ++i) {
        const auto line = c.read_line(until);
        ASSERT_TRUE(line) << "reply " << i + 1 << " missing\n" << d.log();
        replies.push_back(json::parse(*line).as_object());
    }
    for (std::size_t i = 0; i < replies.size(); ++i)
        EXPECT_EQ(replies[i].at("id").as_int64(), static_cast<std::int64_t>(i + 1));
    EXPECT_TRUE(result(replies[0]).at("trusted").as_bool());
    const auto axis_after = [&](std::size_t i) {
        return result(replies[i]).at("stage").as_object().at("axes").as_array()[0].as_object();
    };
    EXPECT_DOUBLE_EQ(num(axis_after(1).at("position_um")), 1000.0);
    EXPECT_TRUE(axis_after(1).at("trusted").as_bool());
    EXPECT_DOUBLE_EQ(num(axis_after(4).at("position_um")), 1500.0);
    EXPECT_FALSE(c.read_line(std::chrono::steady_clock::now() + 300ms)) << "nothing more";
    EXPECT_EQ(d.terminate(), 0);
}

TEST(Daemon, FaultClearWaitsForTheDevicesAndKeepsTheFaultWhileItsCausePersists) {
    Daemon d(temp_dir("clear"));
    Client c(d.socket());
    ASSERT_TRUE(c.connected()) << d.log();
    prepare(c);
    ASSERT_TRUE(inject_stage_fault(c, "broken"));
    json::object move;
    move["position_um"] = 500.0;
    c.call("stage.move", move);  // meets the alarm
    ASSERT_TRUE(c.wait_note("fault", std::nullopt, 10s)) << d.log();
    // The drive's alarm survives the reset: the reply says so and the fault stays.
    const auto refused = c.call("fault.clear");
    EXPECT_EQ(error_code(refused), -32000) << json::serialize(refused);
    const std::string why(refused.at("error").as_object().at("message").as_string());
    EXPECT_NE(why.find("persists"), std::string::npos) << why;
    EXPECT_NE(why.find("stage: axis z"), std::string::npos) << why;  // the device, then its axis
    EXPECT_EQ(result(c.call("status.get")).at("state").as_string(), "fault");
    EXPECT_EQ(error_code(c.call("laser.arm")), -32003);
    // Mended: the same request clears it, and the axis has to be homed again.
    ASSERT_TRUE(inject_stage_fault(c, "repair"));
    const auto cleared = c.call("fault.clear");
    EXPECT_EQ(result(cleared).at("state").as_string(), "idle") << json::serialize(cleared);
    const auto status = result(c.call("status.get"));
    EXPECT_TRUE(status.at("fault").is_null());
    EXPECT_FALSE(status.at("stage")
                     .as_object()
                     .at("axes")
                     .as_array()[0]
                     .as_object()
                     .at("trusted")
                     .as_bool());
    EXPECT_EQ(d.terminate(), 0);
}

TEST(Daemon, ASlowDiskHoldsUpNeitherTheApiNorTheWatchdog) {
    const auto dir = temp_dir("slowdisk");
    Daemon d(dir);
    Client c(d.socket());
    ASSERT_TRUE(c.connected()) << d.log();
    json::object slow;
    slow["action"] = "set_disk_delay";
    slow["delay_s"] = 2.5;
    ASSERT_TRUE(c.call("sim.control", slow).contains("result"));
    prepare(c);  // homing queues a write of the stage reference
    // The write waits on the disk thread: the loop answers meanwhile, and past the watchdog's
    // 1 s nothing stalled.
    auto status = result(c.call("status.get"));
    EXPECT_EQ(status.at("pending_writes").as_int64(), 1) << json::serialize(status);
    EXPECT_FALSE(fs::exists(dir / "state" / "stage.json"));
    std::this_thread::sleep_for(1500ms);
    status = result(c.call("status.get"));
    EXPECT_EQ(status.at("pending_writes").as_int64(), 1);
    EXPECT_TRUE(status.at("fault").is_null()) << d.log();
    // A recorded acquisition completes once its file is written, behind the stage reference.
    json::object shots;
    shots["shots"] = 200;
    const auto id = operation_of(c.call("acquire.profile", shots));
    const auto done = c.wait_note("operation.done", id, 30s);
    ASSERT_TRUE(done) << d.log();
    const auto& r = done->at("params").as_object().at("result").as_object();
    ASSERT_TRUE(r.at("file").is_string()) << json::serialize(*done);
    EXPECT_TRUE(fs::exists(std::string(r.at("file").as_string())));
    EXPECT_TRUE(fs::exists(dir / "state" / "stage.json")) << "written in order";
    EXPECT_EQ(result(c.call("status.get")).at("pending_writes").as_int64(), 0);
    EXPECT_EQ(d.log().find("stalled"), std::string::npos) << d.log();
    EXPECT_EQ(d.terminate(), 0);
}

TEST(Daemon, CheckConfigAndBadCommandLines) {
    const std::string bin = std::string(LIDAR_BIN_DIR) + "/lidar-focusd";
    EXPECT_EQ(WEXITSTATUS(std::system((bin + " --check-config " + std::string(LIDAR_SOURCE_DIR) +
                                       "/config/examples/sim.toml >/dev/null")
                                          .c_str())),
              0);
    const auto dir = temp_dir("check");
    fs::create_directories(dir);
    { std::ofstream(dir / "bad.toml") << "[acquisition]\nshots = -5\n"; }
    EXPECT_EQ(
        WEXITSTATUS(std::system(
            (bin + " --check-config " + (dir / "bad.toml").string() + " 2>/dev/null").c_str())),
        2);
    EXPECT_EQ(WEXITSTATUS(std::system((bin + " --no-such-option 2>/dev/null").c_str())), 2);
    EXPECT_EQ(
        WEXITSTATUS(std::system((bin + " --simulate --set no.such.key=1 2>/dev/null").c_str())), 2);
}

}  // namespace

namespace {

TEST(Daemon, AStalledEventLoopStopsTheTrainAndLatchesAFault) {
    Daemon d(temp_dir("stall"));
    Client c(d.socket());
    ASSERT_TRUE(c.connected()) << d.log();
    ASSERT_TRUE(c.call("laser.arm").contains("result"));
    ASSERT_TRUE(c.call("laser.start").contains("result"));
    json::object st;
    st["action"] = "status";
    json::object stall;
    stall["action"] = "stall_loop";
    // A stall that would never end is refused before it blocks anything.
    stall["duration_ms"] = 1e308;
    EXPECT_EQ(error_code(c.call("sim.control", stall)), -32602);
    stall["duration_ms"] = 2500;
    ASSERT_TRUE(c.call("sim.control", stall, 10s).contains("result"));
    const auto a = result(c.call("sim.control", st));
    std::this_thread::sleep_for(300ms);
    const auto b = result(c.call("sim.control", st));
    EXPECT_EQ(a.at("pulses_emitted"), b.at("pulses_emitted"));  // the train is stopped
    const auto status = result(c.call("status.get"));
    EXPECT_EQ(status.at("state").as_string(), "fault") << json::serialize(status);
    EXPECT_NE(json::serialize(status.at("fault")).find("event loop stalled"), std::string::npos);
    EXPECT_EQ(d.terminate(), 0);
}

TEST(Daemon, TheMonitorRunsDitherCyclesAndRaisesADriftAlarm) {
    // 30 % of the calibration budget: its s0 is the monitor's reference, and a reference
    // sigma (about 10 um) well below a cycle's (about 50 um at 10 000 shots per dither
    // position) keeps the aligned cycles quiet.
    Daemon d(temp_dir("monitor"),
             {"--set", "monitor.cycle_s=1", "--set", "monitor.shots_per_position=10000", "--set",
              "calibration.budget_shots=60000"});
    Client c(d.socket());
    ASSERT_TRUE(c.connected()) << d.log();
    prepare(c);
    const auto id = operation_of(c.call("focus.calibrate"));
    const auto done = c.wait_note("operation.done", id, 120s);
    ASSERT_TRUE(done && done->at("params").as_object().at("ok").as_bool()) << d.log();
    // Let a couple of cycles run on the aligned instrument: no alarm.
    const auto until = std::chrono::steady_clock::now() + 60s;
    json::object m;
    while (std::chrono::steady_clock::now() < until) {
        m = result(c.call("monitor.get"));
        if (m.at("cycles").to_number<std::int64_t>() >= 2) break;
        std::this_thread::sleep_for(200ms);
    }
    ASSERT_GE(m.at("cycles").to_number<std::int64_t>(), 2) << json::serialize(m) << d.log();
    EXPECT_FALSE(m.at("alarm").as_bool()) << json::serialize(m);
    // The fiber slips 400 um on the next move (lost steps the controller cannot see): the
    // monitor's s0 drifts by about ten of its cycle sigmas and the drift alarm is raised.
    json::object slip;
    slip["slip_um"] = 400.0;
    ASSERT_TRUE(inject_stage_fault(c, "lost-steps", slip));
    const auto alarm = c.wait_note("monitor.alarm", std::nullopt, 90s);
    ASSERT_TRUE(alarm) << json::serialize(result(c.call("monitor.get"))) << d.log();
    EXPECT_TRUE(alarm->at("params").as_object().at("raised").as_bool());
    EXPECT_TRUE(result(c.call("monitor.get")).at("alarm").as_bool());
    EXPECT_EQ(d.terminate(), 0);
}

}  // namespace

namespace {

// Fixes from review: a cancel during the settle time fires no more pulses; arming while
// inhibited is refused; a client's notification is executed; a subscription replaces the
// old one.
TEST(Daemon, CancelArmInhibitNotificationsAndSubscriptionsBehaveAsDocumented) {
    // settle_s is device time: 16 s are 0.8 s of real time at the tests' time scale of 20.
    static_assert(kTimeScale == 20, "the settle time and the sleep below assume it");
    Daemon d(temp_dir("review"), {"--set", "calibration.settle_s=16"});
    Client c(d.socket());
    ASSERT_TRUE(c.connected()) << d.log();
    prepare(c);
    // Given positions: the cancel, not the planner, is under test.
    json::object scan;
    scan["positions_um"] = json::array{500.0, 1500.0};
    scan["shots_per_position"] = 2000;
    const auto id = operation_of(c.call("focus.calibrate", scan));
    for (;;) {
        auto p = c.wait_note("operation.progress", id, 30s);
        ASSERT_TRUE(p) << d.log();
        if (std::string(p->at("params").as_object().at("step").as_string()).find("moving") !=
            std::string::npos)
            break;
    }
    std::this_thread::sleep_for(300ms);  // inside the 0.8 s settle time
    json::object st;
    st["action"] = "status";
    // Still settling at the first position: not one pulse has left yet.
    ASSERT_EQ(result(c.call("sim.control", st)).at("pulses_emitted").to_number<std::int64_t>(), 0);
    EXPECT_TRUE(result(c.call("focus.cancel")).at("cancelled").as_bool());
    const auto done = c.wait_note("operation.done", id, 10s);
    ASSERT_TRUE(done);
    EXPECT_EQ(done->at("params").as_object().at("error").as_object().at("code").as_int64(), -32005);
    const auto a = result(c.call("sim.control", st));
    std::this_thread::sleep_for(200ms);  // 4000 pulses' time at the calibration's rate
    EXPECT_EQ(result(c.call("sim.control", st)).at("pulses_emitted"), a.at("pulses_emitted"));

    // A notification (no id) is executed: the laser is disarmed, and nothing is answered.
    // A session's requests run in order, so the status read after it sees its effect.
    c.send_raw("{\"jsonrpc\":\"2.0\",\"method\":\"laser.disarm\"}\n");
    EXPECT_FALSE(result(c.call("status.get")).at("laser").as_object().at("armed").as_bool());

    // Arming while inhibited is refused.
    json::object inhibit;
    inhibit["action"] = "set_inhibit";
    inhibit["value"] = true;
    ASSERT_TRUE(c.call("sim.control", inhibit).contains("result"));
    EXPECT_EQ(error_code(c.call("laser.arm")), -32004);

    // [] unsubscribes: no state.changed arrives after it.
    json::object none;
    none["events"] = json::array{};
    EXPECT_TRUE(result(c.call("events.subscribe", none)).at("subscribed").as_array().empty());
    inhibit["value"] = false;
    ASSERT_TRUE(c.call("sim.control", inhibit).contains("result"));
    std::this_thread::sleep_for(100ms);  // the trigger thread reports the input change
    ASSERT_TRUE(c.call("version.get").contains("result"));  // reads what came before
    c.forget_notes();
    ASSERT_TRUE(c.call("laser.arm").contains("result"));
    EXPECT_FALSE(c.wait_note("state.changed", std::nullopt, 300ms));
    EXPECT_EQ(d.terminate(), 0);
}

}  // namespace

namespace {

TEST(Daemon, ASubscriberThatDoesNotReadIsDroppedAndClientsAreBounded) {
    Daemon d(temp_dir("bounds"),
             {"--set", "api.max_queued_messages=16", "--set", "api.max_clients=3"});
    Client slow(d.socket());
    ASSERT_TRUE(slow.connected()) << d.log();
    ASSERT_TRUE(slow.call("events.subscribe").contains("result"));  // then never reads again
    Client busy(d.socket());
    // Two state.changed events per toggle: enough to fill the slow client's socket buffer
    // and then its queue of 16.
    for (int i = 0; i < 3000; ++i) {
        ASSERT_TRUE(busy.call(i % 2 == 0 ? "laser.arm" : "laser.disarm").contains("result"));
        if (d.log().find("dropped") != std::string::npos) break;
    }
    EXPECT_NE(d.log().find("messages queued (a client that does not read)"), std::string::npos)
        << d.log();
    EXPECT_TRUE(slow.closed_by_peer(5s));
    EXPECT_TRUE(busy.call("status.get").contains("result"));  // the loop never stalled
    // At most 3 clients: a fourth is told so.
    Client two(d.socket());
    Client three(d.socket());
    ASSERT_TRUE(three.call("version.get").contains("result"));
    Client four(d.socket());
    const auto refused = four.response(0, 3s);
    EXPECT_EQ(error_code(refused), -32001);
    EXPECT_EQ(d.terminate(), 0);
}

TEST(Daemon, PipelinedRepliesLargerThanTheSocketBufferArriveWholeAndInOrder) {
    Daemon d(temp_dir("pipeline"), {});
    Client c(d.socket());
    ASSERT_TRUE(c.connected()) << d.log();
    // 12 requests in one write, each answered with about 60 KiB: together several times what
    // a Unix socket buffers, so replies are cut where the socket is full and the rest is
    // queued. The client reads only after all have been sent.
    json::array z;
    for (int i = 0; i < 4000; ++i) z.push_back(100.0 + 0.37 * i);
    std::string batch;
    constexpr int kRequests = 12;
    for (int id = 1; id <= kRequests; ++id) {
        json::object p;
        p["z_m"] = z;
        p["q_um"] = 10.0 * id;
        batch += lidar::proto::request_line(id, "model.efficiency", p);
    }
    c.send_raw(batch);
    std::this_thread::sleep_for(300ms);
    const auto until = std::chrono::steady_clock::now() + 20s;
    for (int id = 1; id <= kRequests; ++id) {
        const auto line = c.read_line(until);
        ASSERT_TRUE(line) << "reply " << id << " missing\n" << d.log();
        const json::object reply = json::parse(*line).as_object();
        ASSERT_EQ(reply.at("id").as_int64(), id) << "replies in request order";
        const json::object r = result(reply);
        EXPECT_EQ(r.at("eta").as_array().size(), 4000U);
        EXPECT_DOUBLE_EQ(r.at("q_um").to_number<double>(), 10.0 * id);
    }
    EXPECT_TRUE(result(c.call("status.get")).contains("state"));
    // A client that shuts down its side after sending still gets every reply.
    Client half(d.socket());
    half.send_raw(batch);
    half.shut_down_sending();
    std::this_thread::sleep_for(1s);  // the daemon meets the end of input with replies queued
    const auto until_half = std::chrono::steady_clock::now() + 20s;
    for (int id = 1; id <= kRequests; ++id) {
        const auto line = half.read_line(until_half);
        ASSERT_TRUE(line) << "reply " << id << " lost after the half-close\n" << d.log();
        EXPECT_EQ(json::parse(*line).as_object().at("id").as_int64(), id);
    }
    EXPECT_TRUE(half.closed_by_peer(5s));
    EXPECT_EQ(d.terminate(), 0);
}

}  // namespace

namespace {

// Moves and homing are operations like the others: they show in status.operation while
// they run, focus.cancel ends them by id, and they complete once (stage.move_done).
TEST(Daemon, MovesAreOperationsThatShowInTheStatusAndAreCancelledById) {
    // A slow carriage (100 um/s of device time), so that the move is still running when
    // it is cancelled.
    Daemon d(temp_dir("move-operation"), {"--set", "stage.axis.0.sim.velocity_um_s=100"});
    Client c(d.socket());
    ASSERT_TRUE(c.connected()) << d.log();
    ASSERT_TRUE(c.call("events.subscribe").contains("result"));
    json::object sync;
    sync["axis"] = "z";
    ASSERT_TRUE(c.call("stage.sync", sync).contains("result")) << d.log();
    json::object move;
    move["axis"] = "z";
    move["position_um"] = -4000.0;
    const auto id = operation_of(c.call("stage.move", move));
    const auto status = result(c.call("status.get"));
    ASSERT_TRUE(status.at("operation").is_object()) << json::serialize(status);
    const auto& op = status.at("operation").as_object();
    EXPECT_EQ(op.at("id").to_number<std::int64_t>(), id);
    EXPECT_EQ(op.at("kind"), "move");
    // Another id cancels nothing; the move's own id ends it.
    json::object other;
    other["operation"] = id + 1000;
    EXPECT_FALSE(result(c.call("focus.cancel", other)).at("cancelled").as_bool());
    json::object mine;
    mine["operation"] = id;
    EXPECT_TRUE(result(c.call("focus.cancel", mine)).at("cancelled").as_bool());
    const auto done = c.wait_note("stage.move_done", id, 30s);
    ASSERT_TRUE(done) << d.log();
    EXPECT_FALSE(done->at("params").as_object().at("ok").as_bool()) << json::serialize(*done);
    EXPECT_TRUE(result(c.call("status.get")).at("operation").is_null());
    // Once ended, its id cancels nothing.
    EXPECT_FALSE(result(c.call("focus.cancel", mine)).at("cancelled").as_bool());
    EXPECT_EQ(d.terminate(), 0);
}

}  // namespace
