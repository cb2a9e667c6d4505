// The daemon's MQTT publisher (mqtt_bridge.hpp, docs/MQTT.md).
#include <spdlog/spdlog.h>

#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/json/parse.hpp>
#include <boost/json/serialize.hpp>
#include <chrono>
#include <lidar/config/text_file.hpp>
#include <lidar/mqtt/client.hpp>
#include <lidar/mqtt/homie.hpp>
#include <lidar/proto/error_codes.hpp>
#include <lidar/proto/message.hpp>
#include <map>
#include <optional>
#include <string>
#include <utility>

#include "mqtt_bridge.hpp"

namespace lidar::daemon {

namespace asio = boost::asio;
namespace json = boost::json;
using namespace std::chrono_literals;

namespace {

double unix_now() {
    return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

mqtt::DeviceOptions device_options(const config::Config& cfg) {
    mqtt::DeviceOptions d;
    d.prefix = cfg.mqtt.topic_prefix;
    d.id = cfg.mqtt.instrument_id;
    d.name = "lidar-focusd " + cfg.mqtt.instrument_id;
    d.axes.clear();
    for (const auto& a : cfg.stage.axes) d.axes.emplace_back(drivers::to_string(a.motion.axis));
    d.commands = cfg.mqtt.commands;
    d.profiles = cfg.mqtt.publish_profiles;
    return d;
}

// The calibration's few numbers a fleet follows (focus.calibrate's result has them all).
json::object calibration_event(const json::object& done) {
    json::object e;
    for (const char* key : {"operation", "kind", "ok", "error"}) {
        if (const auto it = done.find(key); it != done.end()) e[key] = it->value();
    }
    const auto r = done.find("result");
    if (r != done.end() && r->value().is_object()) {
        const json::object& result = r->value().get_object();
        for (const char* key : {"time", "s0_um", "sigma_um", "verdict", "reason", "chi2_per_dof",
                                "target", "target_position_um", "duration_s", "lateral"}) {
            if (const auto it = result.find(key); it != result.end()) e[key] = it->value();
        }
    }
    return e;
}

}  // namespace

struct MqttBridge::Impl : std::enable_shared_from_this<Impl> {
    Impl(asio::io_context& context, const config::Config& config, Instrument& inst, ApiServer& server)
        : io(context), cfg(config), instrument(inst), api(server), device(device_options(config)),
          refresh(context) {}

    // The API sessions that answer remote commands: replies go to the reply topic.
    class ReplyChannel final : public MessageChannel {
      public:
        ReplyChannel(std::weak_ptr<Impl> owner, bool op) : owner_(std::move(owner)), op_(op) {}
        void write(std::string_view message, std::function<void(bool)> done) override {
            auto self = owner_.lock();
            if (!self) return;
            while (!message.empty() && message.back() == '\n') message.remove_suffix(1);
            self->client->publish(mqtt::Message{self->device.topic("rpc/reply"), std::string(message), false});
            asio::post(self->io, [done = std::move(done)] { done(true); });
        }
        void close() noexcept override {
            if (auto self = owner_.lock()) self->session_closed(op_);
        }

      private:
        std::weak_ptr<Impl> owner_;
        bool op_;
    };

    asio::io_context& io;
    const config::Config& cfg;
    Instrument& instrument;
    ApiServer& api;
    mqtt::Device device;
    std::unique_ptr<mqtt::Client> client;
    asio::steady_timer refresh;
    std::string command_token;
    std::string homie_state;  // the $state last published
    std::uint64_t dropped_reported = 0;
    std::optional<SessionId> session[2];  // [0] read-only, [1] operator
    std::size_t refusals_pending = 0;
    // monitor/drift and monitor/message as last published ("" until known).
    std::map<std::string, std::string> monitor_values{{"monitor/drift", ""}, {"monitor/message", ""}};
    bool stopped = false;

