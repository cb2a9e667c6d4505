// lidarctl against a scripted daemon (fake_server.hpp): the requests it sends, what it
// prints and its exit status.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <boost/json.hpp>
#include <lidar/core/version.hpp>

#include "fake_server.hpp"
#include "lidarctl_run.hpp"

namespace lidar::ctl_test {
namespace {

namespace json = boost::json;
using ::testing::HasSubstr;

json::value parse(std::string_view text) {
    return json::parse(text);
}

json::value canned_calibration() {
    return parse(R"({"s0_um":1234.5,"sigma_um":3.25,"verdict":"ok","ok":true,
        "chi2_per_dof":1.02,"target":"max-capture","target_q_um":50.0,
        "target_position_um":1284.5,"positions_um":[1000.0,1100.0,1200.0],
        "shots_per_position":50,"duration_s":42.0,"time":"2024-05-01T12:00:00Z",
        "position_um":1284.5})");
}

json::value canned_status() {
    json::value s = parse(R"({"state":"armed","fault":null,"simulated":true,"time_scale":10.0,
        "stage":{"axes":[{"axis":"z","position_um":1234.5,"trusted":true,"moving":false,
                          "homing":false,"state":"active","fault":null,"untrusted_reason":""}]},
        "laser":{"armed":true,"firing":false,"inhibited":false,"rate_hz":20.0,"pulses":1500},
        "digitizer":{"state":"active","acquiring":false,"profiles":12},
        "operation":null,"calibration":null,"monitor":{"enabled":true,"alarm":false}})");
    s.as_object()["calibration"] = canned_calibration();
    return s;
}

std::vector<std::string> methods_of(const FakeServer& server) {
    std::vector<std::string> methods;
    for (const auto& r : server.requests()) methods.push_back(r.method);
    return methods;
}

#define EXPECT_SCRIPT_FOLLOWED(server) \
    EXPECT_EQ((server).problems(), std::vector<std::string>{}) << "the fake daemon saw problems"

TEST(LidarctlStatus, PrintsEveryPartForPeople) {
    FakeServer server({{"status.get", json::object{}, canned_status(), {}, {}, {}}});
    const CtlRun r = run_lidarctl({"--socket", server.path(), "status"});
    EXPECT_EQ(r.status, 0) << r.err;
    EXPECT_THAT(r.out, HasSubstr("state:        armed"));
    EXPECT_THAT(r.out, HasSubstr("fault:        none"));
    EXPECT_THAT(r.out, HasSubstr("simulated:    yes (time scale 10.0x)"));
    EXPECT_THAT(r.out, HasSubstr("stage z:      1234.500 um, trusted, active"));
    EXPECT_THAT(r.out, HasSubstr("laser:        armed, not firing (rate 20.0 Hz), 1500 pulses"));
    EXPECT_THAT(r.out, HasSubstr("digitizer:    active, 12 profiles"));
    EXPECT_THAT(r.out, HasSubstr("operation:    none"));
    EXPECT_THAT(r.out, HasSubstr("calibration:  s0 1234.500 um, sigma 3.250 um, ok, target "
                                 "max-capture at 1284.500 um"));
    EXPECT_THAT(r.out, HasSubstr("monitor:      enabled, no alarm"));
    EXPECT_THAT(r.out, Not(HasSubstr("disk:"))) << "nothing pending, nothing shown";
    EXPECT_SCRIPT_FOLLOWED(server);
}

TEST(LidarctlStatus, ShowsFileWritesThatWaitForTheDisk) {
    json::value s = canned_status();
    s.as_object()["pending_writes"] = 3;
    FakeServer server({{"status.get", json::object{}, s, {}, {}, {}}});
    const CtlRun r = run_lidarctl({"--socket", server.path(), "status"});
    EXPECT_EQ(r.status, 0) << r.err;
    EXPECT_THAT(r.out, HasSubstr("disk:         3 file writes pending"));
    EXPECT_SCRIPT_FOLLOWED(server);
}

TEST(LidarctlStatus, JsonPrintsTheResultAsReceived) {
    FakeServer server({{"status.get", {}, canned_status(), {}, {}, {}}});
    const CtlRun r = run_lidarctl({"status", "--json"}, server.path());  // socket from the env
    ASSERT_EQ(r.status, 0) << r.err;
    EXPECT_EQ(parse(r.out), canned_status());
    EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << "one line of JSON";
    EXPECT_SCRIPT_FOLLOWED(server);
}

