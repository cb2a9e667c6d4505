// The web front end (see web_server.hpp).
#include "web_server.hpp"

#include <lidar/core/version.hpp>
#include <spdlog/spdlog.h>

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <cctype>
#include <chrono>
#include <deque>
#include <limits>
#include <optional>
#include <lidar/proto/error_codes.hpp>
#include <lidar/proto/message.hpp>
#include <string>
#include <unordered_map>
#include <utility>

namespace lidar::daemon {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;

namespace {

// "lidar-focusd/0.1.0": the version, not the commit (a client need not know more).
const std::string kServer = "lidar-focusd/" + std::string(lidar::package_version());
// The page runs its own script and style only: no inline code, no other origin.
constexpr std::string_view kContentSecurityPolicy =
    "default-src 'self'; connect-src 'self'; img-src 'self' data:; frame-ancestors 'none'; "
    "base-uri 'none'; form-action 'none'";

// What a client sent that a person should read in a log: printable, and short.
std::string printable(std::string_view text, std::size_t max = 80) {
    std::string out;
    for (const char c : text.substr(0, max)) {
        const auto u = static_cast<unsigned char>(c);
        out += (u >= 0x20 && u < 0x7F) ? c : '?';
    }
    if (text.size() > max) out += "...";
    return out;
}

}  // namespace

class Connection {
  public:
    virtual ~Connection() = default;
    virtual void close() noexcept = 0;
};

struct WebServer::Impl : std::enable_shared_from_this<WebServer::Impl> {
    Impl(asio::io_context& io_, const config::Config& cfg_, ApiServer& api_)
        : io(io_), cfg(cfg_), api(api_) {}

    asio::io_context& io;
    const config::Config& cfg;
    ApiServer& api;
    std::unique_ptr<tcp::acceptor> acceptor;
    bool stopped = false;
    std::uint64_t next_connection = 1;
    std::unordered_map<std::uint64_t, std::weak_ptr<Connection>> open;
    std::unordered_map<std::string, std::size_t> per_address;

    void accept();
    void refuse(tcp::socket& socket, const std::string& why);
};

namespace {

// A connection's place in the limits: counted from accept to the last handler's end.
class Slot {
  public:
    Slot(std::shared_ptr<WebServer::Impl> server, std::string peer)
        : server_(std::move(server)), peer_(std::move(peer)), id_(server_->next_connection++) {
        ++server_->per_address[peer_];
    }
    ~Slot() {
        server_->open.erase(id_);
        if (--server_->per_address[peer_] == 0) server_->per_address.erase(peer_);
    }
    Slot(const Slot&) = delete;
    Slot& operator=(const Slot&) = delete;
    WebServer::Impl& server() const noexcept { return *server_; }
    const std::string& peer() const noexcept { return peer_; }
    std::uint64_t id() const noexcept { return id_; }

