// lidarctl fleet (fleet.hpp): a lidar::mqtt::Client on an Asio loop of its own, subscribed
// to the topics of the fleet view. A broker hands a new subscriber every retained value at
// once, so the view is complete when they stop coming: no message for kQuiet after the
// connection ends the wait (bounded by --timeout-s, for a fleet that never falls silent).
#include "fleet.hpp"

#include <pthread.h>
#include <signal.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <boost/asio/io_context.hpp>
#include <boost/asio/steady_timer.hpp>
#include <cctype>
#include <charconv>
#include <chrono>
#include <exception>
#include <fstream>
#include <lidar/mqtt/client.hpp>
#include <lidar/mqtt/fleet.hpp>
#include <lidar/mqtt/homie.hpp>
#include <stdexcept>
#include <utility>

#include "errors.hpp"

namespace lidar::ctl {
namespace {

namespace asio = boost::asio;
using namespace std::chrono_literals;

// Retained values arrive within milliseconds of one another on a healthy broker; this long a
// silence means they are all in (or that there are none).
constexpr auto kQuiet = 500ms;
// --watch prints at most this often, however busy the fleet.
constexpr auto kReprintEvery = 1s;
// How often the loop looks at the clock, the interrupt flag and what has changed.
constexpr auto kTick = 50ms;

struct FleetSettings {
    std::string address;  // as given to --mqtt, for the messages
    mqtt::ClientOptions client;
    std::string prefix;
    bool watch = false;
    bool json = false;
    Clock::duration timeout{};
};

std::string quoted(std::string_view text) {
    return "'" + std::string(text) + "'";
}

std::string first_line_of(std::string_view option, const std::string& path) {
    std::ifstream in(path);
    std::string line;
    if (!in || !std::getline(in, line))
        throw UsageError(std::string(option) + ": cannot read " + quoted(path));
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
    return line;
}

// libmosquitto's reasons are sentences ("The connection was lost."); they end our lines.
std::string reason(std::string why) {
    while (!why.empty() && (why.back() == '.' || why.back() == ' ')) why.pop_back();
    return why;
}

std::string seconds_text(Clock::duration d) {
    const double s = std::chrono::duration<double>(d).count();
    std::string t = std::to_string(s);
    t.erase(t.find_last_not_of('0') + 1);
    if (!t.empty() && t.back() == '.') t.pop_back();
    return t;
}

// A topic prefix the subscriptions can be built on: MQTT wildcards or an empty level would
// subscribe to something else than the fleet.
void check_prefix(std::string_view prefix) {
    const bool bad = prefix.empty() || prefix.front() == '/' || prefix.back() == '/' ||
                     prefix.find_first_of("+#") != std::string_view::npos ||
                     prefix.find("//") != std::string_view::npos;
    if (bad)
        throw UsageError("--prefix: " + quoted(prefix) +
                         " is not a base topic (levels separated by '/', none empty, no + or #)");
}

FleetSettings fleet_settings(const CommandLine& line, Clock::duration timeout, bool json_output) {
    for (const std::string_view daemon_option :
         {"--socket", "--tcp", "--token-file", "--no-wait"}) {
        if (line.given(daemon_option))
            throw UsageError(
                std::string(daemon_option) +
                ": not an option of 'fleet' (it asks the MQTT broker, not lidar-focusd)");
    }
    const auto address = line.value("--mqtt");
    if (!address) throw UsageError("fleet: --mqtt HOST:PORT is required (the MQTT broker)");
    const BrokerAddress broker = parse_broker_address(*address);
    FleetSettings s;
    s.address = std::string(*address);
    s.client.host = broker.host;
    s.client.port = broker.port;
    s.client.log_name = "lidarctl fleet";
    s.prefix = std::string(line.value("--prefix").value_or("homie"));
    check_prefix(s.prefix);
    if (const auto user = line.value("--user")) {
        if (user->empty()) throw UsageError("--user: empty user name");
        s.client.username = std::string(*user);
    }
    if (const auto file = line.value("--password-file")) {
        if (s.client.username.empty())
            throw UsageError("--password-file: only with --user (MQTT sends no password alone)");
        s.client.password = first_line_of("--password-file", std::string(*file));
    }
    if (const auto ca = line.value("--tls-ca")) {
        // Checked here for a message naming the option; libmosquitto's would not.
        if (!std::ifstream(std::string(*ca)))
            throw UsageError("--tls-ca: cannot read " + quoted(*ca));
        s.client.tls_ca_file = std::string(*ca);
    }
    s.watch = line.given("--watch");
    s.json = json_output;
    s.timeout = timeout;
    return s;
}

double unix_now() {
    return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch())
        .count();
}

// The state of one run: connecting, then settling (the retained values coming in), then the
// table printed; under --watch, printed again after each change, and settling again after a
// reconnection.
class FleetView {
  public:
    FleetView(FleetSettings settings, std::FILE* out, std::FILE* err)
        : s_(std::move(settings)),
          out_(out),
          err_(err),
          client_(io_, s_.client),
          fleet_(s_.prefix) {}