TEST(LidarctlStage, MoveWaitsForItsMoveDone) {
    const json::value done = parse(R"({"operation":7,"axis":"z","kind":"move","target_position_um":1200.0,
        "position_um":1200.25,"ok":true,"error":null,"null_move":false})");
    const json::value other = parse(R"({"operation":6,"axis":"z","kind":"move","target_position_um":5.0,
        "position_um":5.0,"ok":false,"error":{"message":"x","category":"c","code":1},
        "null_move":false})");
    FakeServer server({
        {"events.subscribe",
         parse(R"({"events":["stage.move_done","fault"]})"),
         parse(R"({"subscribed":["stage.move_done","fault"]})"),
         {},
         {},
         {}},
        {"stage.move",
         parse(R"({"axis":"z","position_um":1200.0})"),
         parse(R"({"operation":7})"),
         {},
         // Another session's move ends first: lidarctl must wait for its own.
         {notification("stage.move_done", other), notification("stage.move_done", done)},
         std::chrono::milliseconds(300)},
    });
    const CtlRun r =
        run_lidarctl({"--socket", server.path(), "stage", "move", "1200", "--axis", "z"});
    EXPECT_EQ(r.status, 0) << r.err;
    EXPECT_EQ(r.out, "z at 1200.250 um (target 1200.000 um)\n");
    EXPECT_THAT(r.err, HasSubstr("moving z to 1200.000 um"));
    EXPECT_GE(r.elapsed.count(), 500) << "returned before the move_done arrived";
    EXPECT_EQ(methods_of(server), (std::vector<std::string>{"events.subscribe", "stage.move"}));
    EXPECT_SCRIPT_FOLLOWED(server);
}

TEST(LidarctlStage, FailedMoveExitsOneWithTheDriverError) {
    const json::value done = parse(R"({"operation":8,"axis":"z","kind":"move","target_position_um":-50.0,
        "position_um":10.0,"ok":false,"null_move":false,
        "error":{"message":"axis z: stalled at 10 um","category":"lidar.driver","code":6}})");
    FakeServer server({
        {"events.subscribe",
         {},
         parse(R"({"subscribed":["stage.move_done","fault"]})"),
         {},
         {},
         {}},
        {"stage.move_relative",
         parse(R"({"distance_um":-60.0})"),
         parse(R"({"operation":8})"),
         {},
         {notification("stage.move_done", done)},
         {}},
    });
    const CtlRun r = run_lidarctl({"--socket", server.path(), "stage", "move-relative", "-60"});
    EXPECT_EQ(r.status, 1);
    EXPECT_THAT(r.err, HasSubstr("move of z failed: axis z: stalled at 10 um (lidar.driver 6)"));
    EXPECT_SCRIPT_FOLLOWED(server);
}

TEST(LidarctlFocus, CalibrateShowsProgressThenTheResult) {
    const auto progress = [](double fraction, const char* step, double remaining_s) {
        return notification("operation.progress", json::object{{"operation", 3},
                                                               {"kind", "calibrate"},
                                                               {"fraction", fraction},
                                                               {"step", step},
                                                               {"remaining_s", remaining_s}});
    };
    const std::string done =
        notification("operation.done", json::object{{"operation", 3},
                                                    {"kind", "calibrate"},
                                                    {"ok", true},
                                                    {"result", canned_calibration()}});
    FakeServer server({
        {"events.subscribe",
         parse(R"({"events":["operation.progress","operation.done","fault"]})"),
         parse(R"({"subscribed":["operation.progress","operation.done","fault"]})"),
         {},
         {},
         {}},
        {"focus.calibrate",
         parse(R"({"positions_um":[1000.0,1100.0,1200.0],"shots_per_position":50,
                   "target":"max-capture"})"),
         parse(R"({"operation":3})"),
         {},
         {progress(0.0, "position 1 of 3: 1000.0 um", 30.0),
          progress(0.34, "position 2 of 3: 1100.0 um", 20.0),
          progress(0.67, "position 3 of 3: 1200.0 um", 10.0), progress(0.95, "fitting", 1.0), done},
         std::chrono::milliseconds(50)},
    });
    const CtlRun r =
        run_lidarctl({"--socket", server.path(), "focus", "calibrate", "--positions-um",
                      "1000,1100,1200", "--shots", "50", "--target", "max-capture"});
    EXPECT_EQ(r.status, 0) << r.err;
    EXPECT_THAT(r.err, HasSubstr("progress   0%  position 1 of 3: 1000.0 um  30 s left"));
    EXPECT_THAT(r.err, HasSubstr("progress  34%  position 2 of 3: 1100.0 um  20 s left"));
    EXPECT_THAT(r.err, HasSubstr("progress  95%  fitting  1 s left"));
    EXPECT_THAT(r.out, HasSubstr("s0:         1234.500 um"));
    EXPECT_THAT(r.out, HasSubstr("sigma:      3.250 um"));
    EXPECT_THAT(r.out, HasSubstr("verdict:    ok"));
    EXPECT_THAT(r.out, HasSubstr("target:     max-capture, q = 50.000 um -> stage at 1284.500 um"));
    EXPECT_SCRIPT_FOLLOWED(server);
}

