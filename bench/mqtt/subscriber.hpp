#pragma once
// The consumer side of mqtt_fleet_load (fleet_load.cpp, its one user): what one subscriber
// to a fleet's events, summaries and births receives, and the broker's $SYS counters.
//
// Two ways to receive, the same Collector behind both:
// - client (the default): a lidar::mqtt::Client on an io_context and thread of its own, as
//   lidarctl fleet or any consumer built on lidar::mqtt receives;
// - poll: libmosquitto driven by poll() on a thread of its own, no Asio and no lidar::mqtt
//   in the path: the cross-check that the client adds nothing to the latencies measured.
// Either way on its own thread, so that its receive times do not wait behind the N
// publishers' work on theirs.
#include <mosquitto.h>
#include <poll.h>

#include <atomic>
#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/post.hpp>
#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <lidar/mqtt/client.hpp>
#include <lidar/mqtt/homie.hpp>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

namespace lidar::bench {

inline double unix_now() {
    return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch())
        .count();
}

// The measuring window, in Unix seconds (the publishers' stamps and the subscriber's receive
// times are both system_clock): set once, before it starts; read from several threads.
struct Window {
    std::atomic<double> begin{1e300};
    std::atomic<double> end{0.0};
    [[nodiscard]] bool holds(double t) const noexcept {
        return t >= begin.load(std::memory_order_relaxed) &&
               t <= end.load(std::memory_order_relaxed);
    }
};

// The "time" of an event or summary ({"seq":N,"time":"...Z",...}, as json_message writes it),
// found in the text: the subscriber does not parse thousands of payloads a second in full.
inline std::optional<double> stamp_of(std::string_view payload) {
    constexpr std::string_view key = "\"time\":\"";
    const auto at = payload.find(key);
    if (at == std::string_view::npos) return std::nullopt;
    const auto begin = at + key.size();
    const auto end = payload.find('"', begin);
    if (end == std::string_view::npos) return std::nullopt;
    return lidar::mqtt::parse_utc(payload.substr(begin, end - begin));
}

inline const std::vector<std::string>& subscriptions() {
    static const std::vector<std::string> topics = {
        // Not homie/+/events/#: that also takes the 18 attributes of the events' properties
        // (events/state/$name, ...) that each birth publishes, a flood of 90 000 for 5000
        // instruments born at once; events/+ takes 3 ($name, $type, $properties).
        "homie/+/events/+",
        "homie/+/acquisition/summary",
        "homie/+/$state",
        "$SYS/broker/messages/+",
        "$SYS/broker/publish/messages/dropped",
        "$SYS/broker/bytes/+",
        "$SYS/broker/clients/connected",
        "$SYS/broker/retained messages/count"};
    return topics;
}
inline constexpr const char* kProbeTopic = "homie/probe/events/probe";

// What the subscriber received, from whichever thread receives; read from the main thread.
class Collector {
  public:
    explicit Collector(const Window& window) : window_(window) {}

    void take(const std::string& topic, const std::string& payload) {
        const double now = unix_now();
        if (topic.starts_with("$SYS/")) {
            std::lock_guard lock(mutex_);
            sys_[topic] = Sys{std::strtod(payload.c_str(), nullptr), now};
            return;
        }
        if (topic.ends_with("/$state")) {
            if (payload == "ready") {
                std::lock_guard lock(mutex_);
                ready_.insert(topic);
            }
            return;
        }
        // The attributes of the events node and its properties (the births): not events.
        if (const auto slash = topic.rfind('/');
            slash != std::string::npos && topic[slash + 1] == '$')
            return;
        if (topic == kProbeTopic) {
            probe_seen_ = true;
            return;
        }
        received_.fetch_add(1, std::memory_order_relaxed);
        const auto stamp = stamp_of(payload);
        if (stamp && window_.holds(*stamp)) {
            std::lock_guard lock(mutex_);
            latencies_.push_back(now - *stamp);
        }
    }

    [[nodiscard]] bool probe_seen() const noexcept { return probe_seen_.load(); }
    // Instruments whose "$state ready" has come.
    [[nodiscard]] std::size_t born() const {
        std::lock_guard lock(mutex_);
        return ready_.size();
    }
    // Events and summaries received.
    [[nodiscard]] std::uint64_t received() const {
        return received_.load(std::memory_order_relaxed);
    }
    // End-to-end latencies (s) of those stamped within the window.
    [[nodiscard]] std::vector<double> latencies() const {
        std::lock_guard lock(mutex_);
        return latencies_;
    }
    // A $SYS counter's last value and when it came.
    struct Sys {
        double value = 0.0;
        double at = 0.0;
    };
    [[nodiscard]] std::optional<Sys> sys(const std::string& name) const {
        std::lock_guard lock(mutex_);
        const auto it = sys_.find("$SYS/broker/" + name);
        if (it == sys_.end()) return std::nullopt;
        return it->second;
    }

  private:
    const Window& window_;
    std::atomic<bool> probe_seen_{false};
    std::atomic<std::uint64_t> received_{0};
    mutable std::mutex mutex_;
    std::set<std::string> ready_;
    std::vector<double> latencies_;
    std::map<std::string, Sys> sys_;
};

class Subscriber {
  public:
    explicit Subscriber(const Window& window) : collector_(window) {}
    virtual ~Subscriber() = default;
    Subscriber(const Subscriber&) = delete;
    Subscriber& operator=(const Subscriber&) = delete;

    [[nodiscard]] const Collector& collector() const noexcept { return collector_; }

