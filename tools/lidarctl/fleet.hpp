// lidarctl fleet: every instrument on an MQTT broker, from the retained Homie values the
// daemons publish there (lidar::mqtt::Fleet, docs/MQTT.md). The one command that does not
// talk to lidar-focusd: it asks the broker, so it works for instruments anywhere, and for
// those whose daemon is down (their last will says "lost").
#pragma once

#include <cstdio>
#include <string>
#include <string_view>

#include "connection.hpp"
#include "options.hpp"

namespace lidar::ctl {

/// A broker address as --mqtt takes it: HOST:PORT, or [IPV6]:PORT.
struct BrokerAddress {
    std::string host;  ///< without the brackets of an IPv6 address
    int port = 0;
};

/// Throws UsageError naming `text` and what is wrong with it (no port, a port that is not
/// a number from 1 to 65535, an empty host, an IPv6 address without brackets).
[[nodiscard]] BrokerAddress parse_broker_address(std::string_view text);

/// Runs `lidarctl fleet` with the options of `line` (--mqtt, --watch, --prefix, --user,
/// --password-file, --tls-ca). `timeout` bounds the connection and the wait for the
/// retained values. Prints to `out`; reports connection losses under --watch to `err`.
/// Throws UsageError for a bad option, ConnectError when the broker cannot be reached,
/// Failure when the connection breaks or an interrupt comes before the table is printed.
[[nodiscard]] int run_fleet(const CommandLine& line, std::FILE* out, std::FILE* err,
                            Clock::duration timeout, bool json_output);

}  // namespace lidar::ctl
