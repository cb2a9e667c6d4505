#pragma once
// The readers of config.cpp's tables that live in files of their own (config.cpp reads the
// rest), and the checks they share with it.
#include <lidar/config/config.hpp>
#include <lidar/config/section.hpp>
#include <string>

namespace lidar::config::detail {

// Why `path` is not a clean absolute path, or empty: "." and ".." components are refused,
// so that what a reader of the file sees ("/var/lib/../../etc" looks like /var/lib) is where
// the service reads and writes.
std::string unclean_path(const std::string& path);

// [mqtt] (config_mqtt.cpp).
MqttConfig read_mqtt(Section& top);

}  // namespace lidar::config::detail
