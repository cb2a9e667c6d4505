#pragma once
// Fleet telemetry ([mqtt], docs/MQTT.md): the instrument published to an MQTT broker as a
// Homie 4 device (lidar/mqtt/homie.hpp) through libmosquitto on the daemon's event loop
// (lidar/mqtt/client.hpp):
// - the birth on every connection ($state init, every attribute and value, $state ready or
//   alert) and a last will ($state lost, retained) that the broker publishes when the
//   daemon vanishes without a word (kill -9, a cut cable) within 1.5 x keepalive_s;
// - the retained state from status.get: on change (the status.data notification, at most
//   once a second) and in full every status_interval_s;
// - events (state changes, faults, calibrations, alarms, storage errors) and a summary of
//   every acquisition (the whole profile too with publish_profiles), not retained;
// - while the broker is away or slow, at most queue_size of those wait (the oldest dropped);
//   the count dropped is published after the reconnection.
// - Remote commands (commands = true only): a JSON-RPC request on <base>/rpc/request/set is
//   answered on <base>/rpc/reply by a session of the API server (ApiServer::attach): with
//   the operator role when the request carries "token" equal to command_token_file's (it is
//   removed before the request is served), read-only otherwise. session.authenticate and
//   events.subscribe are refused: the role comes from the token in each request. Who may
//   publish there at all is the broker's ACL.
//
// Nothing here waits for the broker: publishing hands messages to the client, which queues.
// Threading: the daemon's event loop.
#include <boost/asio/io_context.hpp>
#include <boost/json/object.hpp>
#include <lidar/config/config.hpp>
#include <memory>
#include <string_view>

#include "api_server.hpp"
#include "instrument.hpp"

namespace lidar::daemon {

class MqttBridge {
  public:
    // All three must outlive the bridge.
    MqttBridge(boost::asio::io_context& io, const config::Config& config, Instrument& instrument,
               ApiServer& api);
    ~MqttBridge();
    MqttBridge(const MqttBridge&) = delete;
    MqttBridge& operator=(const MqttBridge&) = delete;

    // Reads the password and command token files and starts connecting (in the background:
    // a broker that is away is retried, never waited for). Throws std::runtime_error naming
    // a file that cannot be used.
    void start();
    // Publishes $state "disconnected" and disconnects (waiting at most half a second for the
    // socket to take it). Safe to call twice.
    void stop() noexcept;
    // Every notification the instrument emits, as the API server gets it.
    void notify(std::string_view method, const boost::json::object& params);

    // The checks of start() without connecting: for --check-config.
    static void check_files(const config::MqttConfig& mqtt);

    struct Impl;

  private:
    std::shared_ptr<Impl> impl_;
};

}  // namespace lidar::daemon