    // Publishes a probe on a subscribed topic until it comes back: then the subscriptions hold.
    void wait_subscribed() {
        const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(20);
        while (!collector_.probe_seen()) {
            if (std::chrono::steady_clock::now() > until)
                throw std::runtime_error("the subscriber got no probe back in 20 s");
            probe();
            std::this_thread::sleep_for(std::chrono::milliseconds(200));
        }
    }

  protected:
    static std::string probe_payload() {
        return "{\"time\":\"" + lidar::mqtt::utc_now_iso() + "\"}";
    }
    virtual void probe() = 0;
    Collector collector_;
};

class PollSubscriber final : public Subscriber {
  public:
    PollSubscriber(int port, const Window& window) : Subscriber(window) {
        mosquitto_lib_init();
        m_ = mosquitto_new("fleet-load-subscriber", true, this);
        if (m_ == nullptr) throw std::runtime_error("mosquitto_new failed");
        mosquitto_int_option(m_, MOSQ_OPT_PROTOCOL_VERSION, MQTT_PROTOCOL_V311);
        mosquitto_connect_callback_set(m_, [](mosquitto* m, void*, int rc) {
            if (rc != 0) return;
            for (const std::string& t : subscriptions())
                mosquitto_subscribe(m, nullptr, t.c_str(), t.starts_with("$SYS") ? 0 : 1);
        });
        mosquitto_message_callback_set(
            m_, [](mosquitto*, void* self, const mosquitto_message* msg) {
                static_cast<PollSubscriber*>(self)->collector_.take(
                    msg->topic, std::string(static_cast<const char*>(msg->payload),
                                            static_cast<std::size_t>(msg->payloadlen)));
            });
        // Loopback, no name to look up: connecting does not wait.
        if (mosquitto_connect(m_, "127.0.0.1", port, 30) != MOSQ_ERR_SUCCESS) {
            mosquitto_destroy(m_);
            throw std::runtime_error("the subscriber cannot connect to port " +
                                     std::to_string(port));
        }
        thread_ = std::thread([this] { run(); });
    }
    ~PollSubscriber() override {
        stop_ = true;
        thread_.join();
        mosquitto_disconnect(m_);
        mosquitto_destroy(m_);
    }
    PollSubscriber(const PollSubscriber&) = delete;
    PollSubscriber& operator=(const PollSubscriber&) = delete;

  private:
    void probe() override { probe_wanted_ = true; }

    // libmosquitto is touched by this thread only.
    void run() {
        auto misc = std::chrono::steady_clock::now();
        while (!stop_) {
            const int fd = mosquitto_socket(m_);
            if (fd < 0) return;  // the broker went away: the figures will say so
            if (probe_wanted_.exchange(false)) {
                const std::string p = probe_payload();
                mosquitto_publish(m_, nullptr, kProbeTopic, static_cast<int>(p.size()), p.data(), 1,
                                  false);
            }
            pollfd p{fd, static_cast<short>(POLLIN | (mosquitto_want_write(m_) ? POLLOUT : 0)), 0};
            if (::poll(&p, 1, 100) < 0) continue;
            if ((p.revents & (POLLIN | POLLERR | POLLHUP)) != 0 &&
                mosquitto_loop_read(m_, 1) != MOSQ_ERR_SUCCESS)
                return;
            if ((p.revents & POLLOUT) != 0 && mosquitto_loop_write(m_, 1) != MOSQ_ERR_SUCCESS)
                return;
            if (std::chrono::steady_clock::now() - misc >= std::chrono::seconds(1)) {
                mosquitto_loop_misc(m_);
                misc = std::chrono::steady_clock::now();
            }
        }
    }

    mosquitto* m_ = nullptr;
    std::atomic<bool> stop_{false};
    std::atomic<bool> probe_wanted_{false};
    std::thread thread_;
};

class ClientSubscriber final : public Subscriber {
  public:
    ClientSubscriber(int port, const Window& window)
        : Subscriber(window), client_(io_, options(port)) {
        client_.on_connect = [this] {
            for (const std::string& t : subscriptions())
                client_.subscribe(t, t.starts_with("$SYS") ? 0 : 1);
        };
        client_.on_message = [this](std::string topic, std::string payload) {
            collector_.take(topic, payload);
        };
        client_.start();
        thread_ = std::thread([this] { io_.run(); });
    }
    ~ClientSubscriber() override {
        boost::asio::post(io_, [this] {
            client_.stop(std::nullopt, std::chrono::milliseconds(0));
            work_.reset();
        });
        thread_.join();
    }
    ClientSubscriber(const ClientSubscriber&) = delete;
    ClientSubscriber& operator=(const ClientSubscriber&) = delete;

  private:
    static lidar::mqtt::ClientOptions options(int port) {
        lidar::mqtt::ClientOptions o;
        o.port = port;
        o.client_id = "fleet-load-subscriber";
        o.log_name = "subscriber";
        return o;
    }
    void probe() override {
        boost::asio::post(io_, [this] {
            client_.publish(lidar::mqtt::Message{kProbeTopic, probe_payload(), false});
        });
    }

    boost::asio::io_context io_;
    boost::asio::executor_work_guard<boost::asio::io_context::executor_type> work_ =
        boost::asio::make_work_guard(io_);
    lidar::mqtt::Client client_;
    std::thread thread_;
};

inline std::unique_ptr<Subscriber> make_subscriber(const std::string& kind, int port,
                                                   const Window& window) {
    if (kind == "client") return std::make_unique<ClientSubscriber>(port, window);
    if (kind == "poll") return std::make_unique<PollSubscriber>(port, window);
    throw std::runtime_error("--subscriber: client or poll, not " + kind);
}

}  // namespace lidar::bench
