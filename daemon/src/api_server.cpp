// The socket API server (see api_server.hpp).
#include "api_server.hpp"

#include <grp.h>
#include <spdlog/spdlog.h>
#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/local/stream_protocol.hpp>
#include <boost/asio/write.hpp>
#include <boost/json.hpp>
#include <cstddef>
#include <deque>
#include <filesystem>
#include <fstream>
#include <lidar/proto/error_codes.hpp>
#include <lidar/proto/framer.hpp>
#include <lidar/proto/message.hpp>
#include <lidar/proto/methods.hpp>
#include <lidar/proto/params.hpp>
#include <set>
#include <sstream>
#include <unordered_map>

#ifndef LIDAR_VERSION
#define LIDAR_VERSION "0.0.0"
#endif

namespace lidar::daemon {

namespace asio = boost::asio;
namespace json = boost::json;
using proto::RpcError;
using local_stream = asio::local::stream_protocol;

namespace {

// Constant-time comparison: the time taken does not depend on where the strings differ.
bool same_secret(std::string_view a, std::string_view b) noexcept {
    unsigned char diff = a.size() == b.size() ? 0 : 1;
    const std::size_t n = std::max(a.size(), b.size());
    for (std::size_t i = 0; i < n; ++i) {
        const unsigned char x = i < a.size() ? static_cast<unsigned char>(a[i]) : 0;
        const unsigned char y = i < b.size() ? static_cast<unsigned char>(b[i]) : 0;
        diff = static_cast<unsigned char>(diff | (x ^ y));
    }
    return diff == 0;
}

std::string read_token(const std::string& path) {
    std::ifstream in(path);
    if (!in) throw std::runtime_error("api: cannot read the operator token file " + path);
    std::string token;
    std::getline(in, token);
    while (!token.empty() && (token.back() == '\r' || token.back() == ' ')) token.pop_back();
    if (token.size() < 16)
        throw std::runtime_error("api: the operator token in " + path +
                                 " is shorter than 16 characters");
    return token;
}

std::optional<model::TargetMode> parse_target(const std::string& s) {
    if (s == "infinity") return model::TargetMode::infinity;
    if (s == "max-capture") return model::TargetMode::max_capture;
    if (s == "dynamic-range") return model::TargetMode::dynamic_range;
    if (s == "given-q") return model::TargetMode::given_q;
    return std::nullopt;
}

}  // namespace

// One client connection, over either socket type.
class Session : public std::enable_shared_from_this<Session> {
  public:
    Session(ApiServer::Impl& server, SessionId id, bool tcp)
        : server_(server), id_(id), tcp_(tcp) {}
    virtual ~Session() = default;
    virtual void start() = 0;
    virtual void close() noexcept = 0;
    void send(std::string line);
    void send_and_close(std::string line);

    SessionId id() const noexcept { return id_; }
    bool tcp() const noexcept { return tcp_; }
    bool operator_role() const noexcept { return !tcp_ || authenticated_; }
    bool subscribed(std::string_view method) const {
        return all_events_ || events_.count(std::string(method)) > 0;
    }

    ApiServer::Impl& server_;
    SessionId id_;
    bool tcp_;
    bool authenticated_ = false;
    bool all_events_ = false;
    std::set<std::string> events_;
    std::deque<std::string> outbox_;
    bool writing_ = false;
    bool closing_ = false;
    // An asynchronous reply (stage.sync) is outstanding: the lines after that request wait,
    // so that replies go out in the order the requests came (API.md).
    bool paused_ = false;
    proto::LineFramer framer_;

    // Called (posted, never from inside handle_line) once the outstanding reply is sent:
    // handles the lines that waited and reads on.
    virtual void resume() = 0;

  protected:
    virtual void write_next() = 0;
    // Writes what the socket accepts without blocking; returns the bytes written. A failed
    // socket is closed.
    virtual std::size_t write_now(std::string_view bytes) = 0;
};

struct ApiServer::Impl {
    Impl(asio::io_context& io_, const config::Config& cfg_) : io(io_), cfg(cfg_) {}

    asio::io_context& io;
    const config::Config& cfg;
    Instrument* instrument = nullptr;
    std::unique_ptr<local_stream::acceptor> unix_acceptor;
    std::unique_ptr<asio::ip::tcp::acceptor> tcp_acceptor;
    std::string socket_path;
    std::string token;
    std::unordered_map<SessionId, std::shared_ptr<Session>> sessions;
    SessionId next_id = 1;
    bool stopped = false;

