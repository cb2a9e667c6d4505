// Fleet telemetry end to end (docs/MQTT.md): the real lidar-focusd against a real Mosquitto
// broker on a free loopback port, observed with Mosquitto's own clients (mosquitto_sub,
// mosquitto_pub) as independent peers. Skipped, with the reason, where Mosquitto is absent.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/stat.h>

#include <boost/json.hpp>
#include <cmath>
#include <mosquitto_broker.hpp>

#include "e2e_support.hpp"

namespace lidar::e2e {
namespace {

using lidar::testing::MosquittoBroker;
using Clock = std::chrono::steady_clock;

constexpr const char* kSub = "/usr/bin/mosquitto_sub";
constexpr const char* kPub = "/usr/bin/mosquitto_pub";
constexpr const char* kId = "raman-1";
const std::string kBase = std::string("homie/") + kId;

bool have_mosquitto() {
    return MosquittoBroker::available() && ::access(kSub, X_OK) == 0 && ::access(kPub, X_OK) == 0;
}

#define REQUIRE_MOSQUITTO()                                                                       \
    if (!have_mosquitto())                                                                        \
    GTEST_SKIP() << MosquittoBroker::missing() << " (and mosquitto-clients: mosquitto_sub, mosquitto_pub)"

// Runs a program to its end; its exit status.
int run(std::vector<std::string> args) {
    const pid_t pid = fork();
    if (pid == 0) {
        const int null = ::open("/dev/null", O_WRONLY);
        dup2(null, STDOUT_FILENO);
        dup2(null, STDERR_FILENO);
        std::vector<char*> argv;
        for (auto& a : args) argv.push_back(a.data());
        argv.push_back(nullptr);
        execv(argv[0], argv.data());
        _exit(127);
    }
    int status = 0;
    waitpid(pid, &status, 0);
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// One message as mosquitto_sub printed it ("%r %t %p": retained flag, topic, payload).
struct Seen {
    bool retained = false;
    std::string topic;
    std::string payload;
};

// mosquitto_sub as a child process, its output in a file read back by the test.
class Sub {
  public:
    Sub(const fs::path& dir, int port, std::string filter, std::vector<std::string> auth = {})
        : file_(dir / ("sub-" + std::to_string(count_++) + ".txt")) {
        std::vector<std::string> args = {kSub, "-h", "127.0.0.1", "-p", std::to_string(port), "-q", "1",
                                         "-F", "%r %t %p", "-t", std::move(filter)};
        args.insert(args.end(), auth.begin(), auth.end());
        const std::string out = file_.string();
        pid_ = fork();
        if (pid_ == 0) {
            const int fd = ::open(out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
            dup2(fd, STDOUT_FILENO);
            dup2(fd, STDERR_FILENO);
            std::vector<char*> argv;
            for (auto& a : args) argv.push_back(a.data());
            argv.push_back(nullptr);
            execv(argv[0], argv.data());
            _exit(127);
        }
        std::this_thread::sleep_for(300ms);  // subscribed
    }
    ~Sub() {
        ::kill(pid_, SIGKILL);
        int status = 0;
        waitpid(pid_, &status, 0);
    }
    std::vector<Seen> all() const {
        std::ifstream in(file_);
        std::vector<Seen> out;
        std::string line;
        while (std::getline(in, line)) {
            if (line.size() < 3 || (line[0] != '0' && line[0] != '1') || line[1] != ' ') continue;
            const auto space = line.find(' ', 2);
            Seen s;
            s.retained = line[0] == '1';
            s.topic = line.substr(2, space == std::string::npos ? std::string::npos : space - 2);
            s.payload = space == std::string::npos ? "" : line.substr(space + 1);
            out.push_back(std::move(s));
        }
        return out;
    }
    // The first message on `topic` (after `skip` of them) whose payload satisfies `ok`.
    std::optional<Seen> wait(const std::string& topic, std::chrono::milliseconds limit,
                             const std::function<bool(const std::string&)>& ok = {}) const {
        const auto until = Clock::now() + limit;
        do {
            for (const Seen& s : all()) {
                if (s.topic == topic && (!ok || ok(s.payload))) return s;
            }
            std::this_thread::sleep_for(50ms);
        } while (Clock::now() < until);
        return std::nullopt;
    }
    std::size_t count(const std::string& topic) const {
        std::size_t n = 0;
        for (const Seen& s : all()) n += s.topic == topic ? 1U : 0U;
        return n;
    }

  private:
    static inline int count_ = 0;
    fs::path file_;
    pid_t pid_ = -1;
};

void publish(int port, const std::string& topic, const std::string& payload,
             std::vector<std::string> auth = {}) {
    std::vector<std::string> args = {kPub, "-h", "127.0.0.1", "-p", std::to_string(port), "-q", "1",
                                     "-t", topic, "-m", payload};
    args.insert(args.end(), auth.begin(), auth.end());
    ASSERT_EQ(run(args), 0) << "mosquitto_pub " << topic;
}

std::vector<std::string> mqtt_args(int port, std::vector<std::string> more = {}) {
    std::vector<std::string> a = {"--set", "mqtt.enabled=true", "--set", std::string("mqtt.instrument_id=") + kId,
                                  "--set", "mqtt.port=" + std::to_string(port), "--set",
                                  "mqtt.keepalive_s=5"};
    a.insert(a.end(), more.begin(), more.end());
    return a;
}

fs::path secret_file(const fs::path& dir, const std::string& name, const std::string& text) {
    fs::create_directories(dir);
    const fs::path p = dir / name;
    std::ofstream(p) << text << "\n";
    fs::permissions(p, fs::perms::owner_read | fs::perms::owner_write);
    return p;
}

json::object parse_object(const std::string& payload) {
    boost::system::error_code ec;
    json::value v = json::parse(payload, ec);
    if (ec || !v.is_object()) return {};
    return v.as_object();
}

bool has_id(const std::string& payload, std::int64_t id) {
    const json::object o = parse_object(payload);
    return o.contains("id") && o.at("id").is_int64() && o.at("id").as_int64() == id;
}

// Arms the laser and acquires `n` short profiles, each to its operation.done.
void arm_and_acquire(Client& c, int n) {
    ASSERT_TRUE(c.call("laser.arm").contains("result"));
    for (int i = 0; i < n; ++i) {
        json::object p;
        p["shots"] = 2000;
        const json::object r = c.call("acquire.profile", p);
        ASSERT_TRUE(r.contains("result")) << json::serialize(r);
        ASSERT_TRUE(c.wait_note("operation.done", r.at("result").at("operation").as_int64(), 30s));
    }
}

TEST(Mqtt, BirthAndRetainedStateArriveAndFollowHomie) {
    REQUIRE_MOSQUITTO();
    MosquittoBroker broker;
    ASSERT_EQ(broker.start(), "");
    const fs::path dir = temp_dir("mqtt-birth");
    // What an earlier life of the instrument left on the broker: this one has no calibration
    // and no monitor cycle yet, so the birth clears them.
    publish(broker.port(), kBase + "/calibration/s0", "999.00", {"-r"});
    publish(broker.port(), kBase + "/monitor/drift", "7.00", {"-r"});
    Daemon d(dir, mqtt_args(broker.port()));
    // A subscriber that comes later gets the whole device from the retained messages.
    std::this_thread::sleep_for(1s);
    Sub late(dir, broker.port(), kBase + "/#");
    const auto state = late.wait(kBase + "/$state", 5s);
    ASSERT_TRUE(state) << d.log();
    EXPECT_TRUE(state->retained);
    EXPECT_EQ(state->payload, "ready");
    const auto homie = late.wait(kBase + "/$homie", 2s);
    ASSERT_TRUE(homie);
    EXPECT_EQ(homie->payload, "4.0.0");
    const auto nodes = late.wait(kBase + "/$nodes", 2s);
    ASSERT_TRUE(nodes);
    EXPECT_EQ(nodes->payload, "instrument,stage,laser,calibration,monitor,acquisition,events");
    // Every node's properties are announced with a datatype, and every retained value is of it.
    for (const std::string node : {"instrument", "stage", "laser", "monitor"}) {
        const auto props = late.wait(kBase + "/" + node + "/$properties", 2s);
        ASSERT_TRUE(props) << node;
        std::stringstream list(props->payload);
        std::string prop;
        while (std::getline(list, prop, ',')) {
            const auto type = late.wait(kBase + "/" + node + "/" + prop + "/$datatype", 2s);
            ASSERT_TRUE(type) << node << "/" << prop;
            EXPECT_TRUE(type->retained);
        }
    }
    const auto st = late.wait(kBase + "/instrument/state", 2s);
    ASSERT_TRUE(st);
    EXPECT_TRUE(st->retained);
    EXPECT_EQ(st->payload, "idle");
    EXPECT_EQ(late.wait(kBase + "/laser/armed", 2s)->payload, "false");
    EXPECT_EQ(late.wait(kBase + "/stage/z-trusted/$datatype", 2s)->payload, "boolean");
    EXPECT_EQ(late.wait(kBase + "/stage/z-position/$unit", 2s)->payload, "µm");
    EXPECT_EQ(late.count(kBase + "/calibration/s0"), 0U);
    EXPECT_EQ(late.count(kBase + "/monitor/drift"), 0U);
    // A change is published at once (within the status notification's second).
    Client c(d.socket());
    ASSERT_TRUE(c.call("laser.arm").contains("result"));
    EXPECT_TRUE(late.wait(kBase + "/laser/armed", 4s, [](const std::string& p) { return p == "true"; }));
    EXPECT_TRUE(late.wait(kBase + "/instrument/state", 4s, [](const std::string& p) { return p == "armed"; }));
    // A clean stop says so: $state disconnected, retained.
    EXPECT_EQ(d.terminate(), 0);
    EXPECT_TRUE(late.wait(kBase + "/$state", 3s, [](const std::string& p) { return p == "disconnected"; }));
    Sub after(dir, broker.port(), kBase + "/$state");
    const auto last = after.wait(kBase + "/$state", 3s);
    ASSERT_TRUE(last);
    EXPECT_EQ(last->payload, "disconnected");
    // Not the will: the broker saw a clean DISCONNECT.
    EXPECT_FALSE(late.wait(kBase + "/$state", 500ms, [](const std::string& p) { return p == "lost"; }))
        << broker.log();
}

TEST(Mqtt, ACalibrationsResultArrivesAsAnEventAndAsRetainedState) {
    REQUIRE_MOSQUITTO();
    MosquittoBroker broker;
    ASSERT_EQ(broker.start(), "");
    const fs::path dir = temp_dir("mqtt-calibration");
    std::vector<std::string> extra = mqtt_args(broker.port());
    for (const auto& a : quick_calibration()) extra.push_back(a);
    Daemon d(dir, extra);
    Sub sub(dir, broker.port(), kBase + "/#");
    Client c(d.socket());
    prepare(c);
    const json::object started = c.call("focus.calibrate");
    ASSERT_TRUE(started.contains("result")) << json::serialize(started);
    const auto op = started.at("result").at("operation").as_int64();
    const auto done = c.wait_note("operation.done", op, 120s);
    ASSERT_TRUE(done);
    const json::object& params = done->at("params").as_object();
    ASSERT_TRUE(params.at("ok").as_bool()) << json::serialize(params);
    const double s0 = params.at("result").at("s0_um").to_number<double>();
    const auto event = sub.wait(kBase + "/events/calibration", 5s);
    ASSERT_TRUE(event);
    EXPECT_FALSE(event->retained);
    const json::object e = parse_object(event->payload);
    ASSERT_TRUE(e.contains("s0_um")) << event->payload;
    EXPECT_DOUBLE_EQ(e.at("s0_um").to_number<double>(), s0);
    EXPECT_EQ(e.at("kind").as_string(), "calibrate");
    EXPECT_TRUE(e.at("ok").as_bool());
    EXPECT_TRUE(e.contains("seq") && e.contains("time"));
    // The birth clears the calibration's values (empty payloads: no calibration yet), and a
    // subscriber that connected before it sees those first: wait for the values.
    const auto set = [](const std::string& p) { return !p.empty(); };
    const auto retained = sub.wait(kBase + "/calibration/s0", 5s, set);
    ASSERT_TRUE(retained);
    EXPECT_NEAR(std::stod(retained->payload), s0, 0.006);
    EXPECT_TRUE(sub.wait(kBase + "/calibration/verdict", 2s, set));
    EXPECT_TRUE(sub.wait(kBase + "/calibration/age", 2s, set));
    // Each profile of the scan has its summary, with the signal at the configured ranges.
    const auto summary = sub.wait(kBase + "/acquisition/summary", 2s);
    ASSERT_TRUE(summary);
    const json::object s = parse_object(summary->payload);
    ASSERT_TRUE(s.contains("channels")) << summary->payload;
    EXPECT_EQ(s.at("ranges_m").as_array().size(), 4U);
    EXPECT_GT(s.at("shots").to_number<double>(), 0.0);
    const json::object& ch = s.at("channels").as_array().at(0).as_object();
    EXPECT_EQ(ch.at("signal").as_array().size(), 4U);
    EXPECT_TRUE(ch.contains("background"));
    EXPECT_GE(sub.count(kBase + "/acquisition/summary"), 3U);
    // The state events include the calibration's start and end.
    EXPECT_TRUE(sub.wait(kBase + "/events/state", 2s, [](const std::string& p) {
        return p.find("\"state\":\"calibrating\"") != std::string::npos;
    }));
}

TEST(Mqtt, AFaultIsAnEventAndPutsTheDeviceInAlertUntilCleared) {
    REQUIRE_MOSQUITTO();
    MosquittoBroker broker;
    ASSERT_EQ(broker.start(), "");
    const fs::path dir = temp_dir("mqtt-fault");
    Daemon d(dir, mqtt_args(broker.port()));
    Sub sub(dir, broker.port(), kBase + "/#");
    ASSERT_TRUE(sub.wait(kBase + "/$state", 5s, [](const std::string& p) { return p == "ready"; })) << d.log();
    Client c(d.socket());
    ASSERT_TRUE(inject_stage_fault(c, "alarm"));
    const auto event = sub.wait(kBase + "/events/fault", 5s);
    ASSERT_TRUE(event) << d.log();
    const std::string message(parse_object(event->payload).at("message").as_string());
    EXPECT_NE(message.find("controller alarm"), std::string::npos) << message;
    // The category once: the latched fault's message does not repeat it.
    const std::string category = "(lidar.driver: controller alarm)";
    EXPECT_EQ(message.find(category), message.rfind(category)) << message;
    EXPECT_TRUE(sub.wait(kBase + "/$state", 5s, [](const std::string& p) { return p == "alert"; }));
    EXPECT_TRUE(sub.wait(kBase + "/instrument/fault", 5s, [&](const std::string& p) { return p == message; }));
    EXPECT_TRUE(sub.wait(kBase + "/instrument/state", 5s, [](const std::string& p) { return p == "fault"; }));
    const json::object status = c.call("status.get").at("result").as_object();
    EXPECT_EQ(status.at("fault").at("message").as_string(), message);
    ASSERT_TRUE(c.call("fault.clear").contains("result"));
    EXPECT_TRUE(sub.wait(kBase + "/instrument/fault", 5s, [](const std::string& p) { return p.empty(); }));
    const auto states = [&] {
        std::vector<std::string> v;
        for (const Seen& x : sub.all())
            if (x.topic == kBase + "/$state") v.push_back(x.payload);
        return v;
    };
    const auto until = Clock::now() + 5s;
    while (states().back() != "ready" && Clock::now() < until) std::this_thread::sleep_for(50ms);
    EXPECT_EQ(states().back(), "ready");
}

TEST(Mqtt, WholeProfilesArePublishedOnlyWhenConfigured) {
    REQUIRE_MOSQUITTO();
    MosquittoBroker broker;
    ASSERT_EQ(broker.start(), "");
    const fs::path dir = temp_dir("mqtt-profiles");
    for (const bool profiles : {false, true}) {
        Daemon d(dir / (profiles ? "on" : "off"),
                 mqtt_args(broker.port(), {"--set", std::string("mqtt.publish_profiles=") + (profiles ? "true" : "false")}));
        Sub sub(dir, broker.port(), kBase + "/acquisition/#");
        Client c(d.socket());
        arm_and_acquire(c, 1);
        if (HasFatalFailure()) return;
        ASSERT_TRUE(sub.wait(kBase + "/acquisition/summary", 5s)) << d.log();
        // The first daemon's retained tree may reach the subscriber before this one's birth.
        const std::string properties = profiles ? "summary,profile" : "summary";
        EXPECT_TRUE(sub.wait(kBase + "/acquisition/$properties", 5s,
                             [&](const std::string& p) { return p == properties; }));
        const auto profile = sub.wait(kBase + "/acquisition/profile", profiles ? 5s : 1500ms);
        ASSERT_EQ(profile.has_value(), profiles);
        if (!profiles) continue;
        // profile.data of the API: the same numbers as profile.latest with 1024 points.
        const json::object o = parse_object(profile->payload);
        ASSERT_TRUE(o.contains("channels")) << profile->payload.substr(0, 200);
        json::object want;
        want["max_points"] = 1024;
        const json::object latest = c.call("profile.latest", want).at("result").as_object();
        EXPECT_EQ(o.at("time"), latest.at("time"));
        EXPECT_EQ(o.at("channels").as_array().at(0).at("values"), latest.at("channels").as_array().at(0).at("values"));
        EXPECT_LE(o.at("channels").as_array().at(0).at("values").as_array().size(), 1024U);
    }
}

TEST(Mqtt, KillNineDeliversTheLastWillWithinTheKeepalive) {
    REQUIRE_MOSQUITTO();
    MosquittoBroker broker;
    ASSERT_EQ(broker.start(), "");
    const fs::path dir = temp_dir("mqtt-will");
    Daemon d(dir, mqtt_args(broker.port()));
    Sub sub(dir, broker.port(), kBase + "/$state");
    ASSERT_TRUE(sub.wait(kBase + "/$state", 5s, [](const std::string& p) { return p == "ready"; })) << d.log();
    const auto killed = Clock::now();
    d.kill_now();
    // The broker publishes the will when the connection drops (at once here: the kernel
    // closes the socket) and at the latest 1.5 x keepalive_s after the last packet.
    const auto lost = sub.wait(kBase + "/$state", 10s, [](const std::string& p) { return p == "lost"; });
    ASSERT_TRUE(lost) << broker.log();
    EXPECT_LT(Clock::now() - killed, 7500ms + 1s);
    Sub late(dir, broker.port(), kBase + "/$state");
    const auto retained = late.wait(kBase + "/$state", 3s);
    ASSERT_TRUE(retained);
    EXPECT_TRUE(retained->retained);
    EXPECT_EQ(retained->payload, "lost");
}

TEST(Mqtt, ABrokerRestartMidRunGetsABirthAgainAndTheDroppedCount) {
    REQUIRE_MOSQUITTO();
    MosquittoBroker broker;
    // The observer's session persists across the restart (clean session off, the broker's
    // persistence on), so that it gets every message the daemon sends after the restart,
    // however early the daemon comes back.
    const std::vector<std::string> persistent = {"persistence true",
                                                 "persistence_location " + broker.dir() + "/"};
    const std::vector<std::string> observer = {"-c", "-i", "fleet-observer"};
    ASSERT_EQ(broker.start(persistent), "");
    const fs::path dir = temp_dir("mqtt-restart");
    Daemon d(dir, mqtt_args(broker.port(), {"--set", "mqtt.queue_size=3"}));
    {
        Sub sub(dir, broker.port(), kBase + "/#", observer);
        ASSERT_TRUE(sub.wait(kBase + "/$state", 5s, [](const std::string& p) { return p == "ready"; }));
    }
    broker.stop();
    // While the broker is away the instrument goes on: 5 acquisitions, 5 summaries and the
    // state events for a queue of 3.
    Client c(d.socket());
    arm_and_acquire(c, 5);
    if (HasFatalFailure()) return;
    ASSERT_EQ(broker.start(persistent), "");  // the same port
    Sub sub(dir, broker.port(), kBase + "/#", observer);
    // The reconnection (backoff up to a few seconds) and a new birth.
    const auto init = sub.wait(kBase + "/$state", 20s, [](const std::string& p) { return p == "init"; });
    ASSERT_TRUE(init) << d.log();
    EXPECT_TRUE(sub.wait(kBase + "/$homie", 2s));
    EXPECT_TRUE(sub.wait(kBase + "/instrument/state", 2s, [](const std::string& p) { return p == "armed"; }));
    const auto queue = sub.wait(kBase + "/events/queue", 5s);
    ASSERT_TRUE(queue) << d.log();
    const json::object q = parse_object(queue->payload);
    ASSERT_TRUE(q.contains("dropped")) << queue->payload;
    EXPECT_GE(q.at("dropped").to_number<double>(), 2.0);
    EXPECT_EQ(q.at("queue_size").to_number<double>(), 3.0);
    const auto dropped = sub.wait(kBase + "/instrument/dropped", 2s, [](const std::string& p) { return p != "0"; });
    ASSERT_TRUE(dropped);
    EXPECT_EQ(std::stod(dropped->payload), q.at("dropped_total").to_number<double>());
    // The queued ones (the newest 3) arrive after the birth.
    EXPECT_GE(sub.count(kBase + "/acquisition/summary") + sub.count(kBase + "/events/state"), 3U);
    EXPECT_NE(d.log().find("mqtt: connected to 127.0.0.1:" + std::to_string(broker.port()) + " again"),
              std::string::npos)
        << d.log();
}

// The longest a status.get took in `n` calls.
std::chrono::milliseconds slowest_status(Client& c, int n) {
    std::chrono::milliseconds worst{0};
    for (int i = 0; i < n; ++i) {
        const auto t0 = Clock::now();
        EXPECT_TRUE(c.call("status.get").contains("result"));
        worst = std::max(worst, std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now() - t0));
        std::this_thread::sleep_for(20ms);
    }
    return worst;
}

TEST(Mqtt, ASilentOrFrozenBrokerNeverDelaysTheApiOrTheLaser) {
    REQUIRE_MOSQUITTO();
    const fs::path dir = temp_dir("mqtt-silent");
    // Silent: a port that completes the TCP handshake (the kernel's backlog) and never
    // answers the CONNECT.
    const int silent = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    socklen_t len = sizeof a;
    ASSERT_EQ(::bind(silent, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
    ASSERT_EQ(::listen(silent, 16), 0);
    ASSERT_EQ(::getsockname(silent, reinterpret_cast<sockaddr*>(&a), &len), 0);
    {
        Daemon d(dir / "silent", mqtt_args(ntohs(a.sin_port)));
        Client c(d.socket());
        ASSERT_TRUE(c.connected());
        arm_and_acquire(c, 1);
        if (HasFatalFailure()) return;
        EXPECT_LT(slowest_status(c, 50), 500ms);
        // libmosquitto's keepalive gives up on the CONNACK that never comes.
        const auto until = Clock::now() + 15s;
        while (d.log().find("no answer from the broker within the keepalive") == std::string::npos &&
               Clock::now() < until)
            std::this_thread::sleep_for(100ms);
        EXPECT_NE(d.log().find("no answer from the broker within the keepalive of 5 s"), std::string::npos)
            << d.log();
        EXPECT_EQ(d.log().find("stalled"), std::string::npos) << d.log();
    }
    ::close(silent);

    // Frozen: a real broker stopped (SIGSTOP) mid-run, while the instrument publishes.
    MosquittoBroker broker;
    ASSERT_EQ(broker.start(), "");
    Daemon d(dir / "frozen", mqtt_args(broker.port(), {"--set", "mqtt.status_interval_s=0.2"}));
    {
        Sub sub(dir, broker.port(), kBase + "/$state");
        ASSERT_TRUE(sub.wait(kBase + "/$state", 5s, [](const std::string& p) { return p == "ready"; }));
    }
    ASSERT_EQ(::kill(broker.pid(), SIGSTOP), 0);
    Client c(d.socket());
    arm_and_acquire(c, 3);
    if (HasFatalFailure()) return;
    EXPECT_LT(slowest_status(c, 50), 500ms);
    ASSERT_EQ(::kill(broker.pid(), SIGCONT), 0);
    Sub sub(dir, broker.port(), kBase + "/instrument/state");
    EXPECT_TRUE(sub.wait(kBase + "/instrument/state", 20s, [](const std::string& p) { return p == "armed"; }))
        << d.log();
    EXPECT_EQ(d.log().find("stalled"), std::string::npos) << d.log();
}

TEST(Mqtt, AWrongPasswordOrAFailedTlsHandshakeIsLoggedAndRetried) {
    REQUIRE_MOSQUITTO();
    MosquittoBroker broker;
    const fs::path dir = temp_dir("mqtt-auth");
    fs::create_directories(dir);
    const std::string passwd = broker.dir() + "/passwd";
    ASSERT_EQ(run({"/usr/bin/mosquitto_passwd", "-b", "-c", passwd, "lidar", "right-password"}), 0);
    ASSERT_EQ(broker.start({"allow_anonymous false", "password_file " + passwd}), "");
    const fs::path wrong = secret_file(dir, "wrong.pw", "wrong-password");
    {
        Daemon d(dir / "wrong", mqtt_args(broker.port(), {"--set", "mqtt.username=lidar", "--set",
                                                          "mqtt.password_file=" + wrong.string()}));
        std::this_thread::sleep_for(3s);
        const std::string log = d.log();
        EXPECT_NE(log.find("refused the connection: Connection Refused: not authorised; retrying"), std::string::npos)
            << log;
        EXPECT_NE(log.find("retrying in"), std::string::npos) << log;
        // Retried with backoff: more than one attempt reached the broker, each logged once.
        std::size_t attempts = 0;
        const std::string blog = broker.log();
        for (auto at = blog.find("not authorised"); at != std::string::npos; at = blog.find("not authorised", at + 1))
            ++attempts;
        EXPECT_GE(attempts, 2U) << blog;
        Client c(d.socket());
        EXPECT_TRUE(c.call("status.get").contains("result"));  // the instrument goes on
    }
    // The right password is served.
    const fs::path right = secret_file(dir, "right.pw", "right-password");
    {
        Daemon d(dir / "right", mqtt_args(broker.port(), {"--set", "mqtt.username=lidar", "--set",
                                                          "mqtt.password_file=" + right.string()}));
        Sub sub(dir, broker.port(), kBase + "/$state", {"-u", "lidar", "-P", "right-password"});
        EXPECT_TRUE(sub.wait(kBase + "/$state", 5s, [](const std::string& p) { return p == "ready"; })) << d.log();
    }
    // TLS to a broker that speaks plain MQTT: the handshake fails, logged, retried.
    if (::access("/usr/bin/openssl", X_OK) != 0) GTEST_SKIP() << "openssl is not installed: no CA file";
    const std::string ca = (dir / "ca.pem").string();
    ASSERT_EQ(run({"/usr/bin/openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout",
                   (dir / "ca.key").string(), "-out", ca, "-days", "1", "-subj", "/CN=lidar-test-ca"}),
              0);
    MosquittoBroker plain;
    ASSERT_EQ(plain.start(), "");
    Daemon d(dir / "tls", mqtt_args(plain.port(), {"--set", "mqtt.tls_ca_file=" + ca}));
    std::this_thread::sleep_for(3s);
    const std::string log = d.log();
    EXPECT_NE(log.find("cannot connect to 127.0.0.1:" + std::to_string(plain.port()) + ": TLS"), std::string::npos)
        << log;
    EXPECT_NE(log.find("retrying in"), std::string::npos) << log;
}

// A CA and a server certificate it signed for 127.0.0.1, made with openssl in `dir`.
bool make_certificates(const fs::path& dir, const std::string& name) {
    const std::string ca = (dir / (name + "-ca")).string();
    const std::string srv = (dir / (name + "-server")).string();
    std::ofstream(dir / "san.ext") << "subjectAltName=IP:127.0.0.1\n";
    const std::vector<std::string> ec = {"-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"};
    std::vector<std::string> req_ca = {"/usr/bin/openssl", "req", "-x509"};
    req_ca.insert(req_ca.end(), ec.begin(), ec.end());
    req_ca.insert(req_ca.end(), {"-keyout", ca + ".key", "-out", ca + ".pem", "-days", "1", "-subj", "/CN=" + name + " CA"});
    std::vector<std::string> req_srv = {"/usr/bin/openssl", "req"};
    req_srv.insert(req_srv.end(), ec.begin(), ec.end());
    req_srv.insert(req_srv.end(), {"-keyout", srv + ".key", "-out", srv + ".csr", "-subj", "/CN=127.0.0.1"});
    return run(req_ca) == 0 && run(req_srv) == 0 &&
           run({"/usr/bin/openssl", "x509", "-req", "-in", srv + ".csr", "-CA", ca + ".pem", "-CAkey", ca + ".key",
                "-CAcreateserial", "-out", srv + ".pem", "-days", "1", "-extfile", (dir / "san.ext").string()}) == 0;
}

TEST(Mqtt, ATlsBrokerIsVerifiedAgainstTheConfiguredCa) {
    REQUIRE_MOSQUITTO();
    if (::access("/usr/bin/openssl", X_OK) != 0) GTEST_SKIP() << "openssl is not installed: no certificates";
    const fs::path dir = temp_dir("mqtt-tls");
    fs::create_directories(dir);
    ASSERT_TRUE(make_certificates(dir, "site"));
    ASSERT_TRUE(make_certificates(dir, "other"));
    MosquittoBroker broker;
    const std::string site = (dir / "site").string();
    ASSERT_EQ(broker.start({"cafile " + site + "-ca.pem", "certfile " + site + "-server.pem",
                            "keyfile " + site + "-server.key"}),
              "");
    {
        Daemon d(dir / "trusted", mqtt_args(broker.port(), {"--set", "mqtt.tls_ca_file=" + site + "-ca.pem"}));
        Sub sub(dir, broker.port(), kBase + "/$state", {"--cafile", site + "-ca.pem"});
        EXPECT_TRUE(sub.wait(kBase + "/$state", 5s, [](const std::string& p) { return p == "ready"; })) << d.log();
    }
    // A broker whose certificate another CA signed: refused, logged with OpenSSL's reason.
    const std::string other = (dir / "other").string();
    Daemon d(dir / "untrusted", mqtt_args(broker.port(), {"--set", "mqtt.tls_ca_file=" + other + "-ca.pem"}));
    std::this_thread::sleep_for(2s);
    EXPECT_NE(d.log().find("certificate verify failed; retrying in"),
              std::string::npos)
        << d.log();
    EXPECT_EQ(d.log().find("mqtt: connected"), std::string::npos) << d.log();
}

// A daemon with remote commands on, and the operator token of its command_token_file.
struct Commands {
    static constexpr const char* kToken = "0123456789abcdef-command";
    explicit Commands(const fs::path& dir, int port, std::vector<std::string> more = {})
        : token_file(secret_file(dir, "command.token", kToken)),
          daemon(dir, [&] {
              std::vector<std::string> a = mqtt_args(port, {"--set", "mqtt.commands=true", "--set",
                                                            "mqtt.command_token_file=" + token_file.string()});
              a.insert(a.end(), more.begin(), more.end());
              return a;
          }()) {}
    fs::path token_file;
    Daemon daemon;
};

bool laser_armed(Daemon& d) {
    Client c(d.socket());
    return c.call("status.get").at("result").at("laser").at("armed").as_bool();
}

TEST(Mqtt, MalformedAndUnauthorisedCommandsGetErrorRepliesAndChangeNothing) {
    REQUIRE_MOSQUITTO();
    MosquittoBroker broker;
    ASSERT_EQ(broker.start(), "");
    const fs::path dir = temp_dir("mqtt-commands");
    Commands cmd(dir, broker.port());
    Sub replies(dir, broker.port(), kBase + "/rpc/reply");
    Sub state(dir, broker.port(), kBase + "/$state");
    ASSERT_TRUE(state.wait(kBase + "/$state", 5s, [](const std::string& p) { return p == "ready"; }));
    const std::string request = kBase + "/rpc/request/set";
    const auto reply_with_code = [&](int code) {
        return [code](const std::string& p) {
            const json::object o = parse_object(p);
            return o.contains("error") && o.at("error").at("code").as_int64() == code;
        };
    };
    publish(broker.port(), request, "{not json");
    EXPECT_TRUE(replies.wait(kBase + "/rpc/reply", 5s, reply_with_code(-32700)));
    publish(broker.port(), request, "[1,2,3]");
    EXPECT_TRUE(replies.wait(kBase + "/rpc/reply", 5s, reply_with_code(-32600)));
    // An operator method without the token, with a wrong one, with a token of the wrong type.
    publish(broker.port(), request, R"({"jsonrpc":"2.0","id":11,"method":"laser.arm"})");
    publish(broker.port(), request,
            R"({"jsonrpc":"2.0","id":12,"method":"laser.arm","token":"0123456789abcdef-wrong"})");
    publish(broker.port(), request, R"({"jsonrpc":"2.0","id":13,"method":"laser.arm","token":7})");
    for (const std::int64_t id : {11, 12, 13}) {
        const auto r = replies.wait(kBase + "/rpc/reply", 5s, [id](const std::string& p) { return has_id(p, id); });
        ASSERT_TRUE(r) << id;
        EXPECT_EQ(parse_object(r->payload).at("error").at("code").as_int64(), -32002) << r->payload;
    }
    // No way to raise the shared session's role, and bad parameters are refused as on a socket.
    publish(broker.port(), request,
            R"({"jsonrpc":"2.0","id":14,"method":"session.authenticate","params":{"token":"x"}})");
    publish(broker.port(), request,
            std::string(R"({"jsonrpc":"2.0","id":15,"method":"stage.move","params":{"position_um":"nan"},"token":")") +
                Commands::kToken + "\"}");
    const auto r14 = replies.wait(kBase + "/rpc/reply", 5s, [](const std::string& p) { return has_id(p, 14); });
    ASSERT_TRUE(r14);
    EXPECT_EQ(parse_object(r14->payload).at("error").at("code").as_int64(), -32002);
    const auto r15 = replies.wait(kBase + "/rpc/reply", 5s, [](const std::string& p) { return has_id(p, 15); });
    ASSERT_TRUE(r15);
    EXPECT_EQ(parse_object(r15->payload).at("error").at("code").as_int64(), -32602) << r15->payload;
    // Oversized: refused with -32006, and the bridge goes on.
    publish(broker.port(), request, std::string(70000, 'x'));
    EXPECT_TRUE(replies.wait(kBase + "/rpc/reply", 5s, reply_with_code(-32006)));
    EXPECT_FALSE(laser_armed(cmd.daemon));
    // A read-only method needs no token; the reply never carries the token back.
    publish(broker.port(), request, R"({"jsonrpc":"2.0","id":16,"method":"status.get"})");
    const auto r16 = replies.wait(kBase + "/rpc/reply", 5s, [](const std::string& p) { return has_id(p, 16); });
    ASSERT_TRUE(r16);
    EXPECT_EQ(parse_object(r16->payload).at("result").at("state").as_string(), "idle");
    // With the token, the operator method is served.
    publish(broker.port(), request,
            std::string(R"({"jsonrpc":"2.0","id":17,"method":"laser.arm","token":")") + Commands::kToken + "\"}");
    const auto r17 = replies.wait(kBase + "/rpc/reply", 5s, [](const std::string& p) { return has_id(p, 17); });
    ASSERT_TRUE(r17);
    EXPECT_TRUE(parse_object(r17->payload).contains("result")) << r17->payload;
    EXPECT_TRUE(laser_armed(cmd.daemon));
    for (const Seen& s : replies.all()) EXPECT_EQ(s.payload.find(Commands::kToken), std::string::npos);
}

TEST(Mqtt, TheBrokersAclKeepsCommandsFromClientsWithoutTheRight) {
    REQUIRE_MOSQUITTO();
    MosquittoBroker broker;
    const fs::path dir = temp_dir("mqtt-acl");
    const std::string passwd = broker.dir() + "/passwd";
    ASSERT_EQ(run({"/usr/bin/mosquitto_passwd", "-b", "-c", passwd, "lidar", "lidar-password"}), 0);
    ASSERT_EQ(run({"/usr/bin/mosquitto_passwd", "-b", passwd, "viewer", "viewer-password"}), 0);
    ASSERT_EQ(run({"/usr/bin/mosquitto_passwd", "-b", passwd, "ops", "ops-password"}), 0);
    const std::string acl = broker.dir() + "/acl";
    std::ofstream(acl) << "user lidar\ntopic readwrite homie/#\n\n"
                       << "user viewer\ntopic read homie/#\n\n"
                       << "user ops\ntopic read homie/#\ntopic write homie/+/rpc/request/set\n";
    ASSERT_EQ(broker.start({"allow_anonymous false", "password_file " + passwd, "acl_file " + acl}), "");
    const fs::path pw = secret_file(dir, "lidar.pw", "lidar-password");
    Commands cmd(dir, broker.port(), {"--set", "mqtt.username=lidar", "--set", "mqtt.password_file=" + pw.string()});
    const std::vector<std::string> viewer = {"-u", "viewer", "-P", "viewer-password"};
    const std::vector<std::string> ops = {"-u", "ops", "-P", "ops-password"};
    Sub replies(dir, broker.port(), kBase + "/rpc/reply", viewer);
    Sub state(dir, broker.port(), kBase + "/$state", viewer);
    ASSERT_TRUE(state.wait(kBase + "/$state", 5s, [](const std::string& p) { return p == "ready"; })) << cmd.daemon.log();
    const std::string arm =
        std::string(R"({"jsonrpc":"2.0","id":21,"method":"laser.arm","token":")") + Commands::kToken + "\"}";
    // The viewer knows the token but may not publish there: the broker drops the request.
    publish(broker.port(), kBase + "/rpc/request/set", arm, viewer);
    EXPECT_FALSE(replies.wait(kBase + "/rpc/reply", 2s));
    EXPECT_FALSE(laser_armed(cmd.daemon));
    publish(broker.port(), kBase + "/rpc/request/set", arm, ops);
    EXPECT_TRUE(replies.wait(kBase + "/rpc/reply", 5s, [](const std::string& p) { return has_id(p, 21); }));
    EXPECT_TRUE(laser_armed(cmd.daemon));
}

TEST(Mqtt, BadMqttSettingsAreRefusedNamingTheKey) {
    const fs::path dir = temp_dir("mqtt-config");
    fs::create_directories(dir);
    const std::string exe = std::string(LIDAR_BIN_DIR) + "/lidar-focusd";
    const fs::path config = dir / "c.toml";  // the embedded default, every device simulated
    ASSERT_EQ(std::system((exe + " --print-default-config > " + config.string()).c_str()), 0);
    const auto check = [&](std::vector<std::string> sets) {
        std::vector<std::string> args = {exe, "--check-config", config.string()};
        for (auto& s : sets) {
            args.push_back("--set");
            args.push_back(s);
        }
        return run(args);
    };
    EXPECT_EQ(check({"mqtt.enabled=true"}), 2);  // no instrument_id
    EXPECT_EQ(check({"mqtt.enabled=true", "mqtt.instrument_id=Raman_1"}), 2);
    EXPECT_EQ(check({"mqtt.topic_prefix=homie/#"}), 2);
    EXPECT_EQ(check({"mqtt.tls_cert_file=/etc/c.pem"}), 2);
    EXPECT_EQ(check({"mqtt.keepalive_s=0"}), 2);
    EXPECT_EQ(check({"mqtt.enabled=true", "mqtt.instrument_id=x", "mqtt.commands=true"}), 2);
    const fs::path open_pw = dir / "open.pw";
    std::ofstream(open_pw) << "secret\n";
    fs::permissions(open_pw, fs::perms::owner_read | fs::perms::owner_write | fs::perms::others_read);
    EXPECT_EQ(check({"mqtt.enabled=true", "mqtt.instrument_id=x", "mqtt.username=u",
                     "mqtt.password_file=" + open_pw.string()}),
              2);
    // TLS files that are not regular files: refused before anything starts.
    const fs::path fifo = dir / "ca.fifo";
    ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
    EXPECT_EQ(check({"mqtt.enabled=true", "mqtt.instrument_id=x", "mqtt.tls_ca_file=" + dir.string()}), 2);
    EXPECT_EQ(check({"mqtt.enabled=true", "mqtt.instrument_id=x", "mqtt.tls_ca_file=" + fifo.string()}), 2);
    EXPECT_EQ(check({"mqtt.enabled=true", "mqtt.instrument_id=x", "mqtt.tls_ca_file=" + (dir / "none.pem").string()}), 2);
    EXPECT_EQ(check({"mqtt.enabled=true", "mqtt.instrument_id=raman-1"}), 0);
}

}  // namespace
}  // namespace lidar::e2e
