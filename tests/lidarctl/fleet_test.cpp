// lidarctl fleet against a real Mosquitto broker (tests/support/mosquitto_broker.hpp): the
// retained Homie trees of instruments published as a daemon publishes them (lidar::mqtt's
// Device and Client) or by mosquitto_pub, read by the real build/bin/lidarctl; its table,
// its JSON, --watch, the user name and password, and its errors for bad addresses and for
// brokers that are absent or silent.
#include <arpa/inet.h>
#include <fcntl.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/json.hpp>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <lidar/mqtt/client.hpp>
#include <lidar/mqtt/homie.hpp>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "../support/mosquitto_broker.hpp"
#include "lidarctl_run.hpp"

namespace lidar::ctl_test {
namespace {

namespace json = boost::json;
using lidar::testing::MosquittoBroker;
using ::testing::HasSubstr;
using ::testing::Not;
using namespace std::chrono_literals;

constexpr const char* kMosquittoPub = "/usr/bin/mosquitto_pub";
constexpr const char* kMosquittoPasswd = "/usr/bin/mosquitto_passwd";

std::string slurp(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
}

// An ISO 8601 UTC time `ago_s` seconds ago, as the daemon writes a calibration's time.
std::string iso_ago(int ago_s) {
    const std::time_t t = std::time(nullptr) - ago_s;
    std::tm tm{};
    gmtime_r(&t, &tm);
    char buf[32];
    std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
    return buf;
}

// A program run to its end (mosquitto_pub, mosquitto_passwd); its exit status, -1 when it
// could not start or did not end within 10 s.
int run_program(const std::vector<std::string>& args) {
    std::vector<std::string> storage = args;
    std::vector<char*> argv;
    for (std::string& a : storage) argv.push_back(a.data());
    argv.push_back(nullptr);
    pid_t pid = 0;
    if (posix_spawn(&pid, argv[0], nullptr, nullptr, argv.data(), environ) != 0) return -1;
    const auto deadline = std::chrono::steady_clock::now() + 10s;
    int status = 0;
    while (::waitpid(pid, &status, WNOHANG) != pid) {
        if (std::chrono::steady_clock::now() > deadline) {
            ::kill(pid, SIGKILL);
            ::waitpid(pid, &status, 0);
            return -1;
        }
        std::this_thread::sleep_for(5ms);
    }
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

int mosquitto_pub(int port, const std::string& topic, const std::string& payload,
                  const std::vector<std::string>& more = {}) {
    std::vector<std::string> args{kMosquittoPub, "-h",   "127.0.0.1", "-p", std::to_string(port),
                                  "-q",          "1",    "-r",        "-t", topic,
                                  "-m",          payload};
    args.insert(args.end(), more.begin(), more.end());
    return run_program(args);
}

// Publishes `messages` through lidar::mqtt::Client, as the daemon's bridge publishes its
// birth: publish_now, in their order (publish() would send waiting retained values by topic).
// Returns once the broker has them all: the last comes back on a subscription, and a broker
// handles one client's messages in their order.
bool publish_through_client(int port, const std::vector<mqtt::Message>& messages) {
    boost::asio::io_context io;
    mqtt::ClientOptions options;
    options.port = port;
    options.log_name = "test publisher";
    mqtt::Client client(io, options);
    const mqtt::Message& last = messages.back();
    bool done = false;
    bool sent = true;
    client.on_connect = [&] {
        client.subscribe(last.topic, 1);
        for (const mqtt::Message& m : messages) sent &= client.publish_now(m);
    };
    client.on_message = [&](const std::string& topic, const std::string& payload) {
        if (topic == last.topic && payload == last.payload) {
            done = true;
            io.stop();
        }
    };
    // The connect runs on a thread of its own, which gives the loop no work meanwhile.
    const auto work = boost::asio::make_work_guard(io);
    client.start();
    io.run_for(10s);
    client.stop();
    return done && sent;
}

// The whole retained tree of one instrument, as its daemon publishes it from a status.get
// result, with its Homie $state last.
std::vector<mqtt::Message> instrument_tree(const std::string& id, const std::string& name,
                                           const json::object& status,
                                           std::string_view homie_state) {
    mqtt::DeviceOptions options;
    options.id = id;
    options.name = name;
    mqtt::Device device(options);
    std::vector<mqtt::Message> out = device.attributes();
    const double now = static_cast<double>(std::time(nullptr));
    for (mqtt::Message& m : device.values(status, now, true)) out.push_back(std::move(m));
    out.push_back(device.state(homie_state));
    return out;
}

json::object ready_status() {
    json::object s = json::parse(R"({"state":"idle","fault":null,"simulated":true,
        "uptime_s":100.0,
        "stage":{"axes":[{"axis":"z","position_um":1234.5,"trusted":true,"moving":false}]},
        "laser":{"armed":false,"firing":false,"inhibited":false,"rate_hz":20.0,"pulses":0},
        "calibration":{"s0_um":1234.5,"sigma_um":3.4,"verdict":"ok"},
        "monitor":{"enabled":true,"alarm":false}})")
                         .as_object();
    s["calibration"].as_object()["time"] = iso_ago(3600);
    return s;
}

json::object faulted_status() {
    return json::parse(R"({"state":"fault","fault":{"message":"stage z: stalled"},
        "simulated":false,"laser":{"armed":false,"firing":false,"inhibited":true},
        "calibration":null,"monitor":{"enabled":false,"alarm":false}})")
        .as_object();
}

// Two instruments: lidar-a calibrated and up, lidar-b in fault and lost (its last will).
bool publish_two_instruments(int port) {
    std::vector<mqtt::Message> all = instrument_tree("lidar-a", "Lidar A", ready_status(), "ready");
    for (mqtt::Message& m : instrument_tree("lidar-b", "Lidar B", faulted_status(), "lost"))
        all.push_back(std::move(m));
    return publish_through_client(port, all);
}

std::string address(const MosquittoBroker& broker) {
    return "127.0.0.1:" + std::to_string(broker.port());
}

// The columns of the table line of instrument `id` (they are two spaces or more apart).
std::vector<std::string> row_of(const std::string& table, const std::string& id) {
    std::istringstream lines(table);
    std::string line;
    while (std::getline(lines, line)) {
        if (line.rfind(id + " ", 0) != 0) continue;
        std::vector<std::string> columns;
        const std::regex gap(" {2,}");
        for (std::sregex_token_iterator it(line.begin(), line.end(), gap, -1), end; it != end; ++it)
            columns.push_back(*it);
        return columns;
    }
    return {};
}

#define SKIP_WITHOUT_MOSQUITTO()                                                       \
    do {                                                                               \
        if (!MosquittoBroker::available()) GTEST_SKIP() << MosquittoBroker::missing(); \
        if (::access(kMosquittoPub, X_OK) != 0)                                        \
            GTEST_SKIP() << kMosquittoPub                                              \
                         << " is not installed (apt-get install mosquitto-clients)";   \
    } while (false)

TEST(LidarctlFleet, PrintsARowPerInstrumentWithItsLinkCalibrationAndAlarms) {
    SKIP_WITHOUT_MOSQUITTO();
    MosquittoBroker broker;
    ASSERT_EQ(broker.start(), "");
    ASSERT_TRUE(publish_two_instruments(broker.port())) << broker.log();

    const CtlRun r = run_lidarctl({"fleet", "--mqtt", address(broker)});
    ASSERT_EQ(r.status, 0) << r.err;
    EXPECT_EQ(r.err, "") << "nothing but the table: the client's log lines stay off";
    EXPECT_THAT(r.out, HasSubstr("INSTRUMENT"));
    const std::vector<std::string> a = row_of(r.out, "lidar-a");
    ASSERT_EQ(a.size(), 7U) << r.out;
    EXPECT_EQ(a[1], "up");
    EXPECT_EQ(a[2], "idle");
    EXPECT_EQ(a[3], "1234.5 +- 3.4");
    EXPECT_EQ(a[4], "ok");
    EXPECT_EQ(a[5], "60 min") << "calibrated an hour ago";
    EXPECT_EQ(a[6], "-");
    const std::vector<std::string> b = row_of(r.out, "lidar-b");
    ASSERT_EQ(b.size(), 7U) << r.out;
    EXPECT_EQ(b[1], "lost") << "its last will";
    EXPECT_EQ(b[2], "fault");
    EXPECT_EQ(b[3], "-") << "no calibration";
    EXPECT_EQ(b[6], "fault: stage z: stalled; laser inhibited");
    EXPECT_LT(r.elapsed, 5s) << "the retained values are in within the quiet time";
}

TEST(LidarctlFleet, JsonGivesTheSameValuesAsNumbers) {
    SKIP_WITHOUT_MOSQUITTO();
    MosquittoBroker broker;
    ASSERT_EQ(broker.start(), "");
    ASSERT_TRUE(publish_two_instruments(broker.port())) << broker.log();

    const CtlRun r = run_lidarctl({"--json", "fleet", "--mqtt", address(broker)});
    ASSERT_EQ(r.status, 0) << r.err;
    const json::value v = json::parse(r.out);
    ASSERT_TRUE(v.is_array()) << r.out;
    ASSERT_EQ(v.as_array().size(), 2U) << r.out;
    const json::object& a = v.as_array()[0].as_object();
    EXPECT_EQ(a.at("id"), "lidar-a");
    EXPECT_EQ(a.at("name"), "Lidar A");
    EXPECT_EQ(a.at("link"), "up");
    EXPECT_EQ(a.at("state"), "idle");
    EXPECT_DOUBLE_EQ(a.at("s0_um").to_number<double>(), 1234.5);
    EXPECT_DOUBLE_EQ(a.at("sigma_um").to_number<double>(), 3.4);
    EXPECT_EQ(a.at("verdict"), "ok");
    EXPECT_NEAR(a.at("calibration_age_s").to_number<double>(), 3600.0, 30.0);
    EXPECT_TRUE(a.at("alarms").as_array().empty());
    const json::object& b = v.as_array()[1].as_object();
    EXPECT_EQ(b.at("id"), "lidar-b");
    EXPECT_EQ(b.at("link"), "lost");
    EXPECT_EQ(b.at("state"), "fault");
    EXPECT_TRUE(b.at("s0_um").is_null());
    EXPECT_TRUE(b.at("calibration_age_s").is_null());
    EXPECT_EQ(b.at("alarms"), json::parse(R"(["fault: stage z: stalled","laser inhibited"])"));
}

TEST(LidarctlFleet, ReadsWhatAnotherPublisherRetainedUnderItsPrefix) {
    SKIP_WITHOUT_MOSQUITTO();
    MosquittoBroker broker;
    ASSERT_EQ(broker.start(), "");
    const int p = broker.port();
    ASSERT_EQ(mosquitto_pub(p, "homie/x1/$name", "X one"), 0) << broker.log();
    ASSERT_EQ(mosquitto_pub(p, "homie/x1/instrument/state", "armed"), 0);
    ASSERT_EQ(mosquitto_pub(p, "homie/x1/calibration/s0", "1234.5"), 0);
    ASSERT_EQ(mosquitto_pub(p, "homie/x1/calibration/sigma", "2.0"), 0);
    ASSERT_EQ(mosquitto_pub(p, "homie/x1/calibration/verdict", "ok"), 0);
    ASSERT_EQ(mosquitto_pub(p, "homie/x1/monitor/alarm", "true"), 0);
    ASSERT_EQ(mosquitto_pub(p, "homie/x1/monitor/message", "focus drift"), 0);
    ASSERT_EQ(mosquitto_pub(p, "homie/x1/$state", "ready"), 0);
    // Not instruments of the view: an ID Homie does not allow, another base topic.
    ASSERT_EQ(mosquitto_pub(p, "homie/Not_An_Id/$state", "ready"), 0);
    ASSERT_EQ(mosquitto_pub(p, "site/lab/x9/$state", "init"), 0);

    const CtlRun r = run_lidarctl({"fleet", "--mqtt", address(broker)});
    ASSERT_EQ(r.status, 0) << r.err;
    const std::vector<std::string> x1 = row_of(r.out, "x1");
    ASSERT_EQ(x1.size(), 7U) << r.out;
    EXPECT_EQ(x1[1], "up");
    EXPECT_EQ(x1[2], "armed");
    EXPECT_EQ(x1[3], "1234.5 +- 2.0");
    EXPECT_EQ(x1[5], "-") << "no calibration time, no age";
    EXPECT_EQ(x1[6], "monitor: focus drift");
    EXPECT_THAT(r.out, Not(HasSubstr("Not_An_Id")));
    EXPECT_THAT(r.out, Not(HasSubstr("x9")));

    const CtlRun other = run_lidarctl({"fleet", "--mqtt", address(broker), "--prefix", "site/lab"});
    ASSERT_EQ(other.status, 0) << other.err;
    const std::vector<std::string> x9 = row_of(other.out, "x9");
    ASSERT_EQ(x9.size(), 7U) << other.out;
    EXPECT_EQ(x9[1], "starting");
    EXPECT_THAT(other.out, Not(HasSubstr("x1")));
}

TEST(LidarctlFleet, SaysSoWhenNoInstrumentIsThere) {
    SKIP_WITHOUT_MOSQUITTO();
    MosquittoBroker broker;
    ASSERT_EQ(broker.start(), "");
    const CtlRun r = run_lidarctl({"fleet", "--mqtt", address(broker), "--prefix", "empty"});
    ASSERT_EQ(r.status, 0) << r.err;
    EXPECT_EQ(r.out, "no instrument under empty/ on " + address(broker) + "\n");
    const CtlRun j = run_lidarctl({"fleet", "--mqtt", address(broker), "--json"});
    ASSERT_EQ(j.status, 0) << j.err;
    EXPECT_EQ(j.out, "[]\n");
}

TEST(LidarctlFleet, BadAddressesAndOptionsAreUsageErrorsNamingTheValue) {
    struct Case {
        std::vector<std::string> args;
        std::string message;
    };
    const std::vector<Case> cases = {
        {{"fleet"}, "fleet: --mqtt HOST:PORT is required"},
        {{"fleet", "--mqtt", "127.0.0.1"}, "--mqtt: '127.0.0.1': no port"},
        {{"fleet", "--mqtt", "127.0.0.1:"}, "--mqtt: '127.0.0.1:': no port"},
        {{"fleet", "--mqtt", "127.0.0.1:0"}, "port '0' is not a number from 1 to 65535"},
        {{"fleet", "--mqtt", "127.0.0.1:65536"}, "port '65536' is not a number from 1 to 65535"},
        {{"fleet", "--mqtt", "127.0.0.1:x1883"}, "port 'x1883' is not a number from 1 to 65535"},
        {{"fleet", "--mqtt", "127.0.0.1:-1"}, "port '-1' is not a number from 1 to 65535"},
        {{"fleet", "--mqtt", ":1883"}, "--mqtt: ':1883': empty host"},
        {{"fleet", "--mqtt", "[]:1883"}, "--mqtt: '[]:1883': empty host"},
        {{"fleet", "--mqtt", "::1:1883"}, "an IPv6 address goes in brackets"},
        {{"fleet", "--mqtt", "[::1]1883"}, "':PORT' must follow the ']'"},
        {{"fleet", "--mqtt", "[::1:1883"}, "no ']' after the IPv6 address"},
        {{"fleet", "--mqtt", "h:1883", "--prefix", "homie/#"}, "--prefix: 'homie/#'"},
        {{"fleet", "--mqtt", "h:1883", "--password-file", "/dev/null"}, "only with --user"},
        {{"fleet", "--mqtt", "h:1883", "--user", "u", "--password-file", "/nonexistent/pw"},
         "--password-file: cannot read '/nonexistent/pw'"},
        {{"fleet", "--mqtt", "h:1883", "--tls-ca", "/nonexistent/ca.pem"},
         "--tls-ca: cannot read '/nonexistent/ca.pem'"},
        {{"fleet", "--mqtt", "h:1883", "--socket", "/tmp/x.sock"},
         "--socket: not an option of 'fleet'"},
        {{"status", "--mqtt", "h:1883"}, "--mqtt: not an option of 'status'"},
    };
    for (const Case& c : cases) {
        const CtlRun r = run_lidarctl(c.args);
        const std::string what = ::testing::PrintToString(c.args);
        EXPECT_EQ(r.status, 2) << what << ": " << r.err;
        EXPECT_THAT(r.err, HasSubstr("lidarctl: error: ")) << what;
        EXPECT_THAT(r.err, HasSubstr(c.message)) << what;
        EXPECT_EQ(r.out, "") << what;
    }
}

TEST(LidarctlFleet, NoBrokerOnThePortIsAConnectErrorAtOnce) {
    const int port = lidar::testing::free_port();
    ASSERT_NE(port, 0);
    const std::string at = "127.0.0.1:" + std::to_string(port);
    const CtlRun r = run_lidarctl({"fleet", "--mqtt", at, "--timeout-s", "2"});
    EXPECT_EQ(r.status, 2) << r.err;
    EXPECT_THAT(r.err,
                HasSubstr("lidarctl: error: cannot connect to the MQTT broker at " + at + ": "));
    EXPECT_THAT(r.err, HasSubstr("refused")) << "the reason libmosquitto gave";
    EXPECT_LT(r.elapsed, 2s) << "a refused connection does not wait for the timeout";
    EXPECT_EQ(r.out, "");
}

TEST(LidarctlFleet, ABrokerThatNeverAnswersIsAConnectErrorAfterTheTimeout) {
    // A listening socket that nobody accepts on: the TCP connection is made, the CONNACK
    // never comes.
    const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    ASSERT_GE(fd, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    socklen_t len = sizeof a;
    ASSERT_EQ(::bind(fd, reinterpret_cast<const sockaddr*>(&a), sizeof a), 0);
    ASSERT_EQ(::listen(fd, 4), 0);
    ASSERT_EQ(::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len), 0);
    const std::string at = "127.0.0.1:" + std::to_string(ntohs(a.sin_port));
    const CtlRun r = run_lidarctl({"fleet", "--mqtt", at, "--timeout-s", "1.5"});
    ::close(fd);
    EXPECT_EQ(r.status, 2) << r.err;
    EXPECT_THAT(r.err, HasSubstr("lidarctl: error: cannot connect to the MQTT broker at " + at +
                                 ": no answer within 1.5 s"));
    EXPECT_GE(r.elapsed, 1400ms);
    EXPECT_LT(r.elapsed, 4s);
}

TEST(LidarctlFleet, UserAndPasswordFileLogIn) {
    SKIP_WITHOUT_MOSQUITTO();
    if (::access(kMosquittoPasswd, X_OK) != 0)
        GTEST_SKIP() << kMosquittoPasswd << " is not installed";
    MosquittoBroker broker;
    const std::string passwd = broker.dir() + "/passwd";
    ASSERT_EQ(run_program({kMosquittoPasswd, "-b", "-c", passwd, "fleet", "s3cret"}), 0);
    ASSERT_EQ(broker.start({"allow_anonymous false", "password_file " + passwd}), "");
    ASSERT_EQ(
        mosquitto_pub(broker.port(), "homie/x1/$state", "ready", {"-u", "fleet", "-P", "s3cret"}),
        0)
        << broker.log();
    const std::string good = broker.dir() + "/good";
    const std::string bad = broker.dir() + "/bad";
    std::ofstream(good) << "s3cret\n";
    std::ofstream(bad) << "guess\n";

    const CtlRun r = run_lidarctl(
        {"fleet", "--mqtt", address(broker), "--user", "fleet", "--password-file", good});
    ASSERT_EQ(r.status, 0) << r.err;
    EXPECT_EQ(row_of(r.out, "x1").size(), 7U) << r.out;

    const CtlRun refused = run_lidarctl({"fleet", "--mqtt", address(broker), "--user", "fleet",
                                         "--password-file", bad, "--timeout-s", "5"});
    EXPECT_EQ(refused.status, 2) << refused.err;
    EXPECT_THAT(refused.err, HasSubstr("cannot connect to the MQTT broker at " + address(broker) +
                                       ": the broker refused the connection"));
    EXPECT_LT(refused.elapsed, 4s) << "a refusal does not heal: no retries until the timeout";
}

// lidarctl --watch as a child of the test, its output in files.
class Watcher {
  public:
    explicit Watcher(const std::vector<std::string>& args) {
        static int counter = 0;
        const std::string base = ::testing::TempDir() + "fleet_watch_" +
                                 std::to_string(::getpid()) + "_" + std::to_string(counter++);
        out_ = base + ".out";
        err_ = base + ".err";
        std::vector<std::string> storage{LIDARCTL_EXE};
        storage.insert(storage.end(), args.begin(), args.end());
        std::vector<char*> argv;
        for (std::string& a : storage) argv.push_back(a.data());
        argv.push_back(nullptr);
        posix_spawn_file_actions_t actions;
        posix_spawn_file_actions_init(&actions);
        posix_spawn_file_actions_addopen(&actions, 1, out_.c_str(), O_WRONLY | O_CREAT | O_TRUNC,
                                         0600);
        posix_spawn_file_actions_addopen(&actions, 2, err_.c_str(), O_WRONLY | O_CREAT | O_TRUNC,
                                         0600);
        if (posix_spawn(&pid_, argv[0], &actions, nullptr, argv.data(), environ) != 0) pid_ = -1;
        posix_spawn_file_actions_destroy(&actions);
    }
    ~Watcher() {
        if (pid_ > 0) {
            ::kill(pid_, SIGKILL);
            ::waitpid(pid_, nullptr, 0);
        }
        std::remove(out_.c_str());
        std::remove(err_.c_str());
    }
    Watcher(const Watcher&) = delete;
    Watcher& operator=(const Watcher&) = delete;

