#pragma once
// The web front end ([web], docs/WEB.md): an HTTP listener on the daemon's event loop that
// serves the operator's page from assets compiled into the daemon (nothing is read from the
// file system, so no path can reach a file outside the set), and the JSON-RPC API over a
// WebSocket at /api: each text message one JSON-RPC object, answered by the API server's
// sessions (ApiServer::attach) with the roles of TCP: read-only until session.authenticate
// presents the operator token.
//
// Bounded like the socket API: connections in all and per client address, the request line
// and headers (431), a request that does not complete within request_timeout_s (closed), no
// request body (413), GET and HEAD only (405), WebSocket messages of at most
// api.max_message_bytes (-32006, then closed), a browser's WebSocket only from the page's own
// origin or web.allowed_origins (403), and only requests naming an address, localhost or an
// allowed origin's host as Host (403: DNS rebinding).
//
// Threading: everything on the daemon's event loop. start() throws std::runtime_error naming
// the endpoint when it cannot listen. Beast stays inside web_server.cpp.
#include <boost/asio/io_context.hpp>
#include <cstdint>
#include <lidar/config/config.hpp>
#include <memory>
#include <span>
#include <string_view>

#include "api_server.hpp"

namespace lidar::daemon {

// One file of the page, compiled in (web_assets.cpp, generated from web/ by CMake).
struct WebAsset {
    std::string_view path;          // as requested: "/", "/app.js"
    std::string_view content_type;  // "text/html; charset=utf-8"
    std::string_view body;
};
// The page's files; an asset of every request path the server answers with 200.
std::span<const WebAsset> web_assets() noexcept;

class WebServer {
  public:
    // `api` serves the WebSocket sessions; it must outlive the server.
    WebServer(boost::asio::io_context& io, const config::Config& config, ApiServer& api);
    ~WebServer();
    WebServer(const WebServer&) = delete;
    WebServer& operator=(const WebServer&) = delete;

    // Listens on web.address:web.port. Throws std::runtime_error (one line) when it cannot.
    void start();
    // Closes the listener and every connection. Safe to call twice.
    void stop() noexcept;
    // The port it listens on (0 before start()).
    [[nodiscard]] std::uint16_t port() const noexcept;
    [[nodiscard]] std::size_t connections() const noexcept;

    struct Impl;

  private:
    std::shared_ptr<Impl> impl_;
};

}  // namespace lidar::daemon
