#pragma once
// The socket API server: JSON-RPC 2.0, one object per line (proto/API.md), over a Unix
// socket (full control; access by file mode and group) and optionally TCP (read-only
// unless the session presents the operator token, compared in constant time).
//
// Bounded: maximum line size (an oversized line gets -32006 and closes only that
// connection), maximum clients, per-client queue of outgoing messages (a subscriber that
// falls that far behind is dropped with a logged reason, never allowed to stall the loop).
//
// Dispatch: every request is answered from a proto::MethodRegistry (methods.hpp binds the
// daemon's methods): unknown methods, the role of read-only TCP sessions and the parameters
// are checked there before a handler runs; a reply given later holds back the session's next
// lines, so that replies go out in the order of the requests.
//
// Threading: everything runs on the daemon's event loop. start() throws
// std::runtime_error naming the endpoint when it cannot listen.
#include <boost/asio/io_context.hpp>
#include <boost/json/object.hpp>
#include <cstddef>
#include <functional>
#include <lidar/config/config.hpp>
#include <lidar/proto/registry.hpp>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "instrument.hpp"

namespace lidar::daemon {

// Reads and checks the operator token file: a regular file that others cannot read
// (mode & 0006 == 0), whose first line holds at least 16 characters. Throws
// std::runtime_error naming the file and what is wrong. Used by start() and --check-config.
std::string read_operator_token(const std::string& path);
// The same checks for any secret's file (`what` names it in errors: "mqtt: password file"):
// its first line, at least `min_chars` characters.
std::string read_secret_file(const std::string& what, const std::string& path,
                             std::size_t min_chars);
// Whether `given` equals `secret`, in a time that does not depend on where they differ.
[[nodiscard]] bool same_secret(std::string_view given, std::string_view secret) noexcept;

// A connection of a transport that carries whole messages, one JSON-RPC object each: the web
// server's WebSocket (web_server.hpp). The transport implements it; ApiServer::attach makes
// it a session with the role of a TCP session.
class MessageChannel {
  public:
    virtual ~MessageChannel() = default;
    // Writes one message. At most one write is outstanding; `done(ok)` runs on the loop once
    // it is written (true) or the connection failed (false). `message` stays valid until then.
    virtual void write(std::string_view message, std::function<void(bool ok)> done) = 0;
    // Closes the connection (after the writes done so far); the transport then calls
    // ApiServer::detach. Safe to call more than once.
    virtual void close() noexcept = 0;
};

class ApiServer {
  public:
    // Serves the methods of `methods`, which must outlive the server; they may be added to
    // until start().
    ApiServer(boost::asio::io_context& io, const config::Config& config,
              const proto::MethodRegistry& methods);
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

    // Sessions of a message transport (MessageChannel), for the web server. attach: a new
    // session over `channel` from client address `peer`, read-only until it authenticates
    // with the operator token. deliver: one complete message received. oversized: a message
    // longer than api.max_message_bytes began: it is answered -32006 and the session closed.
    // detach: the transport's connection is gone. Unknown sessions are ignored.
    // `operator_role`: the session has it from the start (the MQTT bridge's session for
    // commands that carried its own token, mqtt_bridge.hpp).
    SessionId attach(std::shared_ptr<MessageChannel> channel, std::string peer,
                     bool operator_role = false);
    void deliver(SessionId session, std::string message);
    void oversized(SessionId session);
    void detach(SessionId session) noexcept;
    // The operator token (empty when none is configured), read by start().
    [[nodiscard]] const std::string& operator_token() const noexcept;

    // The session methods (API.md), for the handlers that methods.cpp binds.
    // session.authenticate: gives TCP session `session` the operator role when `token` is the
    // operator token. -32002 on a Unix session; a wrong token, or any token from an address
    // locked out after a burst of wrong ones, is answered -32002 after a second.
    void authenticate(SessionId session, const std::string& token, proto::Reply reply);
    // events.subscribe: the notifications `session` receives from now on, replacing its
    // former choice: all for nullopt, none for []. -32602 naming an unknown notification.
    proto::Result<boost::json::object> subscribe(
        SessionId session, const std::optional<std::vector<std::string>>& events);

    struct Impl;

  private:
    std::unique_ptr<Impl> impl_;
};

}  // namespace lidar::daemon
