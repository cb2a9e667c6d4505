// [mqtt]: fleet telemetry to an MQTT broker as a Homie 4 device (docs/MQTT.md).
#include <fmt/format.h>

#include <lidar/config/config.hpp>
#include <lidar/config/section.hpp>
#include <string>

#include "readers.hpp"

namespace lidar::config::detail {

namespace {

// A Homie 4 topic ID: lowercase a-z, 0-9 and hyphens, not starting with a hyphen.
bool homie_id(const std::string& id) {
    if (id.empty() || id.front() == '-') return false;
    for (const char c : id) {
        if (!((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-')) return false;
    }
    return true;
}

// Why `prefix` cannot be the base topic of the tree, or empty: no wildcard, no empty level,
// no "$" level (the broker's own $SYS tree), at most 8 levels of Homie IDs.
std::string unclean_prefix(const std::string& prefix) {
    if (prefix.empty()) return "must not be empty";
    std::size_t levels = 0;
    std::size_t from = 0;
    while (true) {
        const std::size_t slash = prefix.find('/', from);
        const std::string level = prefix.substr(from, slash == std::string::npos ? slash : slash - from);
        if (!homie_id(level))
            return fmt::format("level \"{}\" is not a topic ID (lowercase letters, digits and "
                               "hyphens, not starting with a hyphen; no wildcard, no empty level)",
                               level);
        if (++levels > 8) return "has more than 8 levels";
        if (slash == std::string::npos) return {};
        from = slash + 1;
    }
}

void check_file(Section& s, std::string_view key, const std::string& path) {
    if (path.empty()) return;
    if (const auto why = unclean_path(path); !why.empty()) s.fail_key(key, why);
}

}  // namespace

MqttConfig read_mqtt(Section& top) {
    Section s = top.sub("mqtt");
    MqttConfig m;
    m.enabled = s.flag("enabled", m.enabled);
    m.host = s.text("host", m.host);
    m.port = s.integer_as<int>("port", m.port, 1, 65535);
    m.instrument_id = s.text("instrument_id", m.instrument_id);
    m.topic_prefix = s.text("topic_prefix", m.topic_prefix);
    m.username = s.text("username", m.username);
    m.password_file = s.text("password_file", m.password_file);
    m.tls_ca_file = s.text("tls_ca_file", m.tls_ca_file);
    m.tls_cert_file = s.text("tls_cert_file", m.tls_cert_file);
    m.tls_key_file = s.text("tls_key_file", m.tls_key_file);
    // libmosquitto refuses a keepalive under 5 s; MQTT's field holds at most 65535 s.
    m.keepalive_s = s.integer_as<int>("keepalive_s", m.keepalive_s, 5, 65535, "s");
    m.status_interval_s =
        s.number("status_interval_s", m.status_interval_s, closed(0.1, 86400.0, "s"));
    m.qos = s.integer_as<int>("qos", m.qos, 0, 2);
    m.queue_size = s.integer_as<std::size_t>("queue_size", m.queue_size, 1, 1000000, "messages");
    m.summary_ranges_m =
        s.numbers("summary_ranges_m", closed(0.0, 1e6, "m"), m.summary_ranges_m);
    if (m.summary_ranges_m.size() > 64) s.fail_key("summary_ranges_m", "holds more than 64 ranges");
    m.publish_profiles = s.flag("publish_profiles", m.publish_profiles);
    m.commands = s.flag("commands", m.commands);
    m.command_token_file = s.text("command_token_file", m.command_token_file);
    s.finish();

    if (!m.instrument_id.empty() && !homie_id(m.instrument_id))
        s.fail_key("instrument_id",
                   fmt::format("\"{}\" is not a Homie device ID: lowercase letters, digits and "
                               "hyphens, not starting with a hyphen (\"raman-leipzig-1\")",
                               m.instrument_id));
    if (const auto why = unclean_prefix(m.topic_prefix); !why.empty())
        s.fail_key("topic_prefix", why);
    check_file(s, "password_file", m.password_file);
    check_file(s, "tls_ca_file", m.tls_ca_file);
    check_file(s, "tls_cert_file", m.tls_cert_file);
    check_file(s, "tls_key_file", m.tls_key_file);
    check_file(s, "command_token_file", m.command_token_file);
    if (m.tls_cert_file.empty() != m.tls_key_file.empty())
        s.fail_key(m.tls_cert_file.empty() ? "tls_cert_file" : "tls_key_file",
                   "a client certificate needs both tls_cert_file and tls_key_file");
    if (!m.tls_cert_file.empty() && m.tls_ca_file.empty())
        s.fail_key("tls_ca_file", "a client certificate needs TLS: give the broker's CA file");
    if (!m.password_file.empty() && m.username.empty())
        s.fail_key("username", "password_file is set: give the user name it belongs to");
    if (m.enabled) {
        if (m.host.empty()) s.fail_key("host", "must not be empty");
        if (m.instrument_id.empty())
            s.fail_key("instrument_id", "must be set when mqtt.enabled: the instrument's Homie "
                                        "device ID, unique in the fleet (\"raman-leipzig-1\")");
        if (m.commands && m.command_token_file.empty())
            s.fail_key("command_token_file",
                       "mqtt.commands is on: give the file of the token that operator commands "
                       "carry");
    }
    return m;
}

}  // namespace lidar::config::detail