// A focus.align result as proto/API.md shows it, with the given verdict.
json::value canned_alignment(const std::string& verdict) {
    json::value r = canned_calibration();
    r.as_object()["operation"] = "align";
    r.as_object()["lateral"] = parse(R"({"offset_um":21.4,"sigma_um":15.3,"upper_um":35.2,
        "note":"from z scans: the size of the offset only"})");
    json::value a = parse(R"({"actuator":"fiber-stage","reason":"|e| = 0.7 um <= 20.0 um",
        "limit_um":20.0,"residual_um":0.7,"residual_sigma_um":0.6,
        "rounds":[{"actuator_x_um":0.0,"actuator_y_um":0.0,"lateral_x_um":248.6,
                   "lateral_y_um":-151.5,"sigma_um":0.8,"residual_um":291.1,"s0_um":1201.9,
                   "moved_x_um":-248.6,"moved_y_um":151.5},
                  {"actuator_x_um":-248.6,"actuator_y_um":151.5,"lateral_x_um":249.3,
                   "lateral_y_um":-151.8,"sigma_um":0.6,"residual_um":0.7,"s0_um":1202.8,
                   "moved_x_um":null,"moved_y_um":null}],
        "capture_ranges_m":[200.0,1000.0],"capture_before":[0.578,0.93],
        "capture_after":[0.793,1.0]})");
    a.as_object()["verdict"] = verdict;
    r.as_object()["alignment"] = a;
    return r;
}

TEST(LidarctlFocus, AlignSendsItsOptionsAndShowsTheRoundsAndTheCapture) {
    for (const std::string verdict : {"aligned", "not_converged"}) {
        const std::string done = notification(
            "operation.done", json::object{{"operation", 5},
                                           {"kind", "align"},
                                           {"ok", true},
                                           {"result", canned_alignment(verdict)}});
        FakeServer server({
            {"events.subscribe", {}, parse(R"({"subscribed":[]})"), {}, {}, {}},
            {"focus.align", parse(R"({"max_rounds":2,"limit_um":15.0})"),
             parse(R"({"operation":5})"), {}, {done}, {}},
        });
        const CtlRun r = run_lidarctl({"--socket", server.path(), "focus", "align",
                                       "--max-rounds", "2", "--limit-um", "15"});
        SCOPED_TRACE(verdict);
        EXPECT_EQ(r.status, verdict == "aligned" ? 0 : 1) << r.err;
        EXPECT_THAT(r.out, HasSubstr("alignment:  " + verdict));
        EXPECT_THAT(r.out, HasSubstr("actuator fiber-stage"));
        EXPECT_THAT(r.out, HasSubstr("residual:   0.7 +- 0.6 um (limit 20.0 um)"));
        EXPECT_THAT(r.out, HasSubstr("scan 1:     offset (248.6, -151.5) um, |e| 291.1 +- 0.8 um "
                                     "at (0.0, 0.0) -> moved to (-248.6, 151.5)"));
        EXPECT_THAT(r.out, HasSubstr("capture at 200 m: 0.578 -> 0.793"));
        EXPECT_THAT(r.out, HasSubstr("lateral:    |offset| 21.4 +- 15.3 um"));
        if (verdict != "aligned") {
            EXPECT_THAT(r.err, HasSubstr("alignment not reached: verdict not_converged"));
        }
        EXPECT_SCRIPT_FOLLOWED(server);
    }
}

