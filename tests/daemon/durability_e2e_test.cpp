// lidar-focusd end to end: "done" means durable. A record reported complete is on disk
// (kill -9 right after cannot lose it), a full disk reaches the client and loses nothing,
// and files that are not what they claim (a directory, a FIFO, /dev/zero, a second daemon's
// socket) stop the start with one line instead of a crash or a hang.
#include <gtest/gtest.h>
#include <sys/mount.h>
#include <sys/stat.h>

#include <boost/json.hpp>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>

#include "e2e_support.hpp"

namespace {

using namespace lidar::e2e;
namespace json = boost::json;
namespace fs = std::filesystem;
using namespace std::chrono_literals;

const std::string kDaemon = std::string(LIDAR_BIN_DIR) + "/lidar-focusd";

bool sim_action(Client& c, const std::string& action, json::object params) {
    params["action"] = action;
    return c.call("sim.control", std::move(params)).contains("result");
}

json::object small_calibration() {
    json::object p;
    p["positions_um"] = json::array{600.0, 1100.0, 1600.0, 2100.0};
    p["shots_per_position"] = 4000;
    return p;
}

// Runs the daemon to its exit (at most 20 s: `timeout` answers 124 for one that hangs) and
// returns its exit status; its output goes to `log`.
int run_to_exit(const std::string& args, const fs::path& log) {
    const std::string cmd = "timeout 20 " + kDaemon + " " + args + " >" + log.string() + " 2>&1";
    const int rc = std::system(cmd.c_str());
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

std::string read_text(const fs::path& p) {
    std::ifstream in(p);
    return std::string(std::istreambuf_iterator<char>(in), {});
}

std::size_t history_size(Client& c) {
    return result(c.call("focus.history")).at("calibrations").as_array().size();
}

TEST(Durability, ACalibrationReportedDoneSurvivesKillNine) {
    const auto dir = temp_dir("durable-kill");
    {
        // Profiles not recorded: the calibration record is the one write that waits.
        Daemon d(dir, {"--set", "acquisition.record=false"});
        Client c(d.socket());
        ASSERT_TRUE(c.connected()) << d.log();
        prepare(c);
        json::object slow;
        slow["delay_s"] = 3.0;  // every write waits 3 s first: an SD card's fsync on a bad day
        ASSERT_TRUE(sim_action(c, "set_disk_delay", slow));
        const auto id = operation_of(c.call("focus.calibrate", small_calibration()));
        const auto done = c.wait_note("operation.done", id, 120s);
        ASSERT_TRUE(done) << d.log();
        const auto& p = done->at("params").as_object();
        ASSERT_TRUE(p.contains("result")) << json::serialize(p);
        EXPECT_TRUE(p.at("result").as_object().at("persisted").as_bool()) << json::serialize(p);
        d.kill_now();  // SIGKILL the moment it said done
    }
    Daemon again(dir);
    Client c(again.socket());
    ASSERT_TRUE(c.connected()) << again.log();
    EXPECT_EQ(history_size(c), 1U);
    EXPECT_EQ(again.terminate(), 0);
}

// An inhibit, a cancel or a disarm that comes while a finished calibration's record is
// being written stops nothing (the laser is already off) and does not report as failed a
// record that lands on disk.
TEST(Durability, ACalibrationBeingSavedIsNotFailedByALateInterlock) {
    const auto dir = temp_dir("durable-saving");
    Daemon d(dir, {"--set", "acquisition.record=false"});
    Client c(d.socket());
    ASSERT_TRUE(c.connected()) << d.log();
    prepare(c);
    json::object slow;
    slow["delay_s"] = 2.0;  // every write waits 2 s: the window in which the record is saved
    ASSERT_TRUE(sim_action(c, "set_disk_delay", slow));
    const auto id = operation_of(c.call("focus.calibrate", small_calibration()));
    // The scan is measured (the fit or the target move ran) and a write waits: the record's.
    bool saving = false;
    for (int i = 0; i < 3000 && !saving; ++i) {
        const auto st = result(c.call("status.get"));
        if (st.at("operation").is_null()) break;
        const std::string step(st.at("operation").as_object().at("step").as_string());
        saving = st.at("pending_writes").as_int64() >= 1 &&
                 (step == "fitting" || step == "moving to the target");
        if (!saving) std::this_thread::sleep_for(10ms);
    }
    ASSERT_TRUE(saving) << d.log();
    json::object on;
    on["value"] = true;
    ASSERT_TRUE(sim_action(c, "set_inhibit", on));
    json::object which;
    which["operation"] = id;
    EXPECT_FALSE(result(c.call("focus.cancel", which)).at("cancelled").as_bool());
    const auto done = c.wait_note("operation.done", id, 30s);
    ASSERT_TRUE(done) << d.log();
    const auto& p = done->at("params").as_object();
    ASSERT_TRUE(p.at("ok").as_bool()) << json::serialize(p);
    EXPECT_TRUE(p.at("result").as_object().at("persisted").as_bool());
    d.kill_now();
    Daemon again(dir);
    Client c2(again.socket());
    ASSERT_TRUE(c2.connected()) << again.log();
    EXPECT_EQ(history_size(c2), 1U);
    EXPECT_EQ(again.terminate(), 0);
}

// A full disk (injected): the client hears of it in the result, a storage.error event and
// status.get; nothing is dropped, and once there is space again every write lands.
TEST(Durability, AFullDiskReachesTheClientAndNothingIsLost) {
    const auto dir = temp_dir("durable-full");
    {
        Daemon d(dir);
        Client c(d.socket());
        ASSERT_TRUE(c.connected()) << d.log();
        prepare(c);
        json::object full;
        full["value"] = true;
        ASSERT_TRUE(sim_action(c, "set_disk_full", full));
        json::object shots;
        shots["shots"] = 200;
        const auto acq = operation_of(c.call("acquire.profile", shots));
        const auto acq_done = c.wait_note("operation.done", acq, 30s);
        ASSERT_TRUE(acq_done) << d.log();
        const auto& ar = acq_done->at("params").as_object().at("result").as_object();
        EXPECT_TRUE(ar.at("file").is_null());
        ASSERT_TRUE(ar.at("file_error").is_string()) << json::serialize(ar);
        EXPECT_NE(std::string(ar.at("file_error").as_string()).find("space"), std::string::npos);
        const auto error_note = c.wait_note("storage.error", std::nullopt, 10s);
        ASSERT_TRUE(error_note);

        // Two calibrations on the full disk: neither write may stand in for the other.
        for (int i = 0; i < 2; ++i) {
            const auto cal = operation_of(c.call("focus.calibrate", small_calibration()));
            const auto cal_done = c.wait_note("operation.done", cal, 120s);
            ASSERT_TRUE(cal_done) << d.log();
            const auto& cr = cal_done->at("params").as_object().at("result").as_object();
            EXPECT_FALSE(cr.at("persisted").as_bool()) << json::serialize(cr);
            EXPECT_TRUE(cr.at("persist_error").is_string());
        }
        auto status = result(c.call("status.get"));
        EXPECT_GE(status.at("unsaved_writes").as_int64(), 3) << json::serialize(status);
        EXPECT_TRUE(status.at("storage_error").is_string());
        EXPECT_EQ(history_size(c), 2U);  // in memory, not lost

        full["value"] = false;
        ASSERT_TRUE(sim_action(c, "set_disk_full", full));
        ASSERT_TRUE(c.wait_note("storage.written", std::nullopt, 40s));
        // Every waiting write lands with the next retry (at most 30 s after the disk frees).
        for (int i = 0; i < 400; ++i) {
            status = result(c.call("status.get"));
            if (status.at("unsaved_writes").as_int64() == 0) break;
            std::this_thread::sleep_for(100ms);
        }
        EXPECT_EQ(status.at("unsaved_writes").as_int64(), 0) << json::serialize(status);
        EXPECT_TRUE(status.at("storage_error").is_null());
        d.kill_now();
    }
    std::size_t profiles = 0;
    for (const auto& e : fs::directory_iterator(dir / "state" / "profiles"))
        profiles += e.path().filename().string().front() != '.' ? 1U : 0U;
    EXPECT_GE(profiles, 1U);
    Daemon again(dir);
    Client c(again.socket());
    ASSERT_TRUE(c.connected()) << again.log();
    EXPECT_EQ(history_size(c), 2U);
    EXPECT_EQ(again.terminate(), 0);
}

// The same on a real full file system: a small tmpfs as the state directory.
TEST(Durability, ARealFullFileSystemLosesNothing) {
    const auto dir = temp_dir("durable-tmpfs");
    const auto state = dir / "state";
    fs::create_directories(state);
    if (::mount("tmpfs", state.c_str(), "tmpfs", 0, "size=512k") != 0)
        GTEST_SKIP() << "cannot mount a tmpfs here (needs root): " << std::strerror(errno);
    struct Unmount {
        fs::path path;
        ~Unmount() { ::umount2(path.c_str(), MNT_DETACH); }
    } unmount{state};
    {
        Daemon d(dir);
        Client c(d.socket());
        ASSERT_TRUE(c.connected()) << d.log();
        prepare(c);
        // Fill what is left.
        {
            std::ofstream filler(state / "filler", std::ios::binary);
            const std::string block(4096, 'x');
            while (filler.write(block.data(), static_cast<std::streamsize>(block.size())) &&
                   filler.flush()) {
            }
        }
        const auto cal = operation_of(c.call("focus.calibrate", small_calibration()));
        const auto done = c.wait_note("operation.done", cal, 120s);
        ASSERT_TRUE(done) << d.log();
        const auto& r = done->at("params").as_object().at("result").as_object();
        EXPECT_FALSE(r.at("persisted").as_bool()) << json::serialize(r);
        ASSERT_TRUE(c.wait_note("storage.error", std::nullopt, 10s));
        fs::remove(state / "filler");
        ASSERT_TRUE(c.wait_note("storage.written", std::nullopt, 40s)) << d.log();
        EXPECT_EQ(d.terminate(), 0);
    }
    Daemon again(dir);
    Client c(again.socket());
    ASSERT_TRUE(c.connected()) << again.log();
    EXPECT_GE(history_size(c), 1U);
    EXPECT_EQ(again.terminate(), 0);
}

TEST(Durability, TemporariesOfAnInterruptedWriteAreRemovedAtStart) {
    const auto dir = temp_dir("durable-tmp");
    fs::create_directories(dir / "state");
    { std::ofstream(dir / "state" / ".stage.json.tmp.4242.0") << "{\"form"; }
    Daemon d(dir);
    Client c(d.socket());
    ASSERT_TRUE(c.connected()) << d.log();
    EXPECT_FALSE(fs::exists(dir / "state" / ".stage.json.tmp.4242.0"));
    EXPECT_EQ(d.terminate(), 0);
}

TEST(Durability, AStateFileThatIsNotAFileStopsTheStartWithOneLine) {
    for (const std::string kind : {"directory", "fifo", "dev-zero"}) {
        SCOPED_TRACE(kind);
        const auto dir = temp_dir("durable-bad-" + kind);
        const auto state = dir / "state";
        fs::create_directories(state);
        const auto path = state / "calibrations.json";
        if (kind == "directory") fs::create_directories(path);
        if (kind == "fifo") {
            ASSERT_EQ(::mkfifo(path.c_str(), 0644), 0);
        }
        if (kind == "dev-zero") fs::create_symlink("/dev/zero", path);
        const int rc = run_to_exit("--simulate --socket " + (dir / "api.sock").string() +
                                       " --state-dir " + state.string(),
                                   dir / "log");
        const std::string log = read_text(dir / "log");
        EXPECT_EQ(rc, 1) << log;
        EXPECT_NE(log.find(path.string()), std::string::npos) << log;
        EXPECT_FALSE(fs::exists(dir / "api.sock")) << "served although its state is unreadable";
    }
}

// --check-config on a FIFO once hung, on /dev/zero grew without bound: exit 2 at once,
// one line naming the path.
TEST(Durability, CheckConfigRefusesAFileThatIsNotAFile) {
    const auto dir = temp_dir("durable-check-fifo");
    fs::create_directories(dir);
    const auto fifo = dir / "lidar-focusd.toml";
    ASSERT_EQ(::mkfifo(fifo.c_str(), 0644), 0);
    const auto zero = dir / "zero.toml";
    fs::create_symlink("/dev/zero", zero);
    for (const auto& path : {fifo, zero, dir}) {
        SCOPED_TRACE(path.string());
        EXPECT_EQ(run_to_exit("--check-config " + path.string(), dir / "log"), 2);
        const std::string log = read_text(dir / "log");
        EXPECT_NE(log.find(path.string()), std::string::npos) << log;
        EXPECT_NE(log.find("not a regular file"), std::string::npos) << log;
    }
}

TEST(Durability, ASecondDaemonIsRefusedAndTheFirstKeepsServing) {
    const auto dir = temp_dir("durable-second");
    Daemon first(dir);
    Client c(first.socket());
    ASSERT_TRUE(c.connected()) << first.log();
    // Same socket, another state directory: it must not delete the live socket.
    const int same_socket = run_to_exit("--simulate --socket " + first.socket() +
                                            " --state-dir " + (dir / "other-state").string(),
                                        dir / "second.log");
    EXPECT_EQ(same_socket, 1) << read_text(dir / "second.log");
    EXPECT_NE(read_text(dir / "second.log").find("answers on"), std::string::npos);
    // Same state directory, another socket.
    const int same_state = run_to_exit("--simulate --socket " + (dir / "other.sock").string() +
                                           " --state-dir " + (dir / "state").string(),
                                       dir / "third.log");
    EXPECT_EQ(same_state, 1) << read_text(dir / "third.log");
    EXPECT_NE(read_text(dir / "third.log").find("in use by another"), std::string::npos);
    Client again(first.socket());
    ASSERT_TRUE(again.connected());
    EXPECT_TRUE(again.call("status.get").contains("result"));
    EXPECT_EQ(first.terminate(), 0);
}

TEST(Durability, CheckConfigReadsTheOperatorTokenFile) {
    const auto dir = temp_dir("durable-token");
    fs::create_directories(dir);
    const auto token = dir / "token";
    const std::string base = "--check-config " + std::string(LIDAR_SOURCE_DIR) +
                             "/config/examples/sim.toml --set api.tcp_enabled=true "
                             "--set api.operator_token_file=" +
                             token.string();
    EXPECT_EQ(run_to_exit(base, dir / "log"), 2) << "missing token file";
    EXPECT_NE(read_text(dir / "log").find(token.string()), std::string::npos) << read_text(dir / "log");
    { std::ofstream(token) << "0123456789abcdef0123\n"; }
    for (const mode_t mode : {0644U, 0666U, 0604U}) {
        ::chmod(token.c_str(), mode);
        EXPECT_EQ(run_to_exit(base, dir / "log"), 2) << "mode " << std::oct << mode;
        EXPECT_NE(read_text(dir / "log").find("others"), std::string::npos) << read_text(dir / "log");
    }
    ::chmod(token.c_str(), 0600);
    EXPECT_EQ(run_to_exit(base, dir / "log"), 0) << read_text(dir / "log");
    ::chmod(token.c_str(), 0640);
    EXPECT_EQ(run_to_exit(base, dir / "log"), 0) << read_text(dir / "log");
}

}  // namespace
