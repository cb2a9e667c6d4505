#pragma once
// The fleet view (lidarctl fleet): every instrument under a Homie base topic, from the
// retained values lidar-focusd publishes (homie.hpp, docs/MQTT.md). Pure: fed the messages
// of a subscription to fleet_subscriptions(), it keeps the newest value of each topic.
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace lidar::mqtt {

// The topic filters the view needs under `prefix`.
[[nodiscard]] std::vector<std::string> fleet_subscriptions(const std::string& prefix);

struct FleetRow {
    std::string id;
    std::string name;
    std::string link;   // "up", "lost" (its last will), "down" (stopped cleanly), "starting"
    std::string state;  // the instrument state, "" when not known
    std::optional<double> s0_um, sigma_um;
    std::string verdict;
    std::optional<double> calibration_age_s;  // at the time rows() was asked
    std::vector<std::string> alarms;           // fault, monitor alarm, laser inhibit
};

class Fleet {
  public:
    explicit Fleet(std::string prefix);
    // Takes one message; false when its topic is not an instrument's under the prefix.
    bool take(std::string_view topic, std::string_view payload);
    // One row per instrument seen, by ID; ages computed at `now_unix_s`.
    [[nodiscard]] std::vector<FleetRow> rows(double now_unix_s) const;
    [[nodiscard]] std::size_t size() const noexcept { return devices_.size(); }

  private:
    std::string prefix_;
    // id -> (path below the device -> payload)
    std::map<std::string, std::map<std::string, std::string, std::less<>>> devices_;
};

// The rows as a table for people, one line each after a header.
[[nodiscard]] std::string fleet_table(const std::vector<FleetRow>& rows);
// The rows as a JSON array (one object per instrument; null for what is not known).
[[nodiscard]] std::string fleet_json(const std::vector<FleetRow>& rows);

}  // namespace lidar::mqtt
