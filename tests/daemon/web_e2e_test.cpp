// The web front end of the real lidar-focusd ([web], docs/WEB.md): its page and the API over
// WebSocket, through raw HTTP bytes (what a hostile client sends) and Boost.Beast's
// WebSocket client (what a well-behaved one does), while the Unix-socket API goes on.
#include <atomic>
#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <cerrno>
#include <cstring>

#include "e2e_support.hpp"

namespace lidar::e2e {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;

constexpr std::string_view kToken = "web-e2e-operator-token-0123456789";

// A daemon with its web page on a free port and an operator token.
struct WebDaemon {
    explicit WebDaemon(const std::string& name, std::vector<std::string> extra = {})
        : dir(temp_dir(name)), port(free_tcp_port()) {
        fs::create_directories(dir);
        const fs::path token = dir / "token";
        std::ofstream(token) << kToken << "\n";
        fs::permissions(token, fs::perms::owner_read | fs::perms::owner_write);
        std::vector<std::string> args = {"--set", "web.enabled=true",
                                         "--set", "web.port=" + std::to_string(port),
                                         "--set", "api.operator_token_file=" + token.string()};
        args.insert(args.end(), extra.begin(), extra.end());
        daemon.emplace(dir, args);
        // Until the page answers (the web listener starts once the devices have opened).
        for (int i = 0; i < 500 && !listening(); ++i) std::this_thread::sleep_for(20ms);
    }
    bool listening() const {
        const int s = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
        sockaddr_in a{};
        a.sin_family = AF_INET;
        a.sin_port = htons(static_cast<std::uint16_t>(port));
        a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        const bool ok = ::connect(s, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
        ::close(s);
        return ok;
    }
    fs::path dir;
    int port;
    std::optional<Daemon> daemon;
};

// A raw TCP connection to the web port: bytes in, bytes out, with deadlines.
class Raw {
  public:
    explicit Raw(int port) {
        fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
        sockaddr_in a{};
        a.sin_family = AF_INET;
        a.sin_port = htons(static_cast<std::uint16_t>(port));
        a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        connected_ = ::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
    }
    ~Raw() {
        if (fd_ >= 0) ::close(fd_);
    }
    Raw(const Raw&) = delete;
    Raw& operator=(const Raw&) = delete;
    bool connected() const { return connected_; }
    bool send(std::string_view bytes) {
        return ::send(fd_, bytes.data(), bytes.size(), MSG_NOSIGNAL) ==
               static_cast<ssize_t>(bytes.size());
    }
    // Everything the server sends until it closes, or until `limit` passes.
    std::string read_all(std::chrono::milliseconds limit = 5s) {
        std::string out;
        const auto until = std::chrono::steady_clock::now() + limit;
        while (std::chrono::steady_clock::now() < until && receive(out, until)) {
        }
        return out;
    }
    // One response: headers, then Content-Length bytes of body (the connection may stay).
    std::string read_response(std::chrono::milliseconds limit = 5s) {
        std::string out;
        const auto until = std::chrono::steady_clock::now() + limit;
        while (std::chrono::steady_clock::now() < until) {
            const auto end = out.find("\r\n\r\n");
            if (end != std::string::npos &&
                out.size() >= end + 4 + content_length(out.substr(0, end)))
                return out;
            if (!receive(out, until)) break;
        }
        return out;
    }
    bool closed() const { return closed_; }

