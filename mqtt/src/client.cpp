// lidar::mqtt::Client (client.hpp): libmosquitto driven by an Asio event loop.
//
// libmosquitto is used without its own thread: the loop calls mosquitto_loop_read when the
// socket is readable, mosquitto_loop_write when it is writable and libmosquitto has bytes
// to send (mosquitto_want_write), and mosquitto_loop_misc every second (keepalive: a
// broker that does not answer within it, or never sends its CONNACK, is dropped by
// libmosquitto, and noticed here because the socket is gone). The loop watches a dup() of
// the socket, so that libmosquitto closing its descriptor never leaves Asio with a number
// that another open may reuse; the dup is closed as soon as the loss is seen.
#include <fmt/format.h>
#include <mosquitto.h>
#include <poll.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/posix/stream_descriptor.hpp>
#include <boost/asio/steady_timer.hpp>
#include <cerrno>
#include <cstring>
#include <deque>
#include <lidar/mqtt/client.hpp>
#include <unordered_map>
#include <mutex>
#include <random>
#include <stdexcept>
#include <thread>

namespace lidar::mqtt {

namespace asio = boost::asio;
using namespace std::chrono_literals;

namespace {

void init_library() {
    static std::once_flag once;
    std::call_once(once, [] { mosquitto_lib_init(); });
}

std::string describe(int rc) {
    if (rc == MOSQ_ERR_ERRNO) return std::strerror(errno);
    return mosquitto_strerror(rc);
}

}  // namespace

struct Client::Impl : std::enable_shared_from_this<Impl> {
    enum class Phase { idle, connecting, handshake, connected, waiting, stopped };

    Impl(asio::io_context& context, ClientOptions options)
        : io(context), opt(std::move(options)), misc(context), retry(context),
          backoff(opt.backoff_min), rng(std::random_device{}()) {}
    ~Impl() {
        if (connector.joinable()) connector.join();
        close_descriptor();
        if (m != nullptr) mosquitto_destroy(m);
    }

    asio::io_context& io;
    ClientOptions opt;
    Client* owner = nullptr;
    mosquitto* m = nullptr;
    Phase phase = Phase::idle;
    std::optional<asio::posix::stream_descriptor> sd;
    std::uint64_t generation = 0;  // of the socket: handlers of an older one do nothing
    bool reading = false;
    bool writing = false;
    asio::steady_timer misc;
    asio::steady_timer retry;
    std::thread connector;
    std::chrono::milliseconds backoff;
    std::mt19937 rng;
    // Retained messages waiting for a slow broker: the newest value of each topic, sent in
    // the order the topics were first published (a $state after the values it sums up).
    std::unordered_map<std::string, std::string> pending_state;
    std::deque<std::string> pending_order;
    // Keeps the loop running while the connect runs on its thread (no other work may be
    // queued on the loop meanwhile).
    std::optional<asio::executor_work_guard<asio::io_context::executor_type>> work;
    std::deque<Message> queue;
    std::size_t inflight = 0;
    std::uint64_t dropped = 0;
    std::uint64_t connections = 0;
    std::string last_error;
    std::string last_logged;
    std::string refusal;   // the CONNACK's reason, when the broker refused
    std::string log_line;  // libmosquitto's last error line (OpenSSL's reason for TLS)

    std::string endpoint() const { return fmt::format("{}:{}", opt.host, opt.port); }

    void create();
    void begin_connect();
    void connect_returned(int rc, int err);
    void watch();
    void arm_read();
    void arm_write();
    void arm_misc();
    void after_io(int rc);
    void lost(std::string why);
    void close_descriptor() noexcept;
    [[nodiscard]] bool room() const { return inflight < opt.max_inflight && !mosquitto_want_write(m); }
    bool send(const Message& msg);
    void enqueue(Message msg);
    void drain();
    void connected_now();

