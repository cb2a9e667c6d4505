#pragma once
// An MQTT client on a Boost.Asio event loop: libmosquitto for the protocol, its socket
// watched by the loop (a dup of it, on an Asio descriptor), so that no call waits on the
// network. The one call that can block, the connect (its name lookup), runs on a thread of
// its own while the loop goes on; nothing touches the libmosquitto handle meanwhile.
//
// Never blocks its user and never holds more than it is told to:
// - while connected and the broker keeps up, publish() hands a message to libmosquitto at
//   once; a broker that does not keep up (max_inflight messages unacknowledged, or bytes
//   waiting for the socket) makes messages wait here;
// - a retained message (state) waits as the newest value of its topic, so those are at most
//   one per topic; while disconnected they are not kept at all (on_connect republishes the
//   whole state: the birth);
// - other messages (events, summaries, replies) wait in a queue of queue_size, the oldest
//   dropped first when it is full, and counted (dropped()).
// Reconnects with backoff (backoff_min doubling to backoff_max, with jitter so that a fleet
// does not come back in step) after any loss, a refused connection or a failed TLS
// handshake; each failure is logged once with its reason, the repetitions of the same reason
// at debug level.
//
// Threading: everything on the loop. Callbacks run from the loop, never inside a
// libmosquitto call.
#include <boost/asio/io_context.hpp>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>

namespace lidar::mqtt {

struct Message {
    std::string topic;
    std::string payload;
    bool retain = false;
};

struct ClientOptions {
    std::string host = "127.0.0.1";
    int port = 1883;
    std::string client_id;
    std::string username;  // empty: none
    std::string password;
    std::string tls_ca_file;  // non-empty: TLS, the broker's certificate verified against it
    std::string tls_cert_file;
    std::string tls_key_file;
    int keepalive_s = 30;
    int qos = 1;
    std::size_t queue_size = 1000;
    std::size_t max_inflight = 32;
    std::optional<Message> will;  // the broker publishes it when the connection is lost
    std::chrono::milliseconds backoff_min{500};
    std::chrono::milliseconds backoff_max{30000};
    std::string log_name = "mqtt";  // how the log lines begin
};

class Client {
  public:
    Client(boost::asio::io_context& io, ClientOptions options);
    ~Client();
    Client(const Client&) = delete;
    Client& operator=(const Client&) = delete;

    // Runs once connected (and again after every reconnection), before any waiting message
    // is sent: the place for the birth and the subscriptions.
    std::function<void()> on_connect;
    // The connection was lost or refused: why, in a line.
    std::function<void(const std::string& why)> on_disconnect;
    // A message on a subscribed topic.
    std::function<void(std::string topic, std::string payload)> on_message;

    // Starts connecting. Throws std::runtime_error naming the option libmosquitto refused
    // (a TLS file it cannot read).
    void start();
    // Publishes `last` (the Homie $state "disconnected"), disconnects cleanly and stops. It
    // waits up to `flush` for the socket to take what is pending: the one wait of the client,
    // at shutdown.
    void stop(std::optional<Message> last = std::nullopt,
              std::chrono::milliseconds flush = std::chrono::milliseconds(500)) noexcept;

    // Sends or queues `m` as the class comment says.
    void publish(Message m);
    // Publishes at once, bypassing the queue: for the birth, from on_connect. False when not
    // connected.
    bool publish_now(const Message& m);
    // Subscribes (from on_connect: subscriptions do not outlive a connection).
    void subscribe(const std::string& pattern, int qos);

    [[nodiscard]] bool connected() const noexcept;
    // Events and summaries dropped (queue full) since start.
    [[nodiscard]] std::uint64_t dropped() const noexcept;
    [[nodiscard]] std::size_t queued() const noexcept;
    [[nodiscard]] std::uint64_t connections() const noexcept;  // successful ones since start
    [[nodiscard]] const std::string& last_error() const noexcept;

    struct Impl;

  private:
    std::shared_ptr<Impl> impl_;
};

}  // namespace lidar::mqtt