    [[nodiscard]] bool started() const { return pid_ > 0; }
    [[nodiscard]] std::string out() const { return slurp(out_); }
    [[nodiscard]] std::string err() const { return slurp(err_); }
    // Waits until stdout holds `text`.
    [[nodiscard]] bool wait_for(const std::string& text,
                                std::chrono::milliseconds limit = 10s) const {
        const auto deadline = std::chrono::steady_clock::now() + limit;
        while (std::chrono::steady_clock::now() < deadline) {
            if (out().find(text) != std::string::npos) return true;
            std::this_thread::sleep_for(20ms);
        }
        return false;
    }
    // Sends `signal` and returns the exit status (-1: killed by a signal, or not within 5 s).
    int end(int signal) {
        ::kill(pid_, signal);
        const auto deadline = std::chrono::steady_clock::now() + 5s;
        int status = 0;
        while (::waitpid(pid_, &status, WNOHANG) != pid_) {
            if (std::chrono::steady_clock::now() > deadline) return -1;  // the destructor kills it
            std::this_thread::sleep_for(5ms);
        }
        pid_ = -1;
        return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    }

  private:
    std::string out_, err_;
    pid_t pid_ = -1;
};

std::string last_line(const std::string& out) {
    std::istringstream lines(out);
    std::string line, last;
    while (std::getline(lines, line)) {
        if (!line.empty()) last = line;
    }
    return last;
}

std::size_t count_time_lines(const std::string& out) {
    const std::regex time_line(R"(^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ$)");
    std::istringstream lines(out);
    std::string line;
    std::size_t n = 0;
    while (std::getline(lines, line)) {
        if (std::regex_match(line, time_line)) ++n;
    }
    return n;
}

TEST(LidarctlFleet, WatchPrintsAgainWhenSomethingChangedAndStopsOnSigterm) {
    SKIP_WITHOUT_MOSQUITTO();
    MosquittoBroker broker;
    ASSERT_EQ(broker.start(), "");
    const int p = broker.port();
    ASSERT_EQ(mosquitto_pub(p, "homie/x1/calibration/s0", "1234.5"), 0) << broker.log();
    ASSERT_EQ(mosquitto_pub(p, "homie/x1/$state", "ready"), 0);

    Watcher w({"fleet", "--mqtt", address(broker), "--watch"});
    ASSERT_TRUE(w.started());
    ASSERT_TRUE(w.wait_for("1234.5")) << w.out() << w.err();
    EXPECT_EQ(count_time_lines(w.out()), 1U) << w.out();

    // The same value again is no change: no new table.
    ASSERT_EQ(mosquitto_pub(p, "homie/x1/calibration/s0", "1234.5"), 0);
    std::this_thread::sleep_for(1500ms);
    EXPECT_EQ(count_time_lines(w.out()), 1U) << w.out();

    ASSERT_EQ(mosquitto_pub(p, "homie/x1/calibration/s0", "1300.3"), 0);
    ASSERT_EQ(mosquitto_pub(p, "homie/x2/$state", "lost"), 0);
    ASSERT_TRUE(w.wait_for("x2 ")) << w.out() << w.err();
    ASSERT_TRUE(w.wait_for("1300.3")) << w.out();
    const std::string out = w.out();
    EXPECT_GE(count_time_lines(out), 2U) << out;
    const std::string last_table = out.substr(out.rfind("INSTRUMENT"));
    EXPECT_EQ(row_of(last_table, "x2").at(1), "lost") << last_table;
    EXPECT_EQ(row_of(last_table, "x1").at(3), "1300.3") << last_table;

    EXPECT_EQ(w.end(SIGTERM), 0) << "SIGTERM ends --watch as planned: " << w.err();
    EXPECT_EQ(w.err(), "");
}

TEST(LidarctlFleet, WatchSurvivesTheBrokerGoingAwayAndStopsOnSigint) {
    SKIP_WITHOUT_MOSQUITTO();
    MosquittoBroker broker;
    ASSERT_EQ(broker.start(), "");
    ASSERT_EQ(mosquitto_pub(broker.port(), "homie/x1/$state", "ready"), 0) << broker.log();

    Watcher w({"--json", "fleet", "--mqtt", address(broker), "--watch"});
    ASSERT_TRUE(w.started());
    ASSERT_TRUE(w.wait_for("\"x1\"")) << w.out() << w.err();
    // One JSON document a line, with its time.
    const json::value first = json::parse(w.out().substr(0, w.out().find('\n')));
    EXPECT_TRUE(first.as_object().contains("time")) << w.out();
    EXPECT_EQ(first.at("instruments").at(0).at("link"), "up");

    broker.kill();
    const auto deadline = std::chrono::steady_clock::now() + 10s;
    while (w.err().find("lost") == std::string::npos && std::chrono::steady_clock::now() < deadline)
        std::this_thread::sleep_for(20ms);
    EXPECT_THAT(w.err(), HasSubstr("lidarctl: connection to the MQTT broker at " + address(broker) +
                                   " lost: "));
    // The broker comes back empty (no persistence): the instrument is gone from the view.
    ASSERT_EQ(broker.start(), "");
    ASSERT_TRUE(w.wait_for("\"instruments\":[]}", 15s)) << w.out() << w.err();
    ASSERT_EQ(mosquitto_pub(broker.port(), "homie/x3/$state", "ready"), 0);
    ASSERT_TRUE(w.wait_for("\"x3\"", 15s)) << w.out() << w.err();
    const std::string out = w.out();
    EXPECT_THAT(last_line(out), Not(HasSubstr("\"x1\""))) << out;
    EXPECT_THAT(w.err(),
                HasSubstr("connected to the MQTT broker at " + address(broker) + " again"));
    EXPECT_EQ(w.end(SIGINT), 0) << w.err();
}

}  // namespace
}  // namespace lidar::ctl_test