    int run();

  private:
    void connected();
    void disconnected(const std::string& why);
    void tick();
    void arm_tick();
    void print(bool always);
    void fail(std::exception_ptr e) {
        failure_ = std::move(e);
        io_.stop();
    }
    [[nodiscard]] std::string cannot_connect(std::string_view why) const {
        return "cannot connect to the MQTT broker at " + s_.address + ": " +
               reason(std::string(why));
    }

    FleetSettings s_;
    std::FILE* out_;
    std::FILE* err_;
    asio::io_context io_;
    asio::steady_timer timer_{io_};
    mqtt::Client client_;  // after io_: destroyed before it
    mqtt::Fleet fleet_;
    Clock::time_point start_{}, settle_start_{}, last_message_{}, last_print_{};
    bool ever_connected_ = false;
    bool settling_ = false;
    bool printed_once_ = false;
    bool changed_ = false;
    bool done_ = false;
    std::string printed_;   // what the last print showed, ages aside
    std::string last_why_;  // the last loss reported, so that retries do not repeat it
    std::exception_ptr failure_;
};

int FleetView::run() {
    client_.on_connect = [this] { connected(); };
    client_.on_disconnect = [this](const std::string& why) { disconnected(why); };
    client_.on_message = [this](std::string topic, std::string payload) {
        last_message_ = Clock::now();
        if (fleet_.take(topic, payload)) changed_ = true;
    };
    start_ = Clock::now();
    try {
        client_.start();
    } catch (const std::runtime_error& e) {  // a TLS file libmosquitto refuses
        throw ConnectError(cannot_connect(e.what()));
    }
    arm_tick();
    io_.run();
    if (failure_) std::rethrow_exception(failure_);
    if (!done_ && !s_.watch) throw Failure("interrupted before the retained values were in");
    return kExitOk;
}

void FleetView::connected() {
    for (const std::string& filter : mqtt::fleet_subscriptions(s_.prefix))
        client_.subscribe(filter, s_.client.qos);
    if (ever_connected_) {
        // The broker sends every retained value again: start from them, so that an instrument
        // whose values were cleared meanwhile leaves the table.
        fleet_ = mqtt::Fleet(s_.prefix);
        changed_ = true;  // printed once settled, should the broker now hold nothing
        std::fprintf(err_, "lidarctl: connected to the MQTT broker at %s again\n",
                     s_.address.c_str());
        std::fflush(err_);
    }
    ever_connected_ = true;
    settling_ = true;
    settle_start_ = last_message_ = Clock::now();
    last_why_.clear();
}

void FleetView::disconnected(const std::string& why) {
    if (!ever_connected_) {
        // The first attempt failed: say so now rather than retry until the timeout (a wrong
        // port or a refused password does not heal).
        fail(std::make_exception_ptr(ConnectError(cannot_connect(why))));
        return;
    }
    if (!s_.watch) {
        fail(std::make_exception_ptr(
            Failure("connection to the MQTT broker at " + s_.address + " lost: " + reason(why))));
        return;
    }
    if (why != last_why_) {
        std::fprintf(err_, "lidarctl: connection to the MQTT broker at %s lost: %s; retrying\n",
                     s_.address.c_str(), reason(why).c_str());
        std::fflush(err_);
    }
    last_why_ = why;
}

void FleetView::arm_tick() {
    timer_.expires_after(kTick);
    timer_.async_wait([this](boost::system::error_code ec) {
        if (!ec) tick();
    });
}

void FleetView::tick() {
    if (interrupted()) {
        io_.stop();
        return;
    }
    const auto now = Clock::now();
    if (!ever_connected_) {
        if (now - start_ >= s_.timeout) {
            const std::string& why = client_.last_error();
            fail(std::make_exception_ptr(ConnectError(cannot_connect(
                why.empty() ? "no answer within " + seconds_text(s_.timeout) + " s" : why))));
            return;
        }
    } else if (settling_) {
        if (now - last_message_ >= kQuiet || now - settle_start_ >= s_.timeout) {
            settling_ = false;
            if (!printed_once_) print(true);
            if (!s_.watch) {
                done_ = true;
                io_.stop();
                return;
            }
        }
    } else if (changed_ && now - last_print_ >= kReprintEvery) {
        print(false);
    }
    arm_tick();
}

void FleetView::print(bool always) {
    changed_ = false;
    // The rows as of one fixed time: what changed, ages aside (they grow by themselves).
    std::string shown = mqtt::fleet_json(fleet_.rows(0.0));
    if (!always && shown == printed_) return;
    printed_ = std::move(shown);
    last_print_ = Clock::now();
    const std::vector<mqtt::FleetRow> rows = fleet_.rows(unix_now());
    const std::string iso = mqtt::utc_now_iso();
    const std::string time = iso.substr(0, 19) + "Z";  // to the second
    std::string text;
    if (s_.json) {
        text = mqtt::fleet_json(rows);
        // One JSON document a line under --watch, its time inside.
        if (s_.watch)
            text = "{\"time\":\"" + time + "\",\"instruments\":" + text.substr(0, text.size() - 1) +
                   "}\n";
    } else {
        if (s_.watch) text = (printed_once_ ? "\n" : "") + time + "\n";
        text += rows.empty() ? "no instrument under " + s_.prefix + "/ on " + s_.address + "\n"
                             : mqtt::fleet_table(rows);
    }
    std::fputs(text.c_str(), out_);
    std::fflush(out_);
    printed_once_ = true;
}

// SIGINT and SIGTERM are blocked while lidarctl runs and let through only inside its own
// ppoll() (connection.hpp). The Asio loop waits in epoll instead, so they are let through
// for the whole command: the handler sets the flag that the loop's tick reads.
class InterruptsLetThrough {
  public:
    InterruptsLetThrough() {
        sigset_t set;
        sigemptyset(&set);
        sigaddset(&set, SIGINT);
        sigaddset(&set, SIGTERM);
        pthread_sigmask(SIG_UNBLOCK, &set, &before_);
    }
    ~InterruptsLetThrough() { pthread_sigmask(SIG_SETMASK, &before_, nullptr); }
    InterruptsLetThrough(const InterruptsLetThrough&) = delete;
    InterruptsLetThrough& operator=(const InterruptsLetThrough&) = delete;

