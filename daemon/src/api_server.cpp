// The socket API server (see api_server.hpp).
#include "api_server.hpp"

#include <grp.h>
#include <spdlog/spdlog.h>
#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/local/stream_protocol.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/write.hpp>
#include <boost/json.hpp>
#include <chrono>
#include <cstddef>
#include <deque>
#include <filesystem>
#include <fstream>
#include <lidar/config/text_file.hpp>
#include <lidar/proto/error_codes.hpp>
#include <lidar/proto/framer.hpp>
#include <lidar/proto/message.hpp>
#include <lidar/proto/methods.hpp>
#include <lidar/proto/params.hpp>
#include <lidar/proto/registry.hpp>
#include <optional>
#include <set>
#include <sstream>
#include <unordered_map>

namespace lidar::daemon {

namespace asio = boost::asio;
namespace json = boost::json;
using proto::RpcError;
using local_stream = asio::local::stream_protocol;


// How a session reached the daemon: the Unix socket (the operator role), TCP or a message
// transport (the web page's WebSocket); the last two are read-only until they authenticate.
enum class Transport : std::uint8_t { unix_socket, tcp, channel };

// One client connection, over any transport.
class Session : public std::enable_shared_from_this<Session> {
  public:
    Session(ApiServer::Impl& server, SessionId id, Transport transport)
        : server_(server), id_(id), transport_(transport), tcp_(transport != Transport::unix_socket) {}
    virtual ~Session() = default;
    virtual void start() = 0;
    virtual void close() noexcept = 0;
    void send(std::string line);
    void send_and_close(std::string line);

    SessionId id() const noexcept { return id_; }
    // A network session (TCP or a message transport): read-only until it authenticates.
    bool tcp() const noexcept { return tcp_; }
    Transport transport() const noexcept { return transport_; }
    bool operator_role() const noexcept { return !tcp_ || authenticated_; }
    // `only_by_name`: a notification sent only to sessions that named it (NotificationInfo).
    bool subscribed(std::string_view method, bool only_by_name) const {
        return (all_events_ && !only_by_name) || events_.count(std::string(method)) > 0;
    }

    using Clock = std::chrono::steady_clock;

    ApiServer::Impl& server_;
    SessionId id_;
    Transport transport_;
    bool tcp_;
    std::string peer_;  // TCP: the client's address (limits and lockouts go by it)
    bool authenticated_ = false;
    std::size_t queued_bytes_ = 0;  // in outbox_
    Clock::time_point last_request_ = Clock::now();
    std::optional<Clock::time_point> partial_since_;  // a line begun and not yet ended
    bool all_events_ = false;
    std::set<std::string> events_;
    std::deque<std::string> outbox_;
    bool writing_ = false;
    bool closing_ = false;
    // The call being answered: its id, and whether it was a notification (no reply). Open
    // until its handler replies.
    json::value call_id_;
    bool call_notification_ = false;
    bool call_open_ = false;
    // A call's reply is outstanding after its handler returned (stage.sync): the lines after
    // that request wait, so that replies go out in the order the requests came (API.md).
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
    Impl(asio::io_context& io_, const config::Config& cfg_, const proto::MethodRegistry& methods_)
        : io(io_), cfg(cfg_), methods(methods_) {}

    asio::io_context& io;
    const config::Config& cfg;
    const proto::MethodRegistry& methods;
    std::unique_ptr<local_stream::acceptor> unix_acceptor;
    std::unique_ptr<asio::ip::tcp::acceptor> tcp_acceptor;
    std::string socket_path;
    std::string token;
    std::unordered_map<SessionId, std::shared_ptr<Session>> sessions;
    SessionId next_id = 1;
    bool stopped = false;
    std::unique_ptr<asio::steady_timer> sweep_timer;

    // Wrong operator tokens by client address: a burst locks the address out for a while,
    // and is logged once when it starts and once when the lockout begins.
    struct AuthFailures {
        std::deque<Session::Clock::time_point> recent;  // within auth_window
        Session::Clock::time_point locked_until{};
        std::size_t refused_while_locked = 0;
    };
    static constexpr std::chrono::seconds auth_window{60};
    static constexpr std::size_t auth_failures_to_lock = 10;
    static constexpr std::chrono::seconds auth_lockout{60};
    static constexpr std::chrono::milliseconds auth_failure_delay{1000};
    std::unordered_map<std::string, AuthFailures> auth_failures;

