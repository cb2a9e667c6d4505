#pragma once
// The simulated instrument of mqtt_fleet_load (fleet_load.cpp, its one user): the scenario it
// follows and what it publishes, through lidar::mqtt as lidar-focusd's bridge does.
#include <algorithm>
#include <atomic>
#include <boost/asio/io_context.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/json/array.hpp>
#include <boost/json/object.hpp>
#include <boost/json/value.hpp>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <lidar/mqtt/client.hpp>
#include <lidar/mqtt/homie.hpp>
#include <random>
#include <string>
#include <string_view>
#include <vector>

#include "subscriber.hpp"

namespace lidar::bench {

namespace asio = boost::asio;
namespace json = boost::json;
using lidar::mqtt::Client;
using lidar::mqtt::ClientOptions;
using lidar::mqtt::Device;
using lidar::mqtt::DeviceOptions;
using lidar::mqtt::Message;
using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;

// The scenario (fleet_load.cpp's command line).
struct Scenario {
    double warmup_s = 5.0;
    double window_s = 20.0;
    double grace_s = 2.0;
    double status_interval_s = 10.0;   // the daemon's mqtt.status_interval_s default
    double change_hz = 1.0;            // per instrument: the daemon pushes status at most 1/s
    double summary_interval_s = 10.0;  // one 40 000-shot profile at 4 kHz
    double event_interval_s = 10.0;
    double connect_timeout_s = 180.0;
    std::size_t connect_batch = 50;  // clients started per turn of the loop
    double connect_rate = 0.0;       // instruments started per second; 0: all at once
    int processes = 1;               // of the load (fleet_load.cpp's Workers says why)
    std::string mosquitto = "/usr/sbin/mosquitto";
    std::string subscriber = "client";  // or "poll" (subscriber.hpp)
    // The broker's set_tcp_nodelay. Its default, false, leaves Nagle's algorithm on the
    // broker's sockets: a message to the subscriber can wait for the ACK of the one before,
    // which the receiver may delay by 40 ms (docs/BENCHMARKS.md).
    bool nodelay = true;
    long max_queued = 100000;  // the broker's max_queued_messages (its default: 1000)
};

inline Clock::duration seconds(double s) {
    return std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s));
}

// What the instruments have handed to their clients, summed over the processes of the load.
struct FleetCounts {
    std::atomic<std::uint64_t> published{0};  // every message, the births included
    std::atomic<std::uint64_t> stamped{0};    // events and summaries stamped within the window
    std::atomic<std::uint64_t> disconnects{0};
};

// One simulated lidar-focusd: what its bridge (daemon/src/mqtt_bridge.cpp) publishes, from a
// status it makes up.
class Instrument {
  public:
    Instrument(asio::io_context& io, const Scenario& sc, int port, int index, FleetCounts& counts,
               const Window& window)
        : sc_(sc),
          counts_(counts),
          window_(window),
          client_(io, client_options(port, index)),
          device_(device_options(index)),
          refresh_(io),
          change_(io),
          summary_(io),
          event_(io),
          rng_(static_cast<std::uint32_t>(index) * 2654435761U + 1U),
          started_(unix_now()) {
        std::uniform_real_distribution<double> z(500.0, 2500.0);
        z_um_ = z(rng_);
        client_.on_connect = [this] { birth(); };
        client_.on_disconnect = [this](const std::string&) {
            counts_.disconnects.fetch_add(1, std::memory_order_relaxed);
        };
    }

    void start() { client_.start(); }
    void stop() {
        // A tick already due when the timers are cancelled still runs, with success: the
        // flag keeps it from arming its timer again (which would keep the loop running).
        stopped_ = true;
        for (auto* t : {&refresh_, &change_, &summary_, &event_}) t->cancel();
        client_.stop(std::nullopt, 0ms);
    }
    [[nodiscard]] std::uint64_t dropped() const noexcept { return client_.dropped(); }
    [[nodiscard]] bool connected() const noexcept { return client_.connected(); }

  private:
    static ClientOptions client_options(int port, int index) {
        ClientOptions o;
        o.port = port;
        o.client_id = "lidar-focusd-" + id_of(index);
        o.log_name = o.client_id;
        // The daemon's last will: the broker marks the instrument lost when it goes silent.
        o.will = Message{"homie/" + id_of(index) + "/$state", "lost", true};
        return o;
    }
    static DeviceOptions device_options(int index) {
        DeviceOptions d;
        d.id = id_of(index);
        d.name = "Simulated lidar " + std::to_string(index);
        d.axes = {"z", "x", "y"};
        return d;
    }
    static std::string id_of(int index) {
        char id[16];
        std::snprintf(id, sizeof id, "sim-%04d", index);
        return id;
    }

    void send(Message m) {
        counts_.published.fetch_add(1, std::memory_order_relaxed);
        client_.publish(std::move(m));
    }
    void send(std::vector<Message> ms) {
        for (Message& m : ms) send(std::move(m));
    }
    // An event or summary, stamped now, counted when the window holds its stamp.
    void send_stamped(std::string_view path, json::object body) {
        const std::string now = lidar::mqtt::utc_now_iso();
        if (const auto t = lidar::mqtt::parse_utc(now); t && window_.holds(*t))
            counts_.stamped.fetch_add(1, std::memory_order_relaxed);
        send(device_.json_message(path, std::move(body), now));
    }

