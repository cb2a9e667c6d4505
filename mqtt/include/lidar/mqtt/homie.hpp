#pragma once
// The instrument as a Homie 4.0 device (https://homieiot.github.io/specification/spec-core-v4_0_0/),
// the topic tree lidar-focusd publishes to an MQTT broker (docs/MQTT.md): under
// <prefix>/<id>/ the device attributes ($homie, $name, $state, $nodes, $extensions), one
// node per part of the instrument (instrument, stage, laser, calibration, monitor,
// acquisition, events, and rpc when remote commands are on), each with its properties'
// attributes ($name, $datatype, $unit, $format, $retained, $settable) and values.
//
// Pure: this turns a status.get result and the daemon's notifications into messages; the
// daemon's bridge (daemon/src/mqtt_bridge.cpp) and the fleet load program (bench/mqtt) send
// them through lidar::mqtt::Client, so that the load program publishes exactly what a daemon
// does. Retained values are published when they change: the device remembers what it sent.
#include <boost/json/object.hpp>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <lidar/mqtt/client.hpp>

namespace lidar::mqtt {

inline constexpr std::string_view kHomieVersion = "4.0.0";  // $homie: the convention's version

// One Homie property: <node>/<id> and its attributes.
struct Property {
    std::string node;
    std::string id;
    std::string name;
    std::string datatype;  // integer, float, boolean, string, enum, datetime
    std::string unit;      // "" when none
    std::string format;    // enum: its values
    bool retained = true;
    bool settable = false;
};

struct DeviceOptions {
    std::string prefix = "homie";
    std::string id;    // a Homie ID
    std::string name;  // for people
    std::vector<std::string> axes = {"z"};
    bool commands = false;  // the rpc node
    bool profiles = false;  // acquisition/profile
};

// A Homie 4 topic ID: lowercase a-z, 0-9 and hyphens, not starting with a hyphen.
[[nodiscard]] bool is_homie_id(std::string_view id) noexcept;

// Unix time (s) of an ISO 8601 UTC time as the daemon writes it
// ("2026-12-18T15:00:00.123Z", any number of decimals); nullopt when it is not one.
[[nodiscard]] std::optional<double> parse_utc(std::string_view iso) noexcept;
// The current UTC time in that form, with microseconds.
[[nodiscard]] std::string utc_now_iso();

class Device {
  public:
    explicit Device(DeviceOptions options);

    [[nodiscard]] const std::string& base() const noexcept { return base_; }  // <prefix>/<id>
    [[nodiscard]] std::string topic(std::string_view path) const;             // base/path
    [[nodiscard]] const std::vector<Property>& properties() const noexcept { return props_; }
    [[nodiscard]] const DeviceOptions& options() const noexcept { return opt_; }

    // $state (retained): "init", "ready", "alert", "disconnected" or "lost".
    [[nodiscard]] Message state(std::string_view homie_state) const;
    // "alert" while the instrument is in fault, else "ready".
    [[nodiscard]] static std::string_view state_of(const boost::json::object& status);
    // The attributes of the device, its nodes and properties (retained), for the birth.
    [[nodiscard]] std::vector<Message> attributes() const;
    // The retained values a status.get result gives (and the calibration's age at
    // `now_unix_s`). `refresh`: every value, the slow ones (uptime, age) too; otherwise only
    // the values that changed since they were last published.
    [[nodiscard]] std::vector<Message> values(const boost::json::object& status, double now_unix_s,
                                              bool refresh);
    // Sets property `path` ("monitor/drift") to `payload`: a message when it is not retained
    // or its value changed (or `force`), else nullopt.
    [[nodiscard]] std::optional<Message> set(std::string_view path, std::string payload,
                                             bool force = false);
    // Forgets what was published: the next values() sends everything (after a reconnection).
    void forget() noexcept { last_.clear(); }
    // A JSON-object property (events/*, acquisition/*, rpc/reply), not retained, with "seq" (the
    // device's count of such messages) and "time" (`time_iso`, else now) added.
    [[nodiscard]] Message json_message(std::string_view path, boost::json::object body,
                                       std::string_view time_iso = {});

    [[nodiscard]] std::string command_topic() const { return topic("rpc/request/set"); }

  private:
    void add(std::string node, std::string id, std::string name, std::string datatype,
             std::string unit = {}, std::string format = {}, bool retained = true,
             bool settable = false);
    void put(std::vector<Message>& out, std::string path, std::string payload, bool refresh);

    DeviceOptions opt_;
    std::string base_;
    std::vector<Property> props_;
    std::map<std::string, std::string, std::less<>> last_;  // path -> payload last published
    std::uint64_t seq_ = 0;
};

}  // namespace lidar::mqtt