  private:
    sigset_t before_{};
};

}  // namespace

BrokerAddress parse_broker_address(std::string_view text) {
    const auto bad = [&](const std::string& why) {
        return UsageError("--mqtt: " + quoted(text) + ": " + why + " (HOST:PORT, [IPV6]:PORT)");
    };
    std::string_view host;
    std::string_view port;
    if (text.starts_with('[')) {
        const auto close = text.find(']');
        if (close == std::string_view::npos) throw bad("no ']' after the IPv6 address");
        host = text.substr(1, close - 1);
        if (close + 1 == text.size()) throw bad("no port");
        if (text[close + 1] != ':') throw bad("':PORT' must follow the ']'");
        port = text.substr(close + 2);
    } else {
        const auto colon = text.rfind(':');
        if (colon == std::string_view::npos) throw bad("no port");
        host = text.substr(0, colon);
        if (host.find(':') != std::string_view::npos)
            throw bad("an IPv6 address goes in brackets, as in [::1]:1883");
        port = text.substr(colon + 1);
    }
    if (host.empty()) throw bad("empty host");
    if (port.empty()) throw bad("no port");
    int number = 0;
    const char* const end = port.data() + port.size();
    const auto [ptr, ec] = std::from_chars(port.data(), end, number);
    const bool digits = std::all_of(port.begin(), port.end(), [](char c) {
        return std::isdigit(static_cast<unsigned char>(c));
    });
    if (!digits || ec != std::errc{} || ptr != end || number < 1 || number > 65535)
        throw bad("port " + quoted(port) + " is not a number from 1 to 65535");
    return BrokerAddress{std::string(host), number};
}

int run_fleet(const CommandLine& line, std::FILE* out, std::FILE* err, Clock::duration timeout,
              bool json_output) {
    FleetSettings settings = fleet_settings(line, timeout, json_output);
    // The client logs its connection's ups and downs through spdlog's default logger, which
    // writes to stdout, where the table goes: lidarctl says what matters itself, on stderr.
    spdlog::set_level(spdlog::level::off);
    const InterruptsLetThrough interrupts;
    FleetView view(std::move(settings), out, err);
    return view.run();
}

}  // namespace lidar::ctl
