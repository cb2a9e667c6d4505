#pragma once
// The socket API server: JSON-RPC 2.0, one object per line (proto/API.md), over a Unix
// socket (full control; access by file mode and group) and optionally TCP (read-only
// unless the session presents the operator token, compared in constant time).
//
// Bounded: maximum line size (an oversized line gets -32006 and closes only that
// connection), maximum clients, per-client queue of outgoing messages (a subscriber that
// falls that far behind is dropped with a logged reason, never allowed to stall the loop).
//
// Threading: everything runs on the daemon's event loop. start() throws
// std::runtime_error naming the endpoint when it cannot listen.
#include <boost/asio/io_context.hpp>
#include <boost/json/object.hpp>
#include <cstddef>
#include <lidar/config/config.hpp>
#include <memory>
#include <string>
#include <string_view>

#include "instrument.hpp"

namespace lidar::daemon {

// Reads and checks the operator token file: a regular file that others cannot read
// (mode & 0006 == 0), whose first line holds at least 16 characters. Throws
// std::runtime_error naming the file and what is wrong. Used by start() and --check-config.
std::string read_operator_token(const std::string& path);

class ApiServer {
  public:
    ApiServer(boost::asio::io_context& io, const config::Config& config);
    ~ApiServer();
    ApiServer(const ApiServer&) = delete;
    ApiServer& operator=(const ApiServer&) = delete;

    // Throws std::runtime_error (one line) when the socket or the TCP port cannot be served.
    void start();
    void stop() noexcept;
    // Throws std::runtime_error when a process accepts connections on the Unix socket at
    // path (a live instance); a stale socket file or none at all is fine.
    static void check_socket_free(const std::string& path);
    // Delivers a notification to `origin` and to every session subscribed to `method`.
    void broadcast(std::string_view method, const boost::json::object& params, SessionId origin);
    [[nodiscard]] std::size_t sessions() const noexcept;
    // The instrument the methods act on; set before start().
    void attach(Instrument& instrument) noexcept;

    struct Impl;

  private:
    std::unique_ptr<Impl> impl_;
    Instrument* instrument_ = nullptr;
};

}  // namespace lidar::daemon