TEST(LidarctlFocus, HistoryShowsTheOperationAndTheLateralColumn) {
    json::value cal = canned_calibration();
    cal.as_object()["operation"] = "calibrate";
    cal.as_object()["lateral"] = parse(R"({"offset_um":292.2,"sigma_um":1.7,"upper_um":295.0,
        "note":"z scans"})");
    json::object history{{"calibrations", json::array{canned_alignment("aligned"), cal}}};
    FakeServer server({{"focus.history", json::object{}, history, {}, {}, {}}});
    const CtlRun r = run_lidarctl({"--socket", server.path(), "focus", "history"});
    EXPECT_EQ(r.status, 0) << r.err;
    EXPECT_THAT(r.out, HasSubstr("operation"));
    EXPECT_THAT(r.out, HasSubstr("lateral_um"));
    EXPECT_THAT(r.out, HasSubstr("align "));
    EXPECT_THAT(r.out, HasSubstr("0.7+-0.6 aligned (2 scans)"));
    EXPECT_THAT(r.out, HasSubstr("calibrate "));
    EXPECT_THAT(r.out, HasSubstr("|e| 292.2+-1.7"));
    EXPECT_SCRIPT_FOLLOWED(server);
}

TEST(LidarctlFocus, CalibrationThatFailsExitsOne) {
    const std::string done =
        notification("operation.done", parse(R"({"operation":4,"kind":"calibrate","ok":false,
            "error":{"code":-32005,"message":"calibration cancelled"}})"));
    FakeServer server({
        {"events.subscribe", {}, parse(R"({"subscribed":[]})"), {}, {}, {}},
        {"focus.calibrate", json::object{}, parse(R"({"operation":4})"), {}, {done}, {}},
    });
    const CtlRun r = run_lidarctl({"--socket", server.path(), "focus", "calibrate"});
    EXPECT_EQ(r.status, 1);
    EXPECT_THAT(
        r.err,
        HasSubstr("focus.calibrate: calibration cancelled (JSON-RPC error -32005, cancelled)"));
    EXPECT_SCRIPT_FOLLOWED(server);
}

TEST(LidarctlErrors, DaemonErrorExitsOneWithItsMessage) {
    FakeServer server({{"laser.start",
                        parse(R"({"rate_hz":20.0})"),
                        nullptr,
                        proto::RpcError{proto::kSafetyInterlock, "laser inhibited", std::nullopt},
                        {},
                        {}}});
    const CtlRun r = run_lidarctl({"--socket", server.path(), "laser", "start", "--rate-hz", "20"});
    EXPECT_EQ(r.status, 1);
    EXPECT_EQ(r.out, "");
    EXPECT_THAT(
        r.err, HasSubstr("laser.start: laser inhibited (JSON-RPC error -32004, safety interlock)"));
    EXPECT_SCRIPT_FOLLOWED(server);
}

TEST(LidarctlErrors, UsageErrorsExitTwoWithoutConnecting) {
    // No daemon at all: a usage error must be reported before any connection is tried.
    const std::string nowhere = ::testing::TempDir() + "lidarctl_no_daemon.sock";
    const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
        {{"fly"}, "unknown command 'fly'"},
        {{"stage", "jump"}, "stage: unknown subcommand 'jump'"},
        {{"stage"}, "stage: needs a subcommand"},
        {{"--frobnicate", "status"}, "--frobnicate: unknown option"},
        {{"stage", "move", "12x"}, "POS_UM: '12x' is not a number"},
        {{"stage", "move"}, "usage: lidarctl stage move POS_UM"},
        {{"stage", "move", "1", "2"}, "usage: lidarctl stage move POS_UM"},
        {{"status", "--rate-hz", "5"}, "--rate-hz: not an option of 'status'"},
        {{"acquire", "--shots", "0"}, "--shots: '0' is not a whole number >= 1"},
        {{"focus", "calibrate", "--positions-um", "1,,2"}, "--positions-um: empty item"},
        {{"focus", "set-target", "best"}, "focus target 'best' is not one of"},
        {{"focus", "set-target", "given-q"}, "--target-q-um: required by the given-q target"},
        {{"model", "efficiency"}, "--z-m: required (ranges in metres"},
        {{"stage", "halt", "--axis"}, "--axis: needs a value"},
        {{"--timeout-s", "-1", "status"}, "--timeout-s: must be in (0, 1e6] s"},
        // The names without a unit are gone.
        {{"laser", "start", "--rate", "5"}, "--rate: unknown option"},
        {{"focus", "calibrate", "--positions", "1,2"}, "--positions: unknown option"},
        {{"model", "efficiency", "--z", "10"}, "--z: unknown option"},
        {{"--timeout", "1", "status"}, "--timeout: unknown option"},
        {{"--timeout-s", "1", "--timeout-s", "2", "status"}, "--timeout-s: given more than once"},
        {{}, "no command given"},
    };
    for (const auto& [args, message] : cases) {
        std::vector<std::string> full{"--socket", nowhere};
        full.insert(full.end(), args.begin(), args.end());
        const CtlRun r = run_lidarctl(full);
        EXPECT_EQ(r.status, 2) << testing::PrintToString(args) << ": " << r.err;
        EXPECT_THAT(r.err, HasSubstr(message)) << testing::PrintToString(args);
        EXPECT_THAT(r.err, ::testing::Not(HasSubstr("cannot connect")))
            << testing::PrintToString(args);
    }
}