    static void on_connect_cb(mosquitto*, void* obj, int rc);
    static void on_publish_cb(mosquitto*, void* obj, int mid);
    static void on_message_cb(mosquitto*, void* obj, const mosquitto_message* msg);
    static void on_log_cb(mosquitto*, void* obj, int level, const char* line);
};

void Client::Impl::create() {
    init_library();
    m = mosquitto_new(opt.client_id.empty() ? nullptr : opt.client_id.c_str(), true, this);
    if (m == nullptr) throw std::runtime_error(opt.log_name + ": cannot create a client: " + std::strerror(errno));
    mosquitto_int_option(m, MOSQ_OPT_PROTOCOL_VERSION, MQTT_PROTOCOL_V311);
    mosquitto_int_option(m, MOSQ_OPT_TCP_NODELAY, 1);
    mosquitto_connect_callback_set(m, &on_connect_cb);
    mosquitto_publish_callback_set(m, &on_publish_cb);
    mosquitto_message_callback_set(m, &on_message_cb);
    mosquitto_log_callback_set(m, &on_log_cb);
    if (!opt.username.empty()) {
        const int rc = mosquitto_username_pw_set(m, opt.username.c_str(),
                                                 opt.password.empty() ? nullptr : opt.password.c_str());
        if (rc != MOSQ_ERR_SUCCESS) throw std::runtime_error(opt.log_name + ": user name: " + describe(rc));
    }
    if (!opt.tls_ca_file.empty()) {
        const int rc = mosquitto_tls_set(m, opt.tls_ca_file.c_str(), nullptr,
                                         opt.tls_cert_file.empty() ? nullptr : opt.tls_cert_file.c_str(),
                                         opt.tls_key_file.empty() ? nullptr : opt.tls_key_file.c_str(),
                                         nullptr);
        if (rc != MOSQ_ERR_SUCCESS)
            throw std::runtime_error(fmt::format("{}: TLS files (CA {}, certificate {}, key {}): {}",
                                                 opt.log_name, opt.tls_ca_file, opt.tls_cert_file,
                                                 opt.tls_key_file, describe(rc)));
    }
    if (opt.will) {
        const Message& w = *opt.will;
        const int rc = mosquitto_will_set(m, w.topic.c_str(), static_cast<int>(w.payload.size()),
                                          w.payload.data(), opt.qos, w.retain);
        if (rc != MOSQ_ERR_SUCCESS) throw std::runtime_error(opt.log_name + ": last will: " + describe(rc));
    }
}

void Client::Impl::begin_connect() {
    phase = Phase::connecting;
    work.emplace(io.get_executor());
    refusal.clear();
    log_line.clear();
    if (connector.joinable()) connector.join();  // the last one has posted its result
    // The name lookup and the start of the TCP connect (non-blocking) off the loop.
    connector = std::thread([self = shared_from_this()] {
        const int rc = mosquitto_connect_async(self->m, self->opt.host.c_str(), self->opt.port,
                                               self->opt.keepalive_s);
        const int err = errno;
        asio::post(self->io, [self, rc, err] { self->connect_returned(rc, err); });
    });
}

void Client::Impl::connect_returned(int rc, int err) {
    work.reset();
    if (phase != Phase::connecting) return;
    if (rc != MOSQ_ERR_SUCCESS) {
        errno = err;
        lost(rc == MOSQ_ERR_EAI ? "cannot resolve the host name" : describe(rc));
        return;
    }
    phase = Phase::handshake;
    watch();
}

void Client::Impl::watch() {
    const int fd = mosquitto_socket(m);
    if (fd < 0) {
        lost("no socket after connecting");
        return;
    }
    const int copy = ::dup(fd);
    if (copy < 0) {
        lost(std::string("dup: ") + std::strerror(errno));
        return;
    }
    ++generation;
    sd.emplace(io, copy);
    arm_read();
    arm_write();
    arm_misc();
}

void Client::Impl::arm_read() {
    if (reading || !sd) return;
    reading = true;
    sd->async_wait(asio::posix::stream_descriptor::wait_read,
                   [self = shared_from_this(), gen = generation](boost::system::error_code ec) {
                       self->reading = false;
                       if (ec || gen != self->generation || self->phase == Phase::stopped) return;
                       self->after_io(mosquitto_loop_read(self->m, 1));
                   });
}

void Client::Impl::arm_write() {
    if (writing || !sd || !mosquitto_want_write(m)) return;
    writing = true;
    sd->async_wait(asio::posix::stream_descriptor::wait_write,
                   [self = shared_from_this(), gen = generation](boost::system::error_code ec) {
                       self->writing = false;
                       if (ec || gen != self->generation || self->phase == Phase::stopped) return;
                       self->after_io(mosquitto_loop_write(self->m, 1));
                   });
}

void Client::Impl::arm_misc() {
    misc.expires_after(1s);
    misc.async_wait([self = shared_from_this(), gen = generation](boost::system::error_code ec) {
        if (ec || gen != self->generation || !self->sd || self->phase == Phase::stopped) return;
        // The keepalive: a PINGREQ when due, the connection dropped when the broker has not
        // answered within keepalive_s (also a CONNACK that never came).
        const int rc = mosquitto_loop_misc(self->m);
        if (rc != MOSQ_ERR_SUCCESS || mosquitto_socket(self->m) < 0) {
            self->lost(fmt::format("no answer from the broker within the keepalive of {} s",
                                   self->opt.keepalive_s));
            return;
        }
        self->after_io(MOSQ_ERR_SUCCESS);
        self->arm_misc();
    });
}

void Client::Impl::after_io(int rc) {
    if (phase == Phase::stopped) return;
    if (rc != MOSQ_ERR_SUCCESS || mosquitto_socket(m) < 0) {
        std::string why = !refusal.empty() ? refusal : describe(rc == MOSQ_ERR_SUCCESS ? MOSQ_ERR_CONN_LOST : rc);
        // A failed TLS handshake: libmosquitto's log line holds OpenSSL's reason.
        if (rc == MOSQ_ERR_TLS) why = "TLS: " + (log_line.empty() ? why : log_line);
        lost(std::move(why));
        return;
    }
    drain();
    arm_read();
    arm_write();
}

void Client::Impl::close_descriptor() noexcept {
    ++generation;
    if (!sd) return;
    boost::system::error_code ignored;
    sd->cancel(ignored);
    sd->close(ignored);
    sd.reset();
}

void Client::Impl::lost(std::string why) {
    const bool was_connected = phase == Phase::connected;
    close_descriptor();
    misc.cancel();
    if (mosquitto_socket(m) >= 0) mosquitto_disconnect(m);  // our own timeout: drop it
    inflight = 0;
    pending_state.clear();  // the birth republishes the state
    pending_order.clear();
    phase = Phase::waiting;
    last_error = why;
    std::uniform_real_distribution<double> jitter(0.8, 1.2);
    const auto delay = std::chrono::milliseconds(
        static_cast<std::int64_t>(static_cast<double>(backoff.count()) * jitter(rng)));
    backoff = std::min(backoff * 2, opt.backoff_max);
    const std::string line =
        was_connected ? fmt::format("{}: connection to {} lost: {}", opt.log_name, endpoint(), why)
                      : fmt::format("{}: cannot connect to {}: {}", opt.log_name, endpoint(), why);
    // Each reason once at warning level; its repetitions while retrying at debug level.
    if (line != last_logged)
        spdlog::warn("{}; retrying in {:.1f} s", line, static_cast<double>(delay.count()) / 1000.0);
    else
        spdlog::debug("{}; retrying in {:.1f} s", line, static_cast<double>(delay.count()) / 1000.0);
    last_logged = line;
    if (owner && owner->on_disconnect) {
        asio::post(io, [self = shared_from_this(), why] {
            if (self->owner && self->owner->on_disconnect && self->phase != Phase::stopped)
                self->owner->on_disconnect(why);
        });
    }
    retry.expires_after(delay);
    retry.async_wait([self = shared_from_this()](boost::system::error_code ec) {
        if (!ec && self->phase == Phase::waiting) self->begin_connect();
    });
}

bool Client::Impl::send(const Message& msg) {
    int mid = 0;
    const int rc = mosquitto_publish(m, &mid, msg.topic.c_str(), static_cast<int>(msg.payload.size()),
                                     msg.payload.data(), opt.qos, msg.retain);
    if (rc == MOSQ_ERR_SUCCESS) {
        ++inflight;
        return true;
    }
    if (rc == MOSQ_ERR_NO_CONN) return false;
    // A topic or payload MQTT cannot carry: the message is refused, the rest goes on.
    spdlog::warn("{}: cannot publish {} ({} bytes): {}", opt.log_name, msg.topic, msg.payload.size(),
                 describe(rc));
    return true;
}

void Client::Impl::enqueue(Message msg) {
    if (queue.size() >= opt.queue_size) {
        queue.pop_front();
        ++dropped;
    }
    queue.push_back(std::move(msg));
}

void Client::Impl::drain() {
    while (phase == Phase::connected && room()) {
        if (!pending_order.empty()) {
            auto it = pending_state.find(pending_order.front());
            Message msg{it->first, std::move(it->second), true};
            pending_state.erase(it);
            pending_order.pop_front();
            if (!send(msg)) break;
        } else if (!queue.empty()) {
            if (!send(queue.front())) break;
            queue.pop_front();
        } else {
            break;
        }
    }
    arm_write();
}

void Client::Impl::connected_now() {
    phase = Phase::connected;
    ++connections;
    backoff = opt.backoff_min;
    inflight = 0;
    pending_state.clear();
    pending_order.clear();
    if (connections > 1)
        spdlog::info("{}: connected to {} again (connection {})", opt.log_name, endpoint(), connections);
    else
        spdlog::info("{}: connected to {}", opt.log_name, endpoint());
    last_logged.clear();
    last_error.clear();
    if (owner && owner->on_connect) owner->on_connect();
    drain();
}

void Client::Impl::on_connect_cb(mosquitto*, void* obj, int rc) {
    auto* self = static_cast<Impl*>(obj);
    if (rc != 0) {
        std::string why = mosquitto_connack_string(rc);
        while (!why.empty() && why.back() == '.') why.pop_back();
        self->refusal = "the broker refused the connection: " + why;
        return;
    }
    // Out of libmosquitto's callback: what on_connect publishes is then written at once.
    asio::post(self->io, [s = self->shared_from_this(), gen = self->generation] {
        if (s->phase == Phase::handshake && gen == s->generation) s->connected_now();
    });
}

void Client::Impl::on_publish_cb(mosquitto*, void* obj, int) {
    auto* self = static_cast<Impl*>(obj);
    if (self->inflight > 0) --self->inflight;
}

void Client::Impl::on_message_cb(mosquitto*, void* obj, const mosquitto_message* msg) {
    auto* self = static_cast<Impl*>(obj);
    std::string topic = msg->topic != nullptr ? msg->topic : "";
    std::string payload(static_cast<const char*>(msg->payload), static_cast<std::size_t>(msg->payloadlen));
    asio::post(self->io, [s = self->shared_from_this(), topic = std::move(topic),
                          payload = std::move(payload)]() mutable {
        if (s->phase == Phase::stopped || !s->owner || !s->owner->on_message) return;
        s->owner->on_message(std::move(topic), std::move(payload));
    });
}

void Client::Impl::on_log_cb(mosquitto*, void* obj, int level, const char* line) {
    if ((level & (MOSQ_LOG_ERR | MOSQ_LOG_WARNING)) != 0 && line != nullptr)
        static_cast<Impl*>(obj)->log_line = line;
}

Client::Client(asio::io_context& io, ClientOptions options)
    : impl_(std::make_shared<Impl>(io, std::move(options))) {
    impl_->owner = this;
}

Client::~Client() {
    stop();
    impl_->owner = nullptr;
}

void Client::start() {
    if (impl_->phase != Impl::Phase::idle) return;
    impl_->create();
    impl_->begin_connect();
}

void Client::stop(std::optional<Message> last, std::chrono::milliseconds flush) noexcept {
    Impl& i = *impl_;
    if (i.phase == Impl::Phase::stopped || i.phase == Impl::Phase::idle) {
        i.phase = Impl::Phase::stopped;
        return;
    }
    const bool was_connected = i.phase == Impl::Phase::connected;
    i.phase = Impl::Phase::stopped;
    i.retry.cancel();
    i.misc.cancel();
    if (i.connector.joinable()) i.connector.join();
    i.work.reset();
    i.close_descriptor();
    if (i.m == nullptr || mosquitto_socket(i.m) < 0) return;
    if (was_connected && last) i.send(*last);
    // Shutdown only, within `flush`: first until the broker has acknowledged what it was
    // sent (Mosquitto takes a PUBACK it cannot deliver to a closed socket for a failed
    // connection, and then publishes the will), then until DISCONNECT is written.
    const auto deadline = std::chrono::steady_clock::now() + flush;
    const auto pump = [&](bool acknowledged) {
        while (mosquitto_socket(i.m) >= 0 &&
               (mosquitto_want_write(i.m) || (acknowledged && i.inflight > 0))) {
            const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
                deadline - std::chrono::steady_clock::now());
            if (left.count() <= 0) return;
            const bool out = mosquitto_want_write(i.m);
            pollfd p{mosquitto_socket(i.m), static_cast<short>(POLLIN | (out ? POLLOUT : 0)), 0};
            if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) return;
            if ((p.revents & POLLOUT) != 0 && mosquitto_loop_write(i.m, 1) != MOSQ_ERR_SUCCESS) return;
            if ((p.revents & (POLLIN | POLLHUP | POLLERR)) != 0 &&
                mosquitto_loop_read(i.m, 1) != MOSQ_ERR_SUCCESS)
                return;
        }
    };
    if (was_connected) pump(true);
    if (mosquitto_socket(i.m) < 0) return;
    mosquitto_disconnect(i.m);
    pump(false);
}