    void accept_unix();
    void accept_tcp();
    std::size_t count_sessions(Transport transport, const std::string* peer = nullptr) const {
        std::size_t n = 0;
        for (const auto& [id, session] : sessions)
            if (session->transport() == transport && (!peer || session->peer_ == *peer)) ++n;
        return n;
    }
    // Every second: closes sessions whose line does not end within line_timeout_s and idle
    // read-only TCP sessions (api.tcp_idle_timeout_s).
    void sweep();
    // session.authenticate with a wrong token, or from a locked-out address: the reply
    // comes after auth_failure_delay, the session waiting meanwhile.
    RpcError refuse_token(Session& s, bool locked);
    void remove(SessionId id) { sessions.erase(id); }
    void handle_line(Session& s, std::string_view line);
    void reply(Session& s, const json::value& id, proto::Result<json::object> result) {
        if (result.ok())
            s.send(proto::result_line(id, std::move(result.value())));
        else
            s.send(proto::error_line(id, result.error()));
    }
    // Runs one call from the registry; its reply (none for a notification) is sent when its
    // handler gives it, at once or later: the session's next lines wait until then.
    // `scratch` is an arena for results that are serialised at once and never kept
    // (status.get); it is reset after each message.
    void call(Session& s, const json::value& id, std::string_view method, const json::value& params,
              bool notification, const json::storage_ptr& scratch);
    // The reply of the open call of `session`; nothing when the session is gone.
    void answer(SessionId session, proto::Result<json::object> result);
    void authenticate(SessionId session, const std::string& given, proto::Reply reply);
    proto::Result<json::object> subscribe(SessionId session,
                                          const std::optional<std::vector<std::string>>& names);

    // Backing store of that arena: the replies of status.get fit in it, so serving one
    // allocates only its reply line.
    alignas(std::max_align_t) std::array<unsigned char, 16 * 1024> scratch_buffer{};
};

void Session::send(std::string line) {
    if (closing_) return;
    if (outbox_.size() >= server_.cfg.api.max_queued_messages ||
        queued_bytes_ + line.size() > server_.cfg.api.max_queued_bytes) {
        spdlog::warn(
            "api: session {} dropped: {} bytes in {} messages queued (a client that does not read)",
            id_, queued_bytes_, outbox_.size());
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
    queued_bytes_ += line.size();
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
    SocketSession(ApiServer::Impl& server, SessionId id, Transport transport, Socket socket)
        : Session(server, id, transport), socket_(std::move(socket)) {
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
        bool got_line = false;
        while (!paused_) {
            const auto line = framer_.next_view();
            if (!line) break;
            got_line = true;
            last_request_ = Clock::now();
            server_.handle_line(*this, *line);
            if (closing_) return;
        }
        // The line timeout runs from when the unfinished line began (as far as we can
        // tell: the first read that left it unfinished).
        if (framer_.pending_bytes() == 0)
            partial_since_.reset();
        else if (got_line || !partial_since_)
            partial_since_ = Clock::now();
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
                              self->queued_bytes_ -= self->outbox_.front().size();
                              self->outbox_.pop_front();
                              self->write_next();
                          });
    }

    Socket socket_;
    bool direct_writes_ = false;
    std::array<char, 8192> buffer_{};
};

// A session over a MessageChannel: the transport frames the messages (a WebSocket message
// is one JSON-RPC object); the session queues what it sends (bounded, as for a socket) and
// holds back the messages that arrive while a reply is outstanding.
class ChannelSession final : public Session {
  public:
    ChannelSession(ApiServer::Impl& server, SessionId id, std::shared_ptr<MessageChannel> channel)
        : Session(server, id, Transport::channel), channel_(std::move(channel)) {}
    void start() override {}
    void close() noexcept override {
        if (closed_) return;
        closed_ = true;
        closing_ = true;
        inbox_.clear();
        channel_->close();
        auto self = shared_from_this();
        asio::post(server_.io, [self] { self->server_.remove(self->id()); });
    }
    void detached() noexcept {
        closed_ = true;  // the transport is gone: nothing more to close or write
        closing_ = true;
        inbox_.clear();
    }
    void deliver(std::string message) {
        if (closing_) return;
        if (paused_ || !inbox_.empty()) {
            // A reply is outstanding: the message waits its turn, within the same bound as
            // the messages queued to send.
            if (inbox_.size() >= server_.cfg.api.max_queued_messages) {
                spdlog::warn("api: session {} from {} dropped: {} messages sent while a reply "
                             "was outstanding",
                             id(), peer_, inbox_.size());
                close();
                return;
            }
            inbox_.push_back(std::move(message));
            return;
        }
        last_request_ = Clock::now();
        server_.handle_line(*this, message);
    }