  private:
    std::shared_ptr<WebServer::Impl> server_;
    std::string peer_;
    std::uint64_t id_;
};

using Request = http::request<http::empty_body>;
using Response = http::response<http::string_body>;

Response make_response(const Request& req, http::status status, std::string_view content_type,
                       std::string body) {
    Response res{status, req.version()};
    res.set(http::field::server, kServer);
    res.set(http::field::content_type, content_type);
    res.set(http::field::cache_control, "no-cache");
    res.set("X-Content-Type-Options", "nosniff");
    res.set("X-Frame-Options", "DENY");
    res.set("Referrer-Policy", "no-referrer");
    res.set("Content-Security-Policy", kContentSecurityPolicy);
    res.keep_alive(req.keep_alive());
    res.body() = std::move(body);
    res.prepare_payload();
    if (req.method() == http::verb::head) res.body().clear();  // Content-Length stays
    return res;
}

Response error_response(const Request& req, http::status status, std::string message) {
    return make_response(req, status, "text/plain; charset=utf-8", std::move(message) + "\n");
}

// The host part of "host[:port]" or "[v6]:port" (brackets kept off), lower-case.
std::string host_name(std::string_view authority) {
    std::string h;
    if (!authority.empty() && authority.front() == '[') {
        h = std::string(authority.substr(1, authority.find(']') - 1));
    } else {
        h = std::string(authority.substr(0, authority.rfind(':')));
        if (authority.find(':') != authority.rfind(':')) h = std::string(authority);  // bare v6
    }
    for (char& c : h) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return h;
}

// The Host a request may name: an IP address (the listener reached by its address),
// localhost, or the host of one of web.allowed_origins. Any other name reached the daemon by
// a resolver's accident or by DNS rebinding: another site's page, in the operator's browser,
// renamed to this address, which the origin check alone would take for the page's own.
bool host_allowed(const Request& req, const config::WebConfig& web) {
    const auto host = req.find(http::field::host);
    if (host == req.end()) return true;  // no browser sends a request without one
    const std::string name = host_name(std::string_view(host->value().data(), host->value().size()));
    if (name == "localhost") return true;
    boost::system::error_code ec;
    (void)asio::ip::make_address(name, ec);
    if (!ec) return true;
    for (const auto& origin : web.allowed_origins) {
        const std::string_view o(origin);
        if (host_name(o.substr(o.find("://") + 3)) == name) return true;
    }
    return false;
}

// The origins a browser may open the WebSocket from: the page's own (the Host it asked),
// and the configured ones. A request without Origin is not from a browser page.
bool origin_allowed(const Request& req, const config::WebConfig& web) {
    const auto origin = req.find(http::field::origin);
    if (origin == req.end()) return true;
    const std::string_view o(origin->value().data(), origin->value().size());
    const auto host = req.find(http::field::host);
    if (host != req.end()) {
        const std::string_view h(host->value().data(), host->value().size());
        if (o == "http://" + std::string(h) || o == "https://" + std::string(h)) return true;
    }
    for (const auto& allowed : web.allowed_origins)
        if (o == allowed) return true;
    return false;
}

// The API over one WebSocket: a MessageChannel for ApiServer's session.
class WebSocketConnection final : public Connection,
                                  public MessageChannel,
                                  public std::enable_shared_from_this<WebSocketConnection> {
  public:
    WebSocketConnection(std::unique_ptr<Slot> slot, beast::tcp_stream stream)
        : slot_(std::move(slot)), ws_(std::move(stream)) {}

    void start(Request req) {
        // Beast's server timeouts (a 30 s handshake, 300 s idle), with pings at half the idle
        // time: a page that has nothing to ask answers them (browsers do by themselves), one
        // that vanished without a close is found and its session ended.
        auto timeouts = websocket::stream_base::timeout::suggested(beast::role_type::server);
        timeouts.keep_alive_pings = true;
        ws_.set_option(timeouts);
        ws_.set_option(websocket::stream_base::decorator(
            [](websocket::response_type& res) { res.set(http::field::server, kServer); }));
        // The API's limit is checked here as the message arrives (it is read in pieces, so
        // no more than a piece beyond the limit is ever held), so that the client gets a
        // JSON-RPC error for it; Beast's own limit, which would only close the connection,
        // is lifted.
        ws_.read_message_max(std::numeric_limits<std::uint64_t>::max());
        ws_.text(true);
        auto self = shared_from_this();
        auto request = std::make_shared<Request>(std::move(req));
        ws_.async_accept(*request, [self, request](beast::error_code ec) {
            if (ec) {
                spdlog::info("web: WebSocket handshake from {} failed: {}", self->slot_->peer(),
                             ec.message());
                return;
            }
            auto& srv = self->slot_->server();
            if (srv.stopped) return;
            self->session_ = srv.api.attach(self, self->slot_->peer());
            spdlog::info("web: WebSocket session {} from {}", self->session_, self->slot_->peer());
            self->read();
        });
    }

    void write(std::string_view message, std::function<void(bool)> done) override {
        if (closed_) {
            asio::post(ws_.get_executor(), [done = std::move(done)] { done(false); });
            return;
        }
        auto self = shared_from_this();
        ws_.async_write(asio::buffer(message.data(), message.size()),
                        [self, done = std::move(done)](beast::error_code ec, std::size_t) {
                            done(!ec);
                        });
    }

    void close() noexcept override {
        if (closed_) return;
        closed_ = true;
        auto self = shared_from_this();
        const auto code = oversized_ ? websocket::close_code::too_big : websocket::close_code::normal;
        ws_.async_close(code, [self](beast::error_code) {
            beast::error_code ignored;
            beast::get_lowest_layer(self->ws_).socket().close(ignored);
        });
    }

  private:
    void read() {
        auto self = shared_from_this();
        ws_.async_read_some(buffer_, 16384, [self](beast::error_code ec, std::size_t) {
            self->on_read(ec);
        });
    }

    void on_read(beast::error_code ec) {
        auto& srv = slot_->server();
        if (ec || srv.stopped) {
            if (ec && ec != websocket::error::closed && ec != asio::error::operation_aborted &&
                ec != asio::error::eof)
                spdlog::info("web: WebSocket session {} from {} ended: {}", session_,
                             slot_->peer(), ec.message());
            srv.api.detach(session_);
            closed_ = true;
            return;
        }
        if (buffer_.size() > srv.cfg.api.max_message_bytes) {
            oversized_ = true;
            srv.api.oversized(session_);  // answers -32006, then closes the channel
            return;
        }
        if (!ws_.is_message_done()) {
            read();
            return;
        }
        // A text or a binary message alike: one JSON-RPC object (the API parses it).
        std::string message = beast::buffers_to_string(buffer_.data());
        buffer_.consume(buffer_.size());
        auto self = shared_from_this();  // a handler may close the session
        srv.api.deliver(session_, std::move(message));
        if (!closed_) read();
    }

    std::unique_ptr<Slot> slot_;
    websocket::stream<beast::tcp_stream> ws_;
    beast::flat_buffer buffer_;
    SessionId session_ = 0;
    bool closed_ = false;
    bool oversized_ = false;
};

// One HTTP connection: requests in turn (keep-alive), until it upgrades to a WebSocket.
class HttpConnection final : public Connection,
                             public std::enable_shared_from_this<HttpConnection> {
  public:
    HttpConnection(std::unique_ptr<Slot> slot, tcp::socket socket)
        : slot_(std::move(slot)), stream_(std::move(socket)) {}

    void start() { read(); }

    void close() noexcept override {
        beast::error_code ignored;
        stream_.socket().shutdown(tcp::socket::shutdown_both, ignored);
        stream_.socket().close(ignored);
    }

  private:
    void read() {
        const auto& web = slot_->server().cfg.web;
        parser_.emplace();
        parser_->header_limit(static_cast<std::uint32_t>(web.max_header_bytes));
        stream_.expires_after(std::chrono::milliseconds(
            static_cast<std::int64_t>(1000.0 * web.request_timeout_s)));
        auto self = shared_from_this();
        http::async_read(stream_, buffer_, *parser_,
                         [self](beast::error_code ec, std::size_t) { self->on_read(ec); });
    }

    void on_read(beast::error_code ec) {
        auto& srv = slot_->server();
        if (srv.stopped) return;
        if (ec == http::error::end_of_stream || ec == asio::error::operation_aborted) {
            close();
            return;
        }
        if (ec == beast::error::timeout) {
            if (parser_->got_some()) {
                spdlog::info("web: a request from {} was not complete within {} s; closed",
                             slot_->peer(), srv.cfg.web.request_timeout_s);
            }
            close();
            return;
        }
        if (ec) {
            // The request cannot be read on: answer what was wrong with it, then close.
            Request req;
            req.version(11);
            req.keep_alive(false);
            http::status status = http::status::bad_request;
            std::string why = "bad request: " + ec.message();
            if (ec == http::error::header_limit || ec == http::error::buffer_overflow) {
                status = http::status::request_header_fields_too_large;
                why = fmt::format("request line and headers longer than {} bytes",
                                  srv.cfg.web.max_header_bytes);
            } else if (ec == http::error::unexpected_body || ec == http::error::body_limit) {
                status = http::status::payload_too_large;
                why = "this server takes no request body";
            }
            spdlog::info("web: request from {} refused: {}", slot_->peer(), why);
            send(error_response(req, status, why), true);
            return;
        }
        handle(parser_->release());
    }

    void handle(Request req) {
        auto& srv = slot_->server();
        const std::string_view target(req.target().data(), req.target().size());
        const std::string_view path = target.substr(0, target.find('?'));
        if (!host_allowed(req, srv.cfg.web)) {
            const auto host = req[http::field::host];
            const std::string why = fmt::format(
                "host {} is not served here: use the address, localhost, or add the name's "
                "origin to web.allowed_origins",
                printable(std::string_view(host.data(), host.size())));
            spdlog::warn("web: request from {} refused: {}", slot_->peer(), why);
            send(error_response(req, http::status::forbidden, why), true);
            return;
        }
        if (path == "/api") {
            if (!websocket::is_upgrade(req)) {
                auto res = error_response(req, http::status::upgrade_required,
                                          "/api is the JSON-RPC API over WebSocket");
                res.set(http::field::upgrade, "websocket");
                send(std::move(res), !req.keep_alive());
                return;
            }
            if (!origin_allowed(req, srv.cfg.web)) {
                const auto origin = req[http::field::origin];
                const std::string why = fmt::format(
                    "origin {} may not open the API (allowed: this page's own and web.allowed_origins)",
                    printable(std::string_view(origin.data(), origin.size())));
                spdlog::warn("web: WebSocket from {} refused: {}", slot_->peer(), why);
                send(error_response(req, http::status::forbidden, why), true);
                return;
            }
            // The WebSocket takes over the stream (and the timeouts: its own).
            stream_.expires_never();
            const std::uint64_t id = slot_->id();
            auto ws = std::make_shared<WebSocketConnection>(std::move(slot_), std::move(stream_));
            srv.open[id] = ws;
            ws->start(std::move(req));
            return;
        }
        if (req.method() != http::verb::get && req.method() != http::verb::head) {
            auto res = error_response(
                req, http::status::method_not_allowed,
                fmt::format("method {} not allowed: GET or HEAD",
                            printable(std::string_view(req.method_string().data(),
                                                       req.method_string().size()))));
            res.set(http::field::allow, "GET, HEAD");
            send(std::move(res), !req.keep_alive());
            return;
        }
        for (const WebAsset& a : web_assets()) {
            if (a.path == path) {
                send(make_response(req, http::status::ok, a.content_type, std::string(a.body)),
                     !req.keep_alive());
                return;
            }
        }
        send(error_response(req, http::status::not_found,
                            "not found: " + printable(path) + " (this server has only its page)"),
             !req.keep_alive());
    }

    void send(Response res, bool then_close) {
        auto self = shared_from_this();
        auto r = std::make_shared<Response>(std::move(res));
        http::async_write(stream_, *r, [self, r, then_close](beast::error_code ec, std::size_t) {
            if (ec || then_close || self->slot_->server().stopped) {
                self->close();
                return;
            }
            self->read();
        });
    }

    std::unique_ptr<Slot> slot_;
    beast::tcp_stream stream_;
    beast::flat_buffer buffer_{64 * 1024};
    std::optional<http::request_parser<http::empty_body>> parser_;
};

}  // namespace

void WebServer::Impl::refuse(tcp::socket& socket, const std::string& why) {
    // 503 with the reason, written without waiting (a client that does not read gets less).
    const std::string text = fmt::format(
        "HTTP/1.1 503 Service Unavailable\r\nServer: {}\r\nContent-Type: text/plain; "
        "charset=utf-8\r\nContent-Length: {}\r\nConnection: close\r\nRetry-After: 5\r\n\r\n{}\n",
        kServer, why.size() + 1, why);
    boost::system::error_code ignored;
    socket.non_blocking(true, ignored);
    socket.write_some(asio::buffer(text), ignored);
    socket.shutdown(tcp::socket::shutdown_both, ignored);
    socket.close(ignored);
}

void WebServer::Impl::accept() {
    acceptor->async_accept([self = shared_from_this()](boost::system::error_code ec,
                                                       tcp::socket socket) {
        if (self->stopped) return;
        if (!ec) {
            boost::system::error_code addr_ec;
            const auto remote = socket.remote_endpoint(addr_ec);
            const std::string peer = addr_ec ? std::string("?") : remote.address().to_string();
            const auto from_peer = self->per_address.find(peer);
            const std::size_t n_peer = from_peer == self->per_address.end() ? 0 : from_peer->second;
            std::string refusal;
            if (self->open.size() >= self->cfg.web.max_connections)
                refusal = fmt::format("too many connections ({})", self->cfg.web.max_connections);
            else if (n_peer >= self->cfg.web.max_connections_per_address)
                refusal = fmt::format("too many connections from {} ({})", peer,
                                      self->cfg.web.max_connections_per_address);
            if (!refusal.empty()) {
                spdlog::warn("web: refusing a connection from {}: {}", peer, refusal);
                self->refuse(socket, refusal);
            } else {
                auto slot = std::make_unique<Slot>(self, peer);
                const std::uint64_t id = slot->id();
                auto c = std::make_shared<HttpConnection>(std::move(slot), std::move(socket));
                self->open[id] = c;
                c->start();
            }
        } else if (ec != asio::error::operation_aborted) {
            spdlog::warn("web: accept failed: {}", ec.message());
        }
        self->accept();
    });
}

WebServer::WebServer(asio::io_context& io, const config::Config& config, ApiServer& api)
    : impl_(std::make_shared<Impl>(io, config, api)) {}

WebServer::~WebServer() {
    stop();
}

void WebServer::start() {
    const auto& web = impl_->cfg.web;
    try {
        const auto address = asio::ip::make_address(web.address);
        impl_->acceptor = std::make_unique<tcp::acceptor>(
            impl_->io, tcp::endpoint(address, static_cast<unsigned short>(web.port)));
    } catch (const boost::system::system_error& e) {
        throw std::runtime_error(fmt::format("web: cannot listen on {}:{}: {}", web.address,
                                             web.port, e.code().message()));
    }
    impl_->accept();
    const bool v6 = impl_->acceptor->local_endpoint().address().is_v6();
    spdlog::info("web: listening on http://{}{}{}:{} ({})", v6 ? "[" : "", web.address,
                 v6 ? "]" : "", port(),
                 impl_->api.operator_token().empty()
                     ? "read-only: no operator token configured"
                     : "operator token required to control");
}

void WebServer::stop() noexcept {
    if (impl_->stopped) return;
    impl_->stopped = true;
    boost::system::error_code ec;
    if (impl_->acceptor) impl_->acceptor->close(ec);
    std::vector<std::shared_ptr<Connection>> live;
    for (auto& [id, weak] : impl_->open)
        if (auto c = weak.lock()) live.push_back(std::move(c));
    for (auto& c : live) c->close();
}

std::uint16_t WebServer::port() const noexcept {
    if (!impl_->acceptor) return 0;
    boost::system::error_code ec;
    const auto ep = impl_->acceptor->local_endpoint(ec);
    return ec ? 0 : ep.port();
}

std::size_t WebServer::connections() const noexcept {
    return impl_->open.size();
}

}  // namespace lidar::daemon