void Client::publish(Message m) {
    Impl& i = *impl_;
    if (i.phase == Impl::Phase::stopped) return;
    if (i.phase != Impl::Phase::connected) {
        if (!m.retain) i.enqueue(std::move(m));  // the state: the birth republishes it
        return;
    }
    if (i.queue.empty() && i.pending_order.empty() && i.room()) {
        if (i.send(m)) {
            i.arm_write();
            return;
        }
    }
    if (m.retain) {
        const auto [it, added] = i.pending_state.try_emplace(m.topic);
        if (added) i.pending_order.push_back(m.topic);
        it->second = std::move(m.payload);
    } else
        i.enqueue(std::move(m));
    i.drain();
}

bool Client::publish_now(const Message& m) {
    if (impl_->phase != Impl::Phase::connected) return false;
    const bool ok = impl_->send(m);
    impl_->arm_write();
    return ok;
}

void Client::subscribe(const std::string& pattern, int qos) {
    if (impl_->phase != Impl::Phase::connected) return;
    const int rc = mosquitto_subscribe(impl_->m, nullptr, pattern.c_str(), qos);
    if (rc != MOSQ_ERR_SUCCESS)
        spdlog::warn("{}: cannot subscribe to {}: {}", impl_->opt.log_name, pattern, describe(rc));
    impl_->arm_write();
}

bool Client::connected() const noexcept {
    return impl_->phase == Impl::Phase::connected;
}
std::uint64_t Client::dropped() const noexcept {
    return impl_->dropped;
}
std::size_t Client::queued() const noexcept {
    return impl_->queue.size() + impl_->pending_state.size();
}
std::uint64_t Client::connections() const noexcept {
    return impl_->connections;
}
const std::string& Client::last_error() const noexcept {
    return impl_->last_error;
}

}  // namespace lidar::mqtt