  private:
    void resume() override {
        paused_ = false;
        while (!paused_ && !closing_ && !inbox_.empty()) {
            const std::string message = std::move(inbox_.front());
            inbox_.pop_front();
            last_request_ = Clock::now();
            server_.handle_line(*this, message);
        }
    }
    std::size_t write_now(std::string_view) override { return 0; }
    void write_next() override {
        if (outbox_.empty() || closed_) {
            writing_ = false;
            if (closing_ && !closed_) close();
            return;
        }
        writing_ = true;
        auto self = std::static_pointer_cast<ChannelSession>(shared_from_this());
        channel_->write(outbox_.front(), [self](bool ok) {
            if (!ok || self->closed_) {
                self->writing_ = false;
                if (!self->closed_) self->close();
                return;
            }
            self->queued_bytes_ -= self->outbox_.front().size();
            self->outbox_.pop_front();
            self->write_next();
        });
    }

    std::shared_ptr<MessageChannel> channel_;
    std::deque<std::string> inbox_;
    bool closed_ = false;
};

void ApiServer::Impl::accept_unix() {
    unix_acceptor->async_accept([this](boost::system::error_code ec, local_stream::socket socket) {
        if (stopped) return;
        if (!ec) {
            if (count_sessions(Transport::unix_socket) >= cfg.api.max_clients) {
                spdlog::warn("api: refusing a client: {} Unix-socket sessions already",
                             count_sessions(Transport::unix_socket));
                boost::system::error_code ignored;
                const std::string line =
                    proto::error_line(nullptr, proto::kBusy, "too many clients");
                asio::write(socket, asio::buffer(line), ignored);
            } else {
                auto s = std::make_shared<SocketSession<local_stream::socket>>(
                    *this, next_id++, Transport::unix_socket, std::move(socket));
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
            boost::system::error_code addr_ec;
            const auto remote = socket.remote_endpoint(addr_ec);
            const std::string peer = addr_ec ? std::string("?") : remote.address().to_string();
            std::string refusal;
            if (count_sessions(Transport::tcp) >= cfg.api.max_tcp_clients)
                refusal = fmt::format("too many TCP clients ({})", cfg.api.max_tcp_clients);
            else if (count_sessions(Transport::tcp, &peer) >= cfg.api.max_tcp_clients_per_address)
                refusal = fmt::format("too many TCP clients from {} ({})", peer,
                                      cfg.api.max_tcp_clients_per_address);
            if (!refusal.empty()) {
                spdlog::warn("api: refusing a TCP client from {}: {}", peer, refusal);
                boost::system::error_code ignored;
                socket.non_blocking(true, ignored);
                const std::string line = proto::error_line(nullptr, proto::kBusy, refusal);
                socket.write_some(asio::buffer(line), ignored);
            } else {
                auto s = std::make_shared<SocketSession<asio::ip::tcp::socket>>(
                    *this, next_id++, Transport::tcp, std::move(socket));
                s->peer_ = peer;
                sessions[s->id()] = s;
                s->start();
            }
        }
        accept_tcp();
    });
}

void ApiServer::Impl::sweep() {
    if (stopped) return;
    const auto now = Session::Clock::now();
    const auto line_limit = std::chrono::duration<double>(cfg.api.line_timeout_s);
    const auto idle_limit = std::chrono::duration<double>(cfg.api.tcp_idle_timeout_s);
    std::vector<std::pair<std::shared_ptr<Session>, std::string>> to_close;
    for (const auto& [id, s] : sessions) {
        if (s->closing_ || s->paused_) continue;
        if (s->partial_since_ && now - *s->partial_since_ > line_limit) {
            to_close.emplace_back(
                s, fmt::format("a line begun was not ended within {} s", cfg.api.line_timeout_s));
        } else if (s->tcp() && !s->authenticated_ && !s->all_events_ && s->events_.empty() &&
                   now - s->last_request_ > idle_limit) {
            to_close.emplace_back(s, fmt::format("no request for {} s on a read-only TCP session",
                                                 cfg.api.tcp_idle_timeout_s));
        }
    }
    for (auto& [session, why] : to_close) {
        spdlog::info("api: session {}{}: {}; closing", session->id(),
                     session->peer_.empty() ? "" : " from " + session->peer_, why);
        session->send_and_close(
            proto::error_line(nullptr, proto::kInvalidRequest, why + "; closing"));
    }
    // Forget addresses whose failures and lockout are over.
    for (auto it = auth_failures.begin(); it != auth_failures.end();) {
        auto& f = it->second;
        while (!f.recent.empty() && now - f.recent.front() > auth_window) f.recent.pop_front();
        if (f.recent.empty() && now >= f.locked_until) {
            if (f.refused_while_locked > 0)
                spdlog::warn("api: lockout of {} over ({} attempts refused meanwhile)", it->first,
                             f.refused_while_locked);
            it = auth_failures.erase(it);
        } else {
            ++it;
        }
    }
    sweep_timer->expires_after(std::chrono::seconds(1));
    sweep_timer->async_wait([this](boost::system::error_code ec) {
        if (!ec) sweep();
    });
}

RpcError ApiServer::Impl::refuse_token(Session& s, bool locked) {
    auto& f = auth_failures[s.peer_];
    const auto now = Session::Clock::now();
    if (locked) {
        ++f.refused_while_locked;
        return RpcError{
            proto::kNotPermitted,
            fmt::format(
                "too many wrong operator tokens from {}: locked out for {} s", s.peer_,
                std::chrono::duration_cast<std::chrono::seconds>(f.locked_until - now).count() + 1),
            {}};
    }
    while (!f.recent.empty() && now - f.recent.front() > auth_window) f.recent.pop_front();
    f.recent.push_back(now);
    if (f.recent.size() == 1) {
        spdlog::warn("api: session {} from {}: wrong operator token", s.id(), s.peer_);
    } else if (f.recent.size() >= auth_failures_to_lock) {
        f.locked_until = now + auth_lockout;
        spdlog::warn("api: {} wrong operator tokens from {} within {} s: locked out for {} s",
                     f.recent.size(), s.peer_, auth_window.count(), auth_lockout.count());
        f.recent.clear();
    }
    return RpcError{proto::kNotPermitted, "wrong operator token", {}};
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
        call(s, nullptr, n->method, n->params, true, scratch);
        return;
    }
    auto* r = std::get_if<proto::Request>(&m);
    if (!r) return;  // responses from clients need no answer
    call(s, r->id, r->method, r->params, false, scratch);
}