    void start();
    void on_connect();
    void publish_values(const json::object& status, bool full);
    void arm_refresh();
    void event(std::string_view path, json::object body) {
        client->publish(device.json_message(path, std::move(body)));
    }
    void notify(std::string_view method, const json::object& params);
    void command(std::string payload);
    void reply_error(const json::value& id, int code, std::string message);
    SessionId session_for(bool op);
    void session_closed(bool op) {
        const auto id = session[op ? 1 : 0];
        session[op ? 1 : 0].reset();
        if (id) asio::post(io, [self = shared_from_this(), id] { self->api.detach(*id); });
    }
};

void MqttBridge::Impl::start() {
    const config::MqttConfig& m = cfg.mqtt;
    MqttBridge::check_files(m);
    mqtt::ClientOptions o;
    o.host = m.host;
    o.port = m.port;
    o.client_id = "lidar-focusd-" + m.instrument_id;
    o.username = m.username;
    if (!m.password_file.empty()) o.password = read_secret_file("mqtt: password file", m.password_file, 1);
    if (m.commands) command_token = read_secret_file("mqtt: command token file", m.command_token_file, 16);
    o.tls_ca_file = m.tls_ca_file;
    o.tls_cert_file = m.tls_cert_file;
    o.tls_key_file = m.tls_key_file;
    o.keepalive_s = m.keepalive_s;
    o.qos = m.qos;
    o.queue_size = m.queue_size;
    o.will = device.state("lost");
    client = std::make_unique<mqtt::Client>(io, std::move(o));
    std::weak_ptr<Impl> weak = shared_from_this();
    client->on_connect = [weak] {
        if (auto self = weak.lock()) self->on_connect();
    };
    client->on_message = [weak](std::string topic, std::string payload) {
        auto self = weak.lock();
        if (self && topic == self->device.command_topic()) self->command(std::move(payload));
    };
    client->start();
    arm_refresh();
    spdlog::info("mqtt: publishing {} to {}:{}{}", device.base(), m.host, m.port,
                 m.commands ? ", remote commands on" : "");
}

void MqttBridge::Impl::on_connect() {
    // The birth: $state init, the attributes, every value, then ready (or alert).
    client->publish_now(device.state("init"));
    for (const mqtt::Message& msg : device.attributes()) client->publish_now(msg);
    device.forget();
    const json::object status = instrument.status();
    for (const mqtt::Message& msg : device.values(status, unix_now(), true)) client->publish_now(msg);
    if (const auto v = device.set("instrument/dropped", std::to_string(client->dropped()), true))
        client->publish_now(*v);
    // The monitor's values come from its notifications: the ones of this life of the daemon,
    // or cleared (the broker may hold an earlier life's).
    for (const auto& [path, value] : monitor_values) {
        if (const auto v = device.set(path, value, true)) client->publish_now(*v);
    }
    // Homie: "ready" once everything is published and the /set topics are subscribed.
    if (cfg.mqtt.commands) client->subscribe(device.command_topic(), cfg.mqtt.qos);
    homie_state = std::string(mqtt::Device::state_of(status));
    client->publish_now(device.state(homie_state));
    // What the queue lost while the broker was away, once, after the birth.
    if (client->dropped() > dropped_reported) {
        json::object e;
        e["dropped"] = client->dropped() - dropped_reported;
        e["dropped_total"] = client->dropped();
        e["queue_size"] = cfg.mqtt.queue_size;
        dropped_reported = client->dropped();
        spdlog::warn("mqtt: {} events and summaries were dropped while the broker was away "
                     "(queue_size {})",
                     e["dropped"].as_uint64(), cfg.mqtt.queue_size);
        // Part of the birth, ahead of the queue: in the queue it would push out an event.
        client->publish_now(device.json_message("events/queue", std::move(e)));
    }
}

void MqttBridge::Impl::publish_values(const json::object& status, bool full) {
    if (!client->connected()) return;  // the birth publishes the state when it is back
    for (mqtt::Message& msg : device.values(status, unix_now(), full)) client->publish(std::move(msg));
    const std::string_view now = mqtt::Device::state_of(status);
    if (now != homie_state) {
        homie_state = std::string(now);
        client->publish(device.state(homie_state));
    }
}

void MqttBridge::Impl::arm_refresh() {
    refresh.expires_after(std::chrono::duration_cast<std::chrono::steady_clock::duration>(
        std::chrono::duration<double>(cfg.mqtt.status_interval_s)));
    refresh.async_wait([weak = weak_from_this()](boost::system::error_code ec) {
        auto self = weak.lock();
        if (ec || !self || self->stopped) return;
        self->publish_values(self->instrument.status(), true);
        if (const auto v = self->device.set("instrument/dropped", std::to_string(self->client->dropped())))
            self->client->publish(*v);
        self->arm_refresh();
    });
}

void MqttBridge::Impl::notify(std::string_view method, const json::object& params) {
    if (stopped || !client) return;
    if (method == "status.data") {
        publish_values(params, false);
    } else if (method == "state.changed") {
        // The state at once, not with the next status.data (up to a second later): a daemon
        // that vanishes within that second leaves its last state behind.
        const auto state = params.find("state");
        if (state != params.end() && state->value().is_string() && client->connected()) {
            if (auto v = device.set("instrument/state", std::string(state->value().get_string())))
                client->publish(std::move(*v));
            const std::string_view homie = state->value() == "fault" ? "alert" : "ready";
            if (homie != homie_state) {
                homie_state = std::string(homie);
                client->publish(device.state(homie_state));
            }
        }
        event("events/state", params);
    } else if (method == "fault") {
        event("events/fault", params);
    } else if (method == "monitor.alarm") {
        event("events/alarm", params);
        const auto raised = params.find("raised");
        const auto message = params.find("message");
        if (raised != params.end() && raised->value() == true && message != params.end() &&
            message->value().is_string()) {
            monitor_values["monitor/message"] = std::string(message->value().get_string());
            if (auto v = device.set("monitor/message", monitor_values["monitor/message"]))
                client->publish(std::move(*v));
        }
    } else if (method == "monitor.cycle") {
        const auto drift = params.find("drift_um");
        if (drift != params.end() && drift->value().is_number()) {
            monitor_values["monitor/drift"] = fmt::format("{:.2f}", drift->value().to_number<double>());
            if (auto v = device.set("monitor/drift", monitor_values["monitor/drift"]))
                client->publish(std::move(*v));
        }
    } else if (method == "operation.done") {
        const auto kind = params.find("kind");
        if (kind != params.end() && (kind->value() == "calibrate" || kind->value() == "align"))
            event("events/calibration", calibration_event(params));
    } else if (method == "storage.error") {
        event("events/storage", params);
    } else if (method == "profile.acquired") {
        event("acquisition/summary", instrument.profile_summary(cfg.mqtt.summary_ranges_m));
    } else if (method == "profile.data" && cfg.mqtt.publish_profiles) {
        event("acquisition/profile", params);
    }
}

void MqttBridge::Impl::reply_error(const json::value& id, int code, std::string message) {
    std::string line = proto::error_line(id, code, std::move(message));
    while (!line.empty() && line.back() == '\n') line.pop_back();
    client->publish(mqtt::Message{device.topic("rpc/reply"), std::move(line), false});
}

SessionId MqttBridge::Impl::session_for(bool op) {
    auto& s = session[op ? 1 : 0];
    if (!s) s = api.attach(std::make_shared<ReplyChannel>(weak_from_this(), op), "mqtt", op);
    return *s;
}

void MqttBridge::Impl::command(std::string payload) {
    if (payload.size() > cfg.api.max_message_bytes) {
        spdlog::warn("mqtt: a command of {} bytes refused (api.max_message_bytes {})", payload.size(),
                     cfg.api.max_message_bytes);
        reply_error(nullptr, proto::kOversizedMessage,
                    fmt::format("request longer than {} bytes", cfg.api.max_message_bytes));
        return;
    }
    boost::system::error_code ec;
    json::value v = json::parse(payload, ec);
    json::object* o = ec ? nullptr : v.if_object();
    if (o == nullptr) {
        // Not a request at all: the API server answers it (-32700, -32600) as on any session.
        api.deliver(session_for(false), std::move(payload));
        return;
    }
    const json::value id = o->contains("id") ? o->at("id") : json::value(nullptr);
    if (const auto m = o->find("method"); m != o->end() && m->value().is_string() &&
                                          (m->value() == "session.authenticate" || m->value() == "events.subscribe")) {
        reply_error(id, proto::kNotPermitted,
                    fmt::format("{} is not served over MQTT: an operator command carries the command "
                                "token in its \"token\" member",
                                m->value().get_string().c_str()));
        return;
    }
    const auto token = o->find("token");
    if (token == o->end()) {
        api.deliver(session_for(false), std::move(payload));
        return;
    }
    const bool good = token->value().is_string() &&
                      same_secret(token->value().get_string(), command_token);
    if (!good) {
        // Answered a second later, as a wrong operator token on TCP; a flood of wrong tokens
        // is dropped beyond a few waiting answers.
        if (refusals_pending >= 8) return;
        ++refusals_pending;
        spdlog::warn("mqtt: a command with a wrong token refused");
        auto timer = std::make_shared<asio::steady_timer>(io, 1s);
        timer->async_wait([self = shared_from_this(), timer, id](boost::system::error_code) {
            --self->refusals_pending;
            if (!self->stopped)
                self->reply_error(id, proto::kNotPermitted, "wrong command token (mqtt.command_token_file)");
        });
        return;
    }
    o->erase(token);
    api.deliver(session_for(true), json::serialize(v));
}

MqttBridge::MqttBridge(asio::io_context& io, const config::Config& config, Instrument& instrument,
                       ApiServer& api)
    : impl_(std::make_shared<Impl>(io, config, instrument, api)) {}

MqttBridge::~MqttBridge() {
    stop();
}

void MqttBridge::start() {
    impl_->start();
}

void MqttBridge::stop() noexcept {
    Impl& i = *impl_;
    if (i.stopped) return;
    i.stopped = true;
    i.refresh.cancel();
    for (auto& s : i.session) {
        if (s) i.api.detach(*s);
        s.reset();
    }
    if (i.client) i.client->stop(i.device.state("disconnected"));
}

void MqttBridge::notify(std::string_view method, const json::object& params) {
    impl_->notify(method, params);
}

void MqttBridge::check_files(const config::MqttConfig& m) {
    if (!m.password_file.empty()) (void)read_secret_file("mqtt: password file", m.password_file, 1);
    if (m.commands) (void)read_secret_file("mqtt: command token file", m.command_token_file, 16);
    // The TLS files: libmosquitto would take a directory (fopen opens one) and fail only at
    // the first handshake, and a FIFO would block the open.
    for (const auto& [key, path] : {std::pair{"tls_ca_file", &m.tls_ca_file},
                                    std::pair{"tls_cert_file", &m.tls_cert_file},
                                    std::pair{"tls_key_file", &m.tls_key_file}}) {
        if (path->empty()) continue;
        try {
            (void)config::read_regular_file(*path, 1U << 20U);
        } catch (const config::FileError& e) {
            throw std::runtime_error(std::string("mqtt: ") + key + " " + e.what());
        }
    }
}

}  // namespace lidar::daemon