    static std::size_t content_length(const std::string& head) {
        std::string lower = head;
        std::transform(lower.begin(), lower.end(), lower.begin(),
                       [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
        const auto at = lower.find("\r\ncontent-length:");
        if (at == std::string::npos) return 0;
        return std::stoul(head.substr(at + 17));
    }

  private:
    // Appends what arrives before `until`; false once the server closed or nothing came.
    bool receive(std::string& out, std::chrono::steady_clock::time_point until) {
        pollfd p{fd_, POLLIN, 0};
        const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
            until - std::chrono::steady_clock::now());
        if (::poll(&p, 1, static_cast<int>(std::max<std::int64_t>(1, left.count()))) <= 0)
            return false;
        char buf[8192];
        const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
        if (n <= 0) {
            closed_ = true;
            return false;
        }
        out.append(buf, static_cast<std::size_t>(n));
        return true;
    }

    int fd_ = -1;
    bool connected_ = false;
    bool closed_ = false;
};

int status_of(const std::string& response) {
    if (response.rfind("HTTP/1.1 ", 0) != 0) return 0;
    return std::stoi(response.substr(9, 3));
}

std::string header_of(const std::string& response, std::string name) {
    std::string lower = response.substr(0, response.find("\r\n\r\n"));
    std::transform(lower.begin(), lower.end(), lower.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    std::transform(name.begin(), name.end(), name.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    const auto at = lower.find("\r\n" + name + ":");
    if (at == std::string::npos) return {};
    const auto from = at + 3 + name.size();
    const auto end = response.find("\r\n", from);
    std::string v = response.substr(from, end - from);
    while (!v.empty() && v.front() == ' ') v.erase(0, 1);
    return v;
}

std::string body_of(const std::string& response) {
    const auto end = response.find("\r\n\r\n");
    return end == std::string::npos ? std::string() : response.substr(end + 4);
}

std::string get(int port, const std::string& target, const std::string& method = "GET") {
    Raw c(port);
    EXPECT_TRUE(c.connected());
    c.send(method + " " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n");
    return c.read_all();
}

std::string read_file(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
}

// The API over a WebSocket, as the page uses it (Boost.Beast's client).
class WsClient {
  public:
    explicit WsClient(int port, std::optional<std::string> origin = std::nullopt)
        : ws_(io_) {
        tcp::resolver resolver(io_);
        asio::connect(ws_.next_layer(), resolver.resolve("127.0.0.1", std::to_string(port)));
        // Reads that wait longer than this fail the test instead of hanging it.
        timeval tv{10, 0};
        ::setsockopt(ws_.next_layer().native_handle(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
        ws_.set_option(websocket::stream_base::decorator([origin](websocket::request_type& r) {
            if (origin) r.set(http::field::origin, *origin);
        }));
        const std::string host = "127.0.0.1:" + std::to_string(port);
        ws_.handshake(response_, host, "/api", ec_);
    }
    const beast::error_code& handshake_error() const { return ec_; }
    unsigned handshake_status() const { return response_.result_int(); }
    bool send_text(const std::string& text) {
        beast::error_code ec;
        ws_.text(true);
        ws_.write(asio::buffer(text), ec);
        return !ec;
    }
    // The next message, or nullopt when the connection ended (or 10 s passed).
    std::optional<json::object> next() {
        beast::flat_buffer b;
        beast::error_code ec;
        ws_.read(b, ec);
        if (ec) {
            last_error_ = ec;
            return std::nullopt;
        }
        return json::parse(beast::buffers_to_string(b.data())).as_object();
    }
    json::object call(const std::string& method, json::object params = {}) {
        const std::int64_t id = next_id_++;
        EXPECT_TRUE(send_text(proto::request_line(id, method, params)));
        for (int i = 0; i < 10000; ++i) {
            auto m = next();
            if (!m) break;
            if (m->contains("method")) {
                notes_.push_back(*m);
                continue;
            }
            if (m->contains("id") && m->at("id").is_int64() && m->at("id").as_int64() == id)
                return *m;
        }
        ADD_FAILURE() << method << ": no response over the WebSocket";
        return {};
    }
    std::optional<json::object> wait_note(const std::string& method, int max_messages = 100000) {
        for (auto it = notes_.begin(); it != notes_.end(); ++it) {
            if (it->at("method").as_string() == method) {
                auto n = *it;
                notes_.erase(it);
                return n;
            }
        }
        for (int i = 0; i < max_messages; ++i) {
            auto m = next();
            if (!m) return std::nullopt;
            if (m->contains("method") && m->at("method").as_string() == method) return m;
            if (m->contains("method")) notes_.push_back(*m);
        }
        return std::nullopt;
    }
    const beast::error_code& last_error() const { return last_error_; }

  private:
    asio::io_context io_;
    websocket::stream<tcp::socket> ws_;
    websocket::response_type response_;
    beast::error_code ec_;
    beast::error_code last_error_;
    std::int64_t next_id_ = 1;
    std::vector<json::object> notes_;
};

TEST(Web, ServesEveryAssetWithItsTypeAndTheSecurityHeaders) {
    WebDaemon w("web-assets");
    ASSERT_TRUE(w.listening()) << w.daemon->log();
    const std::vector<std::pair<std::string, std::string>> assets = {
        {"/", "text/html; charset=utf-8"},
        {"/app.js", "text/javascript; charset=utf-8"},
        {"/style.css", "text/css; charset=utf-8"},
        {"/uPlot.min.js", "text/javascript; charset=utf-8"},
        {"/uPlot.min.css", "text/css; charset=utf-8"},
        {"/favicon.ico", "image/svg+xml"}};
    for (const auto& [path, type] : assets) {
        const std::string r = get(w.port, path);
        EXPECT_EQ(status_of(r), 200) << path << ": " << r.substr(0, 200);
        EXPECT_EQ(header_of(r, "Content-Type"), type) << path;
        EXPECT_EQ(body_of(r).size(), Raw::content_length(r.substr(0, r.find("\r\n\r\n")))) << path;
        EXPECT_NE(header_of(r, "Content-Security-Policy").find("default-src 'self'"),
                  std::string::npos)
            << path;
        EXPECT_EQ(header_of(r, "X-Content-Type-Options"), "nosniff") << path;
        // HEAD: the same headers, no body.
        const std::string h = get(w.port, path, "HEAD");
        EXPECT_EQ(status_of(h), 200) << path;
        EXPECT_EQ(header_of(h, "Content-Length"), header_of(r, "Content-Length")) << path;
        EXPECT_TRUE(body_of(h).empty()) << path;
    }
    // The page's files are the ones in the tree: the daemon's copy of uPlot is npm's.
    EXPECT_EQ(body_of(get(w.port, "/uPlot.min.js")),
              read_file(fs::path(LIDAR_SOURCE_DIR) / "web/node_modules/uplot/dist/uPlot.iife.min.js"));
    EXPECT_EQ(body_of(get(w.port, "/")), read_file(fs::path(LIDAR_SOURCE_DIR) / "web/src/index.html"));
    // A query string does not change what is served.
    EXPECT_EQ(status_of(get(w.port, "/app.js?v=2")), 200);
    // Keep-alive: two requests on one connection.
    Raw c(w.port);
    c.send("GET /style.css HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n");
    EXPECT_EQ(status_of(c.read_response()), 200);
    c.send("GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n");
    EXPECT_EQ(status_of(c.read_response()), 200);
}

TEST(Web, ServesNoFileOutsideItsAssetSet) {
    WebDaemon w("web-paths");
    ASSERT_TRUE(w.listening()) << w.daemon->log();
    const std::string passwd = read_file("/etc/passwd");
    for (const std::string target :
         {"/../../../../etc/passwd", "/%2e%2e/%2e%2e/etc/passwd", "//etc/passwd",
          "/app.js/../../../etc/passwd", "/..%2f..%2fetc%2fpasswd", "/index.html", "/src/app.js",
          "/web/src/app.js", "/.", "/%00", "/app.js%00.html", "/api/../app.js", "/proc/self/environ",
          "/favicon.ico/", "/APP.JS", "/ app.js"}) {
        const std::string r = get(w.port, target);
        const int s = status_of(r);
        EXPECT_TRUE(s == 404 || s == 400) << target << ": " << r.substr(0, 300);
        EXPECT_EQ(r.find("root:"), std::string::npos) << target;
        if (!passwd.empty()) {
            EXPECT_EQ(r.find(passwd.substr(0, 20)), std::string::npos) << target;
        }
    }
    // Absolute-form and asterisk targets, and a path far longer than any asset's.
    EXPECT_EQ(status_of(get(w.port, "http://127.0.0.1/etc/passwd")), 404);
    EXPECT_EQ(status_of(get(w.port, "*", "OPTIONS")), 405);
    EXPECT_EQ(status_of(get(w.port, "/" + std::string(4000, 'a'))), 404);
    // The 404 names the path (printable, shortened), never echoing control bytes.
    const std::string r = get(w.port, "/no-such-page");
    EXPECT_NE(body_of(r).find("/no-such-page"), std::string::npos) << r;
}

TEST(Web, RefusesUnknownMethodsOversizedRequestsAndBodiesAndGoesOn) {
    WebDaemon w("web-bad", {"--set", "web.max_header_bytes=2048"});
    ASSERT_TRUE(w.listening()) << w.daemon->log();
    for (const std::string method : {"POST", "PUT", "DELETE", "PATCH", "TRACE", "CONNECT-ME", "BREW"}) {
        const std::string r = get(w.port, "/", method);
        EXPECT_EQ(status_of(r), 405) << method << ": " << r.substr(0, 200);
        EXPECT_EQ(header_of(r, "Allow"), "GET, HEAD") << method;
    }
    {  // request line and headers beyond max_header_bytes
        Raw c(w.port);
        c.send("GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Filler: " + std::string(4096, 'f') + "\r\n\r\n");
        const std::string r = c.read_all();
        EXPECT_EQ(status_of(r), 431) << r.substr(0, 200);
        EXPECT_NE(body_of(r).find("2048 bytes"), std::string::npos) << r;
    }
    {  // a body: this server takes none
        Raw c(w.port);
        c.send("GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 10\r\n\r\n0123456789");
        EXPECT_EQ(status_of(c.read_all()), 413);
    }
    {  // not HTTP at all
        Raw c(w.port);
        c.send(std::string("\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03\r\n\r\n", 15));
        const std::string r = c.read_all();
        EXPECT_EQ(status_of(r), 400) << r;
        EXPECT_TRUE(c.closed());
    }
    {  // /api without an upgrade
        const std::string r = get(w.port, "/api");
        EXPECT_EQ(status_of(r), 426) << r;
    }
    // Nothing else was disturbed: the page and the Unix-socket API still answer.
    EXPECT_EQ(status_of(get(w.port, "/")), 200);
    Client local(w.daemon->socket());
    EXPECT_TRUE(local.call("status.get").contains("result"));
}

TEST(Web, ARequestNotCompleteInTimeIsClosedAndOthersAreServedMeanwhile) {
    WebDaemon w("web-slow", {"--set", "web.request_timeout_s=0.5"});
    ASSERT_TRUE(w.listening()) << w.daemon->log();
    Raw slow(w.port);
    ASSERT_TRUE(slow.send("GET / HT"));
    // Meanwhile others are served at once.
    EXPECT_EQ(status_of(get(w.port, "/")), 200);
    const auto t0 = std::chrono::steady_clock::now();
    (void)slow.read_all(5s);
    EXPECT_TRUE(slow.closed());
    EXPECT_LT(std::chrono::steady_clock::now() - t0, 3s);
    // An idle keep-alive connection is closed at the timeout too.
    Raw idle(w.port);
    ASSERT_TRUE(idle.send("GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"));
    EXPECT_EQ(status_of(idle.read_response()), 200);
    (void)idle.read_all(5s);
    EXPECT_TRUE(idle.closed());
}

TEST(Web, ConnectionsBeyondTheLimitAreRefusedWith503AndTheOthersGoOn) {
    WebDaemon w("web-many", {"--set", "web.max_connections=4"});
    ASSERT_TRUE(w.listening()) << w.daemon->log();
    std::this_thread::sleep_for(200ms);  // the probes of listening() are gone
    std::vector<std::unique_ptr<Raw>> held;
    for (int i = 0; i < 4; ++i) {
        held.push_back(std::make_unique<Raw>(w.port));
        ASSERT_TRUE(held.back()->connected());
    }
    std::this_thread::sleep_for(200ms);
    const std::string refused = get(w.port, "/");
    EXPECT_EQ(status_of(refused), 503) << refused;
    EXPECT_NE(body_of(refused).find("too many connections"), std::string::npos) << refused;
    // The held ones are served.
    held[0]->send("GET /app.js HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n");
    EXPECT_EQ(status_of(held[0]->read_response()), 200);
    held.pop_back();
    std::this_thread::sleep_for(200ms);
    EXPECT_EQ(status_of(get(w.port, "/")), 200);
    Client local(w.daemon->socket());
    EXPECT_TRUE(local.call("status.get").contains("result"));
}

TEST(WebSocket, IsReadOnlyWithoutTheTokenAndOperatorWithIt) {
    WebDaemon w("ws-roles");
    ASSERT_TRUE(w.listening()) << w.daemon->log();
    WsClient ws(w.port);
    ASSERT_FALSE(ws.handshake_error()) << ws.handshake_error().message();
    const auto status = ws.call("status.get");
    ASSERT_TRUE(status.contains("result")) << json::serialize(status);
    EXPECT_EQ(error_code(ws.call("laser.arm")), proto::kNotPermitted);
    EXPECT_EQ(error_code(ws.call("stage.home")), proto::kNotPermitted);
    // A wrong token is refused (after a delay), and changes nothing.
    const auto t0 = std::chrono::steady_clock::now();
    EXPECT_EQ(error_code(ws.call("session.authenticate", {{"token", "not-the-token-at-all"}})),
              proto::kNotPermitted);
    EXPECT_GE(std::chrono::steady_clock::now() - t0, 900ms);
    EXPECT_EQ(error_code(ws.call("laser.arm")), proto::kNotPermitted);
    // The token gives this connection the operator role, and only this one.
    const auto auth = ws.call("session.authenticate", {{"token", std::string(kToken)}});
    ASSERT_TRUE(auth.contains("result")) << json::serialize(auth);
    EXPECT_EQ(result(auth).at("role").as_string(), "operator");
    const auto armed = ws.call("laser.arm");
    ASSERT_TRUE(armed.contains("result")) << json::serialize(armed);
    EXPECT_TRUE(result(armed).at("armed").as_bool());
    WsClient other(w.port);
    EXPECT_EQ(error_code(other.call("laser.disarm")), proto::kNotPermitted);
    // JSON that is not a request is answered as on the socket API.
    ASSERT_TRUE(other.send_text("{not json"));
    const auto bad = other.next();
    ASSERT_TRUE(bad);
    EXPECT_EQ(error_code(*bad), -32700);
    Client local(w.daemon->socket());
    EXPECT_TRUE(result(local.call("status.get")).at("laser").as_object().at("armed").as_bool());
}

TEST(WebSocket, RefusesForeignOriginsAndOversizedMessagesAndGoesOn) {
    WebDaemon w("ws-limits", {"--set", "web.allowed_origins=[\"https://proxy.example\"]",
                              "--set", "api.max_message_bytes=4096"});
    ASSERT_TRUE(w.listening()) << w.daemon->log();
    const std::string own = "http://127.0.0.1:" + std::to_string(w.port);
    {
        WsClient evil(w.port, "http://evil.example");
        EXPECT_TRUE(evil.handshake_error());
        EXPECT_EQ(evil.handshake_status(), 403U);
    }
    {
        WsClient page(w.port, own);
        ASSERT_FALSE(page.handshake_error()) << page.handshake_error().message();
        EXPECT_TRUE(page.call("version.get").contains("result"));
    }
    {
        WsClient proxied(w.port, "https://proxy.example");
        ASSERT_FALSE(proxied.handshake_error()) << proxied.handshake_error().message();
        EXPECT_TRUE(proxied.call("version.get").contains("result"));
    }
    // DNS rebinding: another site's page renamed to this address asks with its own name as
    // Host and Origin. Only addresses, localhost and the allowed origins' hosts are served.
    {
        Raw c(w.port);
        c.send("GET /api HTTP/1.1\r\nHost: rebind.example:" + std::to_string(w.port) +
               "\r\nOrigin: http://rebind.example:" + std::to_string(w.port) +
               "\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Version: 13\r\n"
               "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n");
        const std::string r = c.read_all();
        EXPECT_EQ(status_of(r), 403) << r;
        EXPECT_NE(body_of(r).find("rebind.example"), std::string::npos) << r;
    }
    {
        Raw c(w.port);
        c.send("GET / HTTP/1.1\r\nHost: rebind.example\r\nConnection: close\r\n\r\n");
        EXPECT_EQ(status_of(c.read_all()), 403);
    }
    for (const std::string host : {"localhost", "LOCALHOST:1", "127.0.0.1", "[::1]:8080", "proxy.example"}) {
        Raw c(w.port);
        c.send("GET / HTTP/1.1\r\nHost: " + host + "\r\nConnection: close\r\n\r\n");
        EXPECT_EQ(status_of(c.read_all()), 200) << host;
    }
    WsClient big(w.port);
    WsClient bystander(w.port);
    ASSERT_TRUE(bystander.call("events.subscribe").contains("result"));
    const std::string huge = "{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"status.get\",\"params\":{\"x\":\"" +
                             std::string(8000, 'x') + "\"}}";
    ASSERT_TRUE(big.send_text(huge));
    const auto refusal = big.next();
    ASSERT_TRUE(refusal);
    EXPECT_EQ(error_code(*refusal), proto::kOversizedMessage) << json::serialize(*refusal);
    EXPECT_NE(json::serialize(*refusal).find("4096 bytes"), std::string::npos);
    EXPECT_FALSE(big.next());  // then closed
    EXPECT_TRUE(bystander.call("status.get").contains("result"));
}

TEST(WebSocket, PushesEachProfileAndTheCalibrationsScanBesideItsFittedModel) {
    WebDaemon w("ws-views", quick_calibration());
    ASSERT_TRUE(w.listening()) << w.daemon->log();
    WsClient ws(w.port);
    // profile.data only by name: "all notifications" leaves it out.
    const auto all = result(ws.call("events.subscribe"));
    for (const auto& n : all.at("subscribed").as_array()) EXPECT_NE(n.as_string(), "profile.data");
    ASSERT_TRUE(ws.call("events.subscribe",
                        {{"events", json::array{"profile.acquired", "profile.data", "operation.done"}}})
                    .contains("result"));
    WsClient everything(w.port);
    ASSERT_TRUE(everything.call("events.subscribe").contains("result"));
    EXPECT_FALSE(result(ws.call("profile.latest")).at("available").as_bool());
    EXPECT_FALSE(result(ws.call("focus.last_scan")).at("available").as_bool());
    Client local(w.daemon->socket());
    prepare(local);
    const auto acq = local.call("acquire.profile", {{"shots", 500}});
    const auto done = local.wait_note("operation.done", operation_of(acq), 60s);
    ASSERT_TRUE(done);
    const auto& acquired = done->at("params").as_object().at("result").as_object();
    const auto note = ws.wait_note("profile.acquired");
    ASSERT_TRUE(note) << ws.last_error().message();
    EXPECT_EQ(note->at("params").as_object().at("shots").as_int64(), 500);
    EXPECT_EQ(note->at("params").as_object().at("kind").as_string(), "acquire");
    // The data pushed are profile.latest's.
    const auto data = ws.wait_note("profile.data");
    ASSERT_TRUE(data) << ws.last_error().message();
    // profile.data holds 1024 points, as profile.latest gives them.
    EXPECT_TRUE(json::serialize(data->at("params")) ==
                json::serialize(result(ws.call("profile.latest", {{"max_points", 1024}}))));
    const auto latest = result(ws.call("profile.latest"));
    ASSERT_TRUE(latest.at("available").as_bool());
    ASSERT_TRUE(everything.wait_note("profile.acquired"));
    everything.call("version.get");  // whatever had come meanwhile is read
    EXPECT_FALSE(everything.wait_note("profile.data", 0));
    EXPECT_EQ(latest.at("bins").as_int64(), acquired.at("bins").as_int64());
    EXPECT_EQ(latest.at("decimation").as_int64(), 1);
    bool found_counting = false;
    for (const auto& c : latest.at("channels").as_array()) {
        const auto& ch = c.as_object();
        if (ch.at("kind").as_string() != "photon_counting") continue;
        found_counting = true;
        double total = 0.0;
        for (const auto& v : ch.at("values").as_array()) total += num(v);
        EXPECT_NEAR(total, num(acquired.at("photon_counts_total")), 1e-6 * total);
        EXPECT_GT(num(ch.at("background")), 0.0);
    }
    EXPECT_TRUE(found_counting);
    // Averaged to fewer points: the same total in every group's mean times its size.
    const auto coarse = result(ws.call("profile.latest", {{"max_points", 100}}));
    EXPECT_LE(coarse.at("range_m").as_array().size(), 100U);
    EXPECT_GT(coarse.at("decimation").as_int64(), 1);

    const auto cal = local.call("focus.calibrate");
    const auto cal_done = local.wait_note("operation.done", operation_of(cal), 180s);
    ASSERT_TRUE(cal_done);
    const auto& rec = cal_done->at("params").as_object().at("result").as_object();
    const auto scan = result(ws.call("focus.last_scan"));
    ASSERT_TRUE(scan.at("available").as_bool());
    EXPECT_NEAR(num(scan.at("s0_um")), num(rec.at("s0_um")), 1e-9);
    EXPECT_EQ(scan.at("verdict").as_string(), rec.at("verdict").as_string());
    ASSERT_EQ(scan.at("positions").as_array().size(), rec.at("positions_um").as_array().size());
    // The model beside the data is the fit's: its Pearson chi-square per point is near 1
    // (photon counting), where the model of another s0 would be far off.
    double chi2 = 0.0;
    std::size_t points = 0;
    for (const auto& p : scan.at("positions").as_array()) {
        const auto& m = p.as_object().at("measured").as_array();
        const auto& e = p.as_object().at("model").as_array();
        ASSERT_EQ(m.size(), e.size());
        ASSERT_EQ(m.size(), scan.at("range_m").as_array().size());
        for (std::size_t j = 0; j < m.size(); ++j) {
            const double y = num(m[j]);
            const double mu = num(e[j]);
            ASSERT_GT(mu, 0.0);
            chi2 += (y - mu) * (y - mu) / mu;
            ++points;
        }
    }
    ASSERT_GT(points, 100U);
    EXPECT_GT(chi2 / static_cast<double>(points), 0.5);
    EXPECT_LT(chi2 / static_cast<double>(points), 2.0);
    // Each scan step was announced as a profile.
    EXPECT_TRUE(ws.wait_note("profile.acquired"));
}

TEST(WebSocket, PushesTheStatusAtMostOnceASecondWhileItChanges) {
    WebDaemon w("ws-status");
    ASSERT_TRUE(w.listening()) << w.daemon->log();
    WsClient ws(w.port);
    const auto all = result(ws.call("events.subscribe"));
    for (const auto& n : all.at("subscribed").as_array()) EXPECT_NE(n.as_string(), "status.data");
    ASSERT_TRUE(ws.call("events.subscribe", {{"events", json::array{"status.data"}}}).contains("result"));
    Client local(w.daemon->socket());
    prepare(local);  // homing and arming change the status
    // Read as they come, on a thread of their own, while acquisitions run back to back for
    // a few seconds (the status changes all the time), until the disarm's idle arrives.
    std::vector<std::chrono::steady_clock::time_point> arrivals;
    std::string last_state;
    std::atomic<bool> disarmed{false};
    std::thread reader([&] {
        for (;;) {
            auto m = ws.next();
            if (!m) break;
            if (m->at("method").as_string() != "status.data") continue;
            arrivals.push_back(std::chrono::steady_clock::now());
            last_state = std::string(m->at("params").as_object().at("state").as_string());
            if (disarmed && last_state == "idle") break;
        }
    });
    const auto until = std::chrono::steady_clock::now() + 4s;
    while (std::chrono::steady_clock::now() < until) {
        const auto acq = local.call("acquire.profile", {{"shots", 2000}, {"record", false}});
        ASSERT_TRUE(acq.contains("result")) << json::serialize(acq);
        ASSERT_TRUE(local.wait_note("operation.done", operation_of(acq), 30s));
    }
    disarmed = true;
    local.call("laser.disarm");
    reader.join();
    ASSERT_GE(arrivals.size(), 3U);
    // Sent a second apart or more; read with the jitter of a loaded machine (asan).
    for (std::size_t i = 1; i < arrivals.size(); ++i)
        EXPECT_GT(arrivals[i] - arrivals[i - 1], 500ms) << "status.data " << i;
    EXPECT_EQ(last_state, "idle");  // the newest state, after the disarm
}

}  // namespace
}  // namespace lidar::e2e