    void accept_unix();
    void accept_tcp();
    void remove(SessionId id) { sessions.erase(id); }
    void handle_line(Session& s, std::string_view line);
    void reply(Session& s, const json::value& id, proto::Result<json::object> result) {
        if (result.ok())
            s.send(proto::result_line(id, std::move(result.value())));
        else
            s.send(proto::error_line(id, result.error()));
    }
    // `scratch` is an arena for results that are serialised at once and never kept
    // (status.get); it is reset after each message.
    // For a method that answers later: `start` is called with the callback that replies (not
    // to a notification) and then lets the session go on with the lines after the request.
    // The session is paused before `start`: the reply may come at once, from inside it.
    template <class Start>
    void reply_later(Session& s, const json::value& request_id, bool notification, bool& async,
                     Start&& start) {
        async = true;
        s.paused_ = true;
        auto self = s.shared_from_this();
        std::function<void(proto::Result<json::object>)> done =
            [this, self, id = json::value(request_id),
             notification](proto::Result<json::object> res) {
                if (!notification) reply(*self, id, std::move(res));
                asio::post(io, [self] { self->resume(); });
            };
        start(std::move(done));
    }
    proto::Result<json::object> dispatch(Session& s, const proto::Request& r,
                                         const json::storage_ptr& scratch, bool notification,
                                         bool& async);

    // Backing store of that arena: the replies of status.get fit in it, so serving one
    // allocates only its reply line.
    alignas(std::max_align_t) std::array<unsigned char, 16 * 1024> scratch_buffer{};
};

void Session::send(std::string line) {
    if (closing_) return;
    if (outbox_.size() >= server_.cfg.api.max_queued_messages) {
        spdlog::warn("api: session {} dropped: {} messages queued (a client that does not read)",
                     id_, outbox_.size());
        closing_ = true;
        close();
        return;
    }
    if (!writing_ && outbox_.empty()) {
        // Nothing queued: write at once, without an asynchronous operation. Whatever the socket
        // does not take now is queued and written as it drains.
        const std::size_t written = write_now(line);
        if (closing_ || written == line.size()) return;
        line.erase(0, written);
    }
    outbox_.push_back(std::move(line));
    if (!writing_) write_next();
}

void Session::send_and_close(std::string line) {
    send(std::move(line));
    closing_ = true;
    if (!writing_) close();
}

template <class Socket>
class SocketSession final : public Session {
  public:
    SocketSession(ApiServer::Impl& server, SessionId id, bool tcp, Socket socket)
        : Session(server, id, tcp), socket_(std::move(socket)) {
        framer_ = proto::LineFramer(server.cfg.api.max_message_bytes);
    }
    void start() override {
        // For write_now(): a synchronous write that returns instead of blocking.
        boost::system::error_code ec;
        socket_.non_blocking(true, ec);
        direct_writes_ = !ec;
        read();
    }
    void close() noexcept override {
        boost::system::error_code ec;
        socket_.shutdown(Socket::shutdown_both, ec);
        socket_.close(ec);
        auto self = shared_from_this();
        asio::post(server_.io, [self] { self->server_.remove(self->id()); });
    }

  private:
    void read() {
        auto self = std::static_pointer_cast<SocketSession>(shared_from_this());
        socket_.async_read_some(asio::buffer(buffer_),
                                [self](boost::system::error_code ec, std::size_t n) {
                                    if (ec == asio::error::eof && !self->closing_) {
                                        // The client is done sending (it may only have shut
                                        // down its side): the replies queued go out first.
                                        self->closing_ = true;
                                        if (!self->writing_) self->close();
                                        return;
                                    }
                                    if (ec) {
                                        if (!self->closing_) self->close();
                                        return;
                                    }
                                    self->framer_.append(std::string_view(self->buffer_.data(), n));
                                    self->handle_buffered();
                                });
    }

    void resume() override {
        paused_ = false;
        if (!closing_) handle_buffered();
    }