void ApiServer::Impl::call(Session& s, const json::value& id, std::string_view method,
                           const json::value& params, bool notification,
                           const json::storage_ptr& scratch) {
    s.call_id_ = id;
    s.call_notification_ = notification;
    s.call_open_ = true;
    const proto::CallContext context{s.id(), s.operator_role(), scratch};
    // Two words, trivially copyable: std::function holds this callback without allocating.
    methods.call(method, params, context,
                 [this, session = s.id()](proto::Result<json::object> result) {
                     answer(session, std::move(result));
                 });
    if (s.call_open_) s.paused_ = true;
}

void ApiServer::Impl::answer(SessionId session, proto::Result<json::object> result) {
    const auto it = sessions.find(session);
    if (it == sessions.end()) return;
    Session& s = *it->second;
    if (!s.call_open_) return;  // a second reply to one call: ignored
    s.call_open_ = false;
    if (!s.call_notification_) reply(s, s.call_id_, std::move(result));
    if (s.paused_) {
        // Posted, never run from inside the handler: handles the lines that waited.
        asio::post(io, [self = it->second] { self->resume(); });
    }
}

void ApiServer::Impl::authenticate(SessionId session, const std::string& given,
                                   proto::Reply reply) {
    const auto it = sessions.find(session);
    if (it == sessions.end()) {
        reply(RpcError{proto::kInternalError, fmt::format("no session {}", session), {}});
        return;
    }
    Session& s = *it->second;
    if (!s.tcp()) {
        reply(RpcError{proto::kNotPermitted,
                       "session.authenticate is for TCP sessions: a Unix-socket session "
                       "already has the operator role",
                       {}});
        return;
    }
    const auto lock = auth_failures.find(s.peer_);
    const bool locked =
        lock != auth_failures.end() && Session::Clock::now() < lock->second.locked_until;
    if (locked || token.empty() || !same_secret(given, token)) {
        // Answered late, the session waiting meanwhile: one guess per second per
        // connection, and a burst from one address locks it out.
        RpcError refusal = refuse_token(s, locked);
        auto timer = std::make_shared<asio::steady_timer>(io, auth_failure_delay);
        timer->async_wait([timer, reply = std::move(reply), refusal = std::move(refusal)](
                              boost::system::error_code) { reply(refusal); });
        return;
    }
    s.authenticated_ = true;
    json::object o;
    o["role"] = "operator";
    reply(std::move(o));
}

