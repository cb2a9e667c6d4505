#pragma once
// ConfigError: what every reader of the configuration throws, and only that. what() is
// "FILE:LINE:COLUMN: KEY: MESSAGE" (line and column omitted when 0); echoed values are cut
// to a sane length.
#include <stdexcept>
#include <string>

namespace lidar::config {

class ConfigError : public std::runtime_error {
  public:
    ConfigError(std::string file, int line, int column, std::string key, std::string message);
    [[nodiscard]] const std::string& file() const noexcept { return file_; }
    [[nodiscard]] int line() const noexcept { return line_; }
    [[nodiscard]] int column() const noexcept { return column_; }
    [[nodiscard]] const std::string& key() const noexcept { return key_; }
    [[nodiscard]] const std::string& message() const noexcept { return message_; }

  private:
    std::string file_;
    int line_;
    int column_;
    std::string key_;
    std::string message_;
};

}  // namespace lidar::config