    // As the daemon's bridge does on every connection: the whole tree again.
    void birth() {
        device_.forget();
        std::vector<Message> b;
        b.push_back(device_.state("init"));
        for (Message& m : device_.attributes()) b.push_back(std::move(m));
        for (Message& m : device_.values(status(), unix_now(), true)) b.push_back(std::move(m));
        if (auto d = device_.set("instrument/dropped", std::to_string(client_.dropped()), true))
            b.push_back(std::move(*d));
        // The monitor's values, cleared: no monitor cycle in this life yet.
        for (const char* path : {"monitor/drift", "monitor/message"}) {
            if (auto v = device_.set(path, "", true)) b.push_back(std::move(*v));
        }
        b.push_back(device_.state(Device::state_of(status())));
        for (const Message& m : b) {
            counts_.published.fetch_add(1, std::memory_order_relaxed);
            client_.publish_now(m);
        }
        if (!timers_started_) start_timers();
    }

    // The periodic work, each at a random phase within its period.
    void start_timers() {
        timers_started_ = true;
        every(refresh_, sc_.status_interval_s, &Instrument::refresh);
        every(change_, sc_.change_hz > 0.0 ? 1.0 / sc_.change_hz : 0.0, &Instrument::change);
        every(summary_, sc_.summary_interval_s, &Instrument::summary);
        every(event_, sc_.event_interval_s, &Instrument::event);
    }
    // A period of 0 turns that work off.
    void every(asio::steady_timer& timer, double period_s, void (Instrument::*tick)()) {
        if (period_s <= 0.0) return;
        std::uniform_real_distribution<double> phase(0.0, period_s);
        timer.expires_after(seconds(phase(rng_)));
        arm(timer, seconds(period_s), tick);
    }
    void arm(asio::steady_timer& timer, Clock::duration period, void (Instrument::*tick)()) {
        timer.async_wait([this, &timer, period, tick](boost::system::error_code ec) {
            if (ec || stopped_) return;
            (this->*tick)();
            timer.expires_at(timer.expiry() + period);
            arm(timer, period, tick);
        });
    }

    void refresh() {
        send(device_.values(status(), unix_now(), true));
        if (auto d = device_.set("instrument/dropped", std::to_string(client_.dropped())))
            send(std::move(*d));
    }
    // The stage moves: four changes moving, one at rest.
    void change() {
        ++changes_;
        moving_ = changes_ % 5 != 0;
        if (moving_) z_um_ += 2.5;
        send(device_.values(status(), unix_now(), false));
    }
    // The form of docs/MQTT.md: a 40 000-shot profile of two channels, four ranges each.
    void summary() {
        json::array channels;
        for (const char* name : {"532o-an", "532o-pc"}) {
            const double k = 1.0 + z_um_ * 1e-4;
            channels.push_back(
                json::object{{"name", name},
                             {"unit", name[5] == 'a' ? "mV" : "counts"},
                             {"background", 10.2},
                             {"signal", json::array{5120.3 * k, 1811.0 * k, 402.6 * k, 31.7 * k}}});
        }
        send_stamped("acquisition/summary",
                     json::object{{"profile_time", lidar::mqtt::utc_now_iso()},
                                  {"kind", "acquire"},
                                  {"shots", 40000},
                                  {"dark", false},
                                  {"position_um", z_um_},
                                  {"ranges_m", json::array{500.0, 1000.0, 2000.0, 5000.0}},
                                  {"channels", std::move(channels)}});
    }
    void event() {
        const std::string from = state_;
        state_ = state_ == "acquiring" ? "armed" : "acquiring";
        // As the bridge takes state.changed: the state at once, the event, then the
        // status.data that follows it with what else changed (laser/firing, operation).
        if (auto v = device_.set("instrument/state", state_)) send(std::move(*v));
        send_stamped("events/state",
                     json::object{{"state", state_}, {"previous", from}, {"reason", "acquire"}});
        send(device_.values(status(), unix_now(), false));
    }

    // A status.get result as the daemon gives it (proto/API.md).
    [[nodiscard]] json::object status() const {
        const double uptime = unix_now() - started_;
        const bool acquiring = state_ == "acquiring";
        json::array axes;
        for (const char* axis : {"z", "x", "y"}) {
            const bool z = std::string_view(axis) == "z";
            axes.push_back(json::object{{"axis", axis},
                                        {"position_um", z ? z_um_ : 0.0},
                                        {"trusted", true},
                                        {"moving", z && moving_}});
        }
        json::object op;
        if (acquiring) op = json::object{{"id", 1}, {"kind", "acquire"}};
        return json::object{
            {"state", state_},
            {"fault", nullptr},
            {"simulated", true},
            {"operation", acquiring ? json::value(std::move(op)) : json::value(nullptr)},
            {"stage", json::object{{"axes", std::move(axes)}}},
            {"laser", json::object{{"armed", true},
                                   {"firing", acquiring},
                                   {"inhibited", false},
                                   {"rate_hz", 4000.0},
                                   {"pulses", static_cast<std::int64_t>(uptime * 4000.0)}}},
            {"calibration", json::object{{"time", "2026-12-18T09:00:00.000Z"},
                                         {"s0_um", 1234.56},
                                         {"sigma_um", 5.4},
                                         {"verdict", "ok"}}},
            {"monitor", json::object{{"enabled", true}, {"alarm", false}}},
            {"uptime_s", uptime}};
    }

    const Scenario& sc_;
    FleetCounts& counts_;
    const Window& window_;
    Client client_;
    Device device_;
    asio::steady_timer refresh_, change_, summary_, event_;
    std::mt19937 rng_;
    double started_;
    double z_um_ = 0.0;
    bool moving_ = false;
    std::uint64_t changes_ = 0;
    std::string state_ = "armed";
    bool timers_started_ = false;
    bool stopped_ = false;
};

}  // namespace lidar::bench