    // Handles the complete lines buffered, then reads on; stops at a request whose reply is
    // outstanding (resume() continues).
    void handle_buffered() {
        while (!paused_) {
            const auto line = framer_.next_view();
            if (!line) break;
            server_.handle_line(*this, *line);
            if (closing_) return;
        }
        if (paused_) return;
        if (framer_.oversized()) {
            spdlog::warn("api: session {}: message longer than {} bytes; connection closed", id(),
                         framer_.max_line_bytes());
            send_and_close(proto::error_line(
                nullptr, proto::kOversizedMessage,
                fmt::format("message longer than {} bytes; closing the connection",
                            framer_.max_line_bytes())));
            return;
        }
        read();
    }

    std::size_t write_now(std::string_view bytes) override {
        if (!direct_writes_) return 0;
        boost::system::error_code ec;
        const std::size_t n = socket_.write_some(asio::buffer(bytes.data(), bytes.size()), ec);
        if (ec && ec != asio::error::would_block && ec != asio::error::try_again) {
            closing_ = true;
            close();
            return 0;
        }
        return n;
    }

    void write_next() override {
        if (outbox_.empty()) {
            writing_ = false;
            if (closing_) close();
            return;
        }
        writing_ = true;
        auto self = std::static_pointer_cast<SocketSession>(shared_from_this());
        asio::async_write(socket_, asio::buffer(outbox_.front()),
                          [self](boost::system::error_code ec, std::size_t) {
                              if (ec) {
                                  self->writing_ = false;
                                  self->closing_ = true;
                                  self->close();
                                  return;
                              }
                              self->outbox_.pop_front();
                              self->write_next();
                          });
    }