proto::Result<json::object> ApiServer::Impl::subscribe(
    SessionId session, const std::optional<std::vector<std::string>>& names) {
    const auto it = sessions.find(session);
    if (it == sessions.end())
        return RpcError{proto::kInternalError, fmt::format("no session {}", session), {}};
    Session& s = *it->second;
    // The new set replaces the session's old one ([] unsubscribes); all names are checked
    // before anything changes.
    json::array subscribed;
    if (!names) {
        s.all_events_ = true;
        s.events_.clear();
        for (const auto& n : proto::kNotifications)
            if (!n.only_by_name) subscribed.push_back(json::string(n.name));
    } else {
        for (const auto& n : *names)
            if (!proto::find_notification(n))
                return proto::invalid_params("parameter 'events': unknown notification '" + n +
                                             "'");
        s.all_events_ = false;
        s.events_.clear();
        for (const auto& n : *names) {
            s.events_.insert(n);
            subscribed.push_back(json::string(n));
        }
    }
    json::object o;
    o["subscribed"] = std::move(subscribed);
    return o;
}

ApiServer::ApiServer(asio::io_context& io, const config::Config& config,
                     const proto::MethodRegistry& methods)
    : impl_(std::make_unique<Impl>(io, config, methods)) {}

ApiServer::~ApiServer() {
    stop();
}

void ApiServer::authenticate(SessionId session, const std::string& token, proto::Reply reply) {
    impl_->authenticate(session, token, std::move(reply));
}

proto::Result<json::object> ApiServer::subscribe(
    SessionId session, const std::optional<std::vector<std::string>>& events) {
    return impl_->subscribe(session, events);
}

void ApiServer::start() {
    const auto& api = impl_->cfg.api;
    impl_->socket_path = api.unix_socket;
    const std::filesystem::path path(api.unix_socket);
    std::error_code ec;
    if (path.has_parent_path()) std::filesystem::create_directories(path.parent_path(), ec);
    // A socket file left by a crashed run is removed; one that another instance still
    // serves is not (that would orphan it), and nor is anything else at that path.
    check_socket_free(api.unix_socket);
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
    impl_->sweep_timer = std::make_unique<asio::steady_timer>(impl_->io);
    impl_->sweep();
    spdlog::info("api: listening on {}", api.unix_socket);
    // The token serves TCP sessions and the web page's alike.
    if ((api.tcp_enabled || impl_->cfg.web.enabled) && !api.operator_token_file.empty())
        impl_->token = read_operator_token(api.operator_token_file);
    if (api.tcp_enabled) {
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
    if (impl_->sweep_timer) impl_->sweep_timer->cancel();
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
        if (starter || s->subscribed(method, info && info->only_by_name)) targets.push_back(s);
    }
    for (auto& s : targets) s->send(line);
}

std::size_t ApiServer::sessions() const noexcept {
    return impl_->sessions.size();
}

SessionId ApiServer::attach(std::shared_ptr<MessageChannel> channel, std::string peer,
                            bool operator_role) {
    auto s = std::make_shared<ChannelSession>(*impl_, impl_->next_id++, std::move(channel));
    s->peer_ = std::move(peer);
    s->authenticated_ = operator_role;
    impl_->sessions[s->id()] = s;
    return s->id();
}

void ApiServer::deliver(SessionId session, std::string message) {
    const auto it = impl_->sessions.find(session);
    if (it == impl_->sessions.end() || it->second->transport() != Transport::channel) return;
    auto keep = it->second;  // a handler may remove the session
    static_cast<ChannelSession&>(*keep).deliver(std::move(message));
}

void ApiServer::oversized(SessionId session) {
    const auto it = impl_->sessions.find(session);
    if (it == impl_->sessions.end() || it->second->transport() != Transport::channel) return;
    auto keep = it->second;
    const std::size_t limit = impl_->cfg.api.max_message_bytes;
    spdlog::warn("api: session {} from {}: message longer than {} bytes; connection closed",
                 session, keep->peer_, limit);
    keep->send_and_close(proto::error_line(
        nullptr, proto::kOversizedMessage,
        fmt::format("message longer than {} bytes; closing the connection", limit)));
}

void ApiServer::detach(SessionId session) noexcept {
    const auto it = impl_->sessions.find(session);
    if (it == impl_->sessions.end() || it->second->transport() != Transport::channel) return;
    static_cast<ChannelSession&>(*it->second).detached();
    impl_->sessions.erase(it);
}

const std::string& ApiServer::operator_token() const noexcept {
    return impl_->token;
}

}  // namespace lidar::daemon