TEST(LidarctlErrors, MissingSocketExitsTwoNamingIt) {
    const std::string missing = ::testing::TempDir() + "lidarctl_missing_daemon.sock";
    const CtlRun r = run_lidarctl({"--socket", missing, "status"});
    EXPECT_EQ(r.status, 2);
    EXPECT_THAT(r.err, HasSubstr("cannot connect to " + missing + ": No such file or directory"));

    const CtlRun from_env = run_lidarctl({"version"}, missing);
    EXPECT_EQ(from_env.status, 2);
    EXPECT_THAT(from_env.err, HasSubstr("cannot connect to " + missing));
}

TEST(LidarctlErrors, VersionNamesThePackageVersionAndCommitWithoutADaemon) {
    const CtlRun r = run_lidarctl({"--version", "--socket", "/nonexistent/api.sock"});
    EXPECT_EQ(r.status, 0) << r.err;
    EXPECT_EQ(r.out, lidar::version_line("lidarctl") + "\n");
    EXPECT_THAT(r.out, HasSubstr(" (git "));
}

TEST(LidarctlErrors, HelpExitsZero) {
    const CtlRun r = run_lidarctl({"--help"});
    EXPECT_EQ(r.status, 0);
    EXPECT_THAT(r.out, HasSubstr("focus calibrate [--positions-um A,B,C]"));
    EXPECT_THAT(r.out, HasSubstr("--no-wait"));
}

TEST(LidarctlNoWait, ReturnsAtOnceWithTheOperationId) {
    // No subscription and no move_done: lidarctl must not wait for one.
    FakeServer server({{"stage.move",
                        parse(R"({"position_um":250.0})"),
                        parse(R"({"operation":9})"),
                        {},
                        {},
                        {}}});
    const CtlRun r = run_lidarctl({"--socket", server.path(), "--no-wait", "stage", "move", "250"},
                                  std::nullopt, std::chrono::seconds(5));
    EXPECT_EQ(r.status, 0) << r.err;
    EXPECT_EQ(r.out, "operation 9 started\n");
    EXPECT_EQ(methods_of(server), std::vector<std::string>{"stage.move"});
    EXPECT_SCRIPT_FOLLOWED(server);

    FakeServer json_server({{"acquire.profile",
                             parse(R"({"shots":100,"record":false})"),
                             parse(R"({"operation":10})"),
                             {},
                             {},
                             {}}});
    const CtlRun j = run_lidarctl({"--socket", json_server.path(), "--no-wait", "--json", "acquire",
                                   "--shots", "100", "--no-record"});
    EXPECT_EQ(j.status, 0) << j.err;
    EXPECT_EQ(parse(j.out), parse(R"({"operation":10})"));
    EXPECT_SCRIPT_FOLLOWED(json_server);
}

TEST(LidarctlModel, EfficiencyPrintsATable) {
    FakeServer server({{"model.efficiency",
                        parse(R"({"z_m":[10.0,100.0],"q_um":25.0})"),
                        parse(R"({"z_m":[10.0,100.0],"eta":[0.125,0.875],"q_um":25.0})"),
                        {},
                        {},
                        {}}});
    const CtlRun r = run_lidarctl(
        {"--socket", server.path(), "model", "efficiency", "--z-m", "10,100", "--q-um", "25"});
    EXPECT_EQ(r.status, 0) << r.err;
    EXPECT_EQ(r.out, "# q = 25.000 um\nz_m eta\n10.0 0.125000\n100.0 0.875000\n");
    EXPECT_SCRIPT_FOLLOWED(server);
}

}  // namespace
}  // namespace lidar::ctl_test
