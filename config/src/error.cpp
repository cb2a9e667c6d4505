// ConfigError: the part of lidar::config that needs no toml++.
#include <lidar/config/error.hpp>

namespace lidar::config {

namespace {

// Messages quote what was given: a 10 MB value must not come back as a 10 MB line. Cut at
// a UTF-8 character boundary, saying how much was left out.
std::string cut(const std::string& text, std::size_t limit) {
    if (text.size() <= limit) return text;
    std::size_t end = limit;
    while (end > 0 && (static_cast<unsigned char>(text[end]) & 0xC0U) == 0x80U) --end;
    return text.substr(0, end) + "... (" + std::to_string(text.size() - end) + " more bytes)";
}

std::string compose(const std::string& file_in, int line, int column, const std::string& key_in,
                    const std::string& message_in) {
    const std::string file = cut(file_in, 256);
    const std::string key = cut(key_in, 128);
    const std::string message = cut(message_in, 512);
    std::string s = file;
    if (line > 0) {
        s += ':' + std::to_string(line);
        if (column > 0) s += ':' + std::to_string(column);
    }
    s += ": ";
    if (!key.empty()) s += key + ": ";
    return s + message;
}

}  // namespace

ConfigError::ConfigError(std::string file, int line, int column, std::string key,
                         std::string message)
    : std::runtime_error(compose(file, line, column, key, message)),
      file_(cut(file, 256)),
      line_(line),
      column_(column),
      key_(cut(key, 128)),
      message_(cut(message, 512)) {}

}  // namespace lidar::config