    Socket socket_;
    bool direct_writes_ = false;
    std::array<char, 8192> buffer_{};
};

void ApiServer::Impl::accept_unix() {
    unix_acceptor->async_accept([this](boost::system::error_code ec, local_stream::socket socket) {
        if (stopped) return;
        if (!ec) {
            if (sessions.size() >= cfg.api.max_clients) {
                spdlog::warn("api: refusing a client: {} sessions already", sessions.size());
                boost::system::error_code ignored;
                const std::string line =
                    proto::error_line(nullptr, proto::kBusy, "too many clients");
                asio::write(socket, asio::buffer(line), ignored);
            } else {
                auto s = std::make_shared<SocketSession<local_stream::socket>>(
                    *this, next_id++, false, std::move(socket));
                sessions[s->id()] = s;
                s->start();
            }
        }
        accept_unix();
    });
}

void ApiServer::Impl::accept_tcp() {
    tcp_acceptor->async_accept([this](boost::system::error_code ec, asio::ip::tcp::socket socket) {
        if (stopped) return;
        if (!ec) {
            if (sessions.size() >= cfg.api.max_clients) {
                spdlog::warn("api: refusing a TCP client: {} sessions already", sessions.size());
            } else {
                auto s = std::make_shared<SocketSession<asio::ip::tcp::socket>>(
                    *this, next_id++, true, std::move(socket));
                sessions[s->id()] = s;
                s->start();
            }
        }
        accept_tcp();
    });
}

void ApiServer::Impl::handle_line(Session& s, std::string_view line) {
    json::monotonic_resource arena(scratch_buffer.data(), scratch_buffer.size());
    const json::storage_ptr scratch(&arena);
    proto::ParsedMessage m = proto::parse_message(line);
    if (auto* f = std::get_if<proto::ParseFailure>(&m)) {
        s.send(proto::error_line(f->id, f->error));
        return;
    }
    if (auto* n = std::get_if<proto::Notification>(&m)) {
        // A notification is executed like a request; JSON-RPC says it gets no answer.
        proto::Request as_request{nullptr, n->method, n->params};
        bool async = false;
        (void)dispatch(s, as_request, scratch, true, async);
        return;
    }
    auto* r = std::get_if<proto::Request>(&m);
    if (!r) return;  // responses from clients need no answer
    bool async = false;
    auto result = dispatch(s, *r, scratch, false, async);
    if (!async) reply(s, r->id, std::move(result));
}

proto::Result<json::object> ApiServer::Impl::dispatch(Session& s, const proto::Request& r,
                                                      const json::storage_ptr& scratch,
                                                      bool notification, bool& async) {
    const json::value& p = r.params;
    if (!p.is_null() && !p.is_object()) return proto::invalid_params("params must be an object");
    Instrument& in = *instrument;
    const SessionId origin = s.id();
    if (r.method == "sim.control") {
        if (!s.operator_role())
            return RpcError{proto::kNotPermitted, "sim.control needs the operator role", {}};
        return in.sim_control(p.is_object() ? p.as_object() : json::object{});
    }
    const proto::MethodInfo* info = proto::find_method(r.method);
    if (!info) return RpcError{proto::kMethodNotFound, "unknown method '" + r.method + "'", {}};
    if (!info->read_only && !s.operator_role())
        return RpcError{proto::kNotPermitted,
                        r.method +
                            " needs the operator role: this TCP session is read-only "
                            "(session.authenticate with the operator token)",
                        {}};
    auto axis_param = [&]() -> proto::Result<std::string> {
        auto a = proto::get_optional_string(p, "axis");
        if (!a) return a.error();
        return a.value().value_or("z");
    };
#define LIDAR_CHECK(expr)                                \
    do {                                                 \
        if (auto st_ = (expr); !st_) return st_.error(); \
    } while (false)
    const std::string& m = r.method;
    if (m == "version.get") {
        LIDAR_CHECK(proto::check_params(p, m, {}));
        json::object o;
        o["version"] = LIDAR_VERSION;
        o["api"] = proto::kApiVersion;
        return o;
    }
    if (m == "session.authenticate") {
        LIDAR_CHECK(proto::check_params(p, m, {"token"}));
        auto t = proto::get_string(p, "token");
        if (!t) return t.error();
        json::object o;
        if (!s.tcp())
            return RpcError{proto::kNotPermitted,
                            "session.authenticate is for TCP sessions: a Unix-socket session "
                            "already has the operator role",
                            {}};
        if (token.empty() || !same_secret(t.value(), token)) {
            spdlog::warn("api: session {}: wrong operator token", s.id());
            return RpcError{proto::kNotPermitted, "wrong operator token", {}};
        }
        s.authenticated_ = true;
        o["role"] = "operator";
        return o;
    }
    if (m == "status.get") {
        LIDAR_CHECK(proto::check_params(p, m, {}));
        return in.status(scratch);
    }
    if (m == "stage.move" || m == "stage.move_relative") {
        const bool rel = m == "stage.move_relative";
        const char* key = rel ? "distance_um" : "position_um";
        LIDAR_CHECK(proto::check_params(p, m, {"axis", key}));
        auto axis = axis_param();
        if (!axis) return axis.error();
        auto v = proto::get_number(p, key);
        if (!v) return v.error();
        return in.stage_move(axis.value(), v.value(), rel, origin);
    }
    if (m == "stage.halt") {
        LIDAR_CHECK(proto::check_params(p, m, {"axis"}));
        auto a = proto::get_optional_string(p, "axis");
        if (!a) return a.error();
        return in.stage_halt(a.value());
    }
    if (m == "stage.home") {
        LIDAR_CHECK(proto::check_params(p, m, {"axis"}));
        auto axis = axis_param();
        if (!axis) return axis.error();
        return in.stage_home(axis.value(), origin);
    }
    if (m == "stage.sync") {
        LIDAR_CHECK(proto::check_params(p, m, {"axis", "position_um"}));
        auto axis = axis_param();
        if (!axis) return axis.error();
        auto pos = proto::get_optional_number(p, "position_um");
        if (!pos) return pos.error();
        reply_later(s, r.id, notification, async,
                    [&](auto done) { in.stage_sync(axis.value(), pos.value(), done); });
        return json::object{};
    }
    if (m == "laser.arm") {
        LIDAR_CHECK(proto::check_params(p, m, {}));
        return in.laser_arm();
    }
    if (m == "laser.disarm") {
        LIDAR_CHECK(proto::check_params(p, m, {}));
        return in.laser_disarm();
    }
    if (m == "laser.start") {
        LIDAR_CHECK(proto::check_params(p, m, {"rate_hz"}));
        auto rate = proto::get_optional_number(p, "rate_hz");
        if (!rate) return rate.error();
        return in.laser_start(rate.value());
    }
    if (m == "laser.stop") {
        LIDAR_CHECK(proto::check_params(p, m, {}));
        return in.laser_stop();
    }
    if (m == "acquire.profile") {
        LIDAR_CHECK(proto::check_params(p, m, {"shots", "record"}));
        auto shots = proto::get_optional_integer(p, "shots", 1, 10'000'000);
        if (!shots) return shots.error();
        auto record = proto::get_optional_bool(p, "record");
        if (!record) return record.error();
        std::optional<std::uint32_t> n;
        if (shots.value()) n = static_cast<std::uint32_t>(*shots.value());
        return in.acquire(n, record.value(), origin);
    }
    if (m == "focus.calibrate") {
        LIDAR_CHECK(proto::check_params(
            p, m, {"positions_um", "shots_per_position", "target", "target_q_um"}));
        Instrument::CalibrateRequest req;
        auto pos = proto::get_optional_number_array(p, "positions_um");
        if (!pos) return pos.error();
        if (pos.value() && pos.value()->size() < 2)
            return proto::invalid_params("parameter 'positions_um' needs at least 2 positions");
        req.positions_um = pos.value();
        auto shots = proto::get_optional_integer(p, "shots_per_position", 1, 10'000'000);
        if (!shots) return shots.error();
        if (shots.value()) req.shots_per_position = static_cast<std::uint32_t>(*shots.value());
        auto target = proto::get_optional_choice(
            p, "target", {"infinity", "max-capture", "dynamic-range", "given-q"});
        if (!target) return target.error();
        if (target.value()) req.target = parse_target(*target.value());
        auto q = proto::get_optional_number(p, "target_q_um");
        if (!q) return q.error();
        req.target_q_um = q.value();
        return in.calibrate(req, origin);
    }
    if (m == "focus.cancel") {
        LIDAR_CHECK(proto::check_params(p, m, {"operation"}));
        auto op = proto::get_optional_operation(p);
        if (!op) return op.error();
        return in.cancel(op.value());
    }
    if (m == "focus.set_target") {
        LIDAR_CHECK(proto::check_params(p, m, {"target", "target_q_um"}));
        auto target = proto::get_optional_choice(
            p, "target", {"infinity", "max-capture", "dynamic-range", "given-q"});
        if (!target) return target.error();
        if (!target.value()) return proto::invalid_params("missing parameter 'target'");
        auto q = proto::get_optional_number(p, "target_q_um");
        if (!q) return q.error();
        return in.set_target(*parse_target(*target.value()), q.value(), origin);
    }
    if (m == "focus.history") {
        LIDAR_CHECK(proto::check_params(p, m, {"limit"}));
        auto limit = proto::get_optional_integer(p, "limit", 1, 1000);
        if (!limit) return limit.error();
        return in.history(static_cast<std::size_t>(limit.value().value_or(20)));
    }
    if (m == "monitor.get") {
        LIDAR_CHECK(proto::check_params(p, m, {}));
        return in.monitor();
    }
    if (m == "model.efficiency") {
        LIDAR_CHECK(proto::check_params(p, m, {"z_m", "q_um"}));
        auto z = proto::get_number_array(p, "z_m");
        if (!z) return z.error();
        auto q = proto::get_optional_number(p, "q_um");
        if (!q) return q.error();
        return in.efficiency(z.value(), q.value());
    }
    if (m == "events.subscribe") {
        LIDAR_CHECK(proto::check_params(p, m, {"events"}));
        auto names = proto::get_optional_string_array(p, "events");
        if (!names) return names.error();
        // The new set replaces the session's old one ([] unsubscribes); all names are
        // checked before anything changes.
        json::array subscribed;
        if (!names.value()) {
            s.all_events_ = true;
            s.events_.clear();
            for (const auto& n : proto::kNotifications) subscribed.push_back(json::string(n.name));
        } else {
            for (const auto& n : *names.value())
                if (!proto::find_notification(n))
                    return proto::invalid_params("parameter 'events': unknown notification '" + n +
                                                 "'");
            s.all_events_ = false;
            s.events_.clear();
            for (const auto& n : *names.value()) {
                s.events_.insert(n);
                subscribed.push_back(json::string(n));
            }
        }
        json::object o;
        o["subscribed"] = std::move(subscribed);
        return o;
    }
    if (m == "fault.clear") {
        LIDAR_CHECK(proto::check_params(p, m, {}));
        reply_later(s, r.id, notification, async, [&](auto done) { in.clear_fault(done); });
        return json::object{};
    }
    if (m == "config.get") {
        LIDAR_CHECK(proto::check_params(p, m, {}));
        json::object o;
        o["source"] = cfg.source;
        o["toml"] = cfg.effective_toml;
        return o;
    }
#undef LIDAR_CHECK
    return RpcError{
        proto::kInternalError, "method '" + m + "' is in the table but has no handler", {}};
}

ApiServer::ApiServer(asio::io_context& io, const config::Config& config)
    : impl_(std::make_unique<Impl>(io, config)) {}

ApiServer::~ApiServer() {
    stop();
}

void ApiServer::attach(Instrument& instrument) noexcept {
    instrument_ = &instrument;
    impl_->instrument = &instrument;
}

void ApiServer::start() {
    const auto& api = impl_->cfg.api;
    impl_->socket_path = api.unix_socket;
    const std::filesystem::path path(api.unix_socket);
    std::error_code ec;
    if (path.has_parent_path()) std::filesystem::create_directories(path.parent_path(), ec);
    // A socket file left by a crashed run is removed; anything else at that path is not.
    if (std::filesystem::is_socket(path, ec)) std::filesystem::remove(path, ec);
    try {
        impl_->unix_acceptor = std::make_unique<local_stream::acceptor>(
            impl_->io, local_stream::endpoint(api.unix_socket));
    } catch (const boost::system::system_error& e) {
        throw std::runtime_error("api: cannot listen on " + api.unix_socket + ": " +
                                 e.code().message());
    }
    // The service runs with umask 0027: give the socket the configured mode and group.
    if (::chmod(api.unix_socket.c_str(), static_cast<mode_t>(api.socket_mode)) != 0)
        throw std::runtime_error("api: cannot set the mode of " + api.unix_socket);
    if (!api.socket_group.empty()) {
        if (const group* g = ::getgrnam(api.socket_group.c_str());
            !g || ::chown(api.unix_socket.c_str(), static_cast<uid_t>(-1), g->gr_gid) != 0)
            throw std::runtime_error("api: cannot give " + api.unix_socket + " to group " +
                                     api.socket_group);
    }
    impl_->accept_unix();
    spdlog::info("api: listening on {}", api.unix_socket);
    if (api.tcp_enabled) {
        if (!api.operator_token_file.empty()) impl_->token = read_token(api.operator_token_file);
        try {
            const auto address = asio::ip::make_address(api.tcp_address);
            impl_->tcp_acceptor = std::make_unique<asio::ip::tcp::acceptor>(
                impl_->io,
                asio::ip::tcp::endpoint(address, static_cast<unsigned short>(api.tcp_port)));
        } catch (const boost::system::system_error& e) {
            throw std::runtime_error(fmt::format("api: cannot listen on tcp {}:{}: {}",
                                                 api.tcp_address, api.tcp_port,
                                                 e.code().message()));
        }
        impl_->accept_tcp();
        spdlog::info("api: listening on tcp {}:{} ({})", api.tcp_address,
                     impl_->tcp_acceptor->local_endpoint().port(),
                     impl_->token.empty() ? "read-only: no operator token configured"
                                          : "operator token required to control");
    }
}

void ApiServer::stop() noexcept {
    if (impl_->stopped) return;
    impl_->stopped = true;
    boost::system::error_code ec;
    if (impl_->unix_acceptor) {
        impl_->unix_acceptor->close(ec);
        std::error_code fec;
        std::filesystem::remove(impl_->socket_path, fec);
    }
    if (impl_->tcp_acceptor) impl_->tcp_acceptor->close(ec);
    auto sessions = impl_->sessions;
    for (auto& [id, s] : sessions) s->close();
    impl_->sessions.clear();
}

void ApiServer::broadcast(std::string_view method, const json::object& params, SessionId origin) {
    const proto::NotificationInfo* info = proto::find_notification(method);
    const std::string line = proto::notification_line(method, params);
    // Copy: a send can drop a session (and erase it) while we iterate.
    std::vector<std::shared_ptr<Session>> targets;
    for (auto& [id, s] : impl_->sessions) {
        const bool starter = id == origin && info && info->always_to_starter;
        if (starter || s->subscribed(method)) targets.push_back(s);
    }
    for (auto& s : targets) s->send(line);
}

std::size_t ApiServer::sessions() const noexcept {
    return impl_->sessions.size();
}

}  // namespace lidar::daemon
