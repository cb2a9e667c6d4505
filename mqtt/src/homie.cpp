// lidar::mqtt::Device (homie.hpp): the Homie 4 topic tree of one instrument.
#include <fmt/format.h>

#include <boost/json/serialize.hpp>
#include <boost/json/value.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <lidar/mqtt/homie.hpp>

namespace lidar::mqtt {

namespace json = boost::json;

namespace {

const json::value* member(const json::object& o, std::string_view key) {
    const auto it = o.find(key);
    return it == o.end() ? nullptr : &it->value();
}

const json::object* object_at(const json::object& o, std::string_view key) {
    const json::value* v = member(o, key);
    return v != nullptr ? v->if_object() : nullptr;
}

// Homie payloads: "true"/"false", integers, floats with fixed decimals, strings as they are.
// A value the status does not know (null, NaN) is the empty payload, which clears the
// retained value (MQTT's way of saying "no value").
std::string boolean(const json::object& o, std::string_view key) {
    const json::value* v = member(o, key);
    if (v == nullptr || !v->is_bool()) return {};
    return v->get_bool() ? "true" : "false";
}

std::optional<double> number(const json::object& o, std::string_view key) {
    const json::value* v = member(o, key);
    if (v == nullptr) return std::nullopt;
    double x = 0;
    if (v->is_double()) x = v->get_double();
    else if (v->is_int64()) x = static_cast<double>(v->get_int64());
    else if (v->is_uint64()) x = static_cast<double>(v->get_uint64());
    else return std::nullopt;
    return std::isfinite(x) ? std::optional<double>(x) : std::nullopt;
}

std::string fixed(const json::object& o, std::string_view key, int decimals) {
    const auto x = number(o, key);
    return x ? fmt::format("{:.{}f}", *x, decimals) : std::string();
}

std::string integer(const json::object& o, std::string_view key) {
    const auto x = number(o, key);
    return x ? fmt::format("{:.0f}", *x) : std::string();
}

std::string text(const json::object& o, std::string_view key) {
    const json::value* v = member(o, key);
    if (v == nullptr || !v->is_string()) return {};
    return std::string(v->get_string());
}

}  // namespace

bool is_homie_id(std::string_view id) noexcept {
    if (id.empty() || id.front() == '-') return false;
    for (const char c : id) {
        if (!((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-')) return false;
    }
    return true;
}

std::optional<double> parse_utc(std::string_view iso) noexcept {
    // YYYY-MM-DDTHH:MM:SS[.fff...]Z
    if (iso.size() < 20 || iso.size() > 40 || iso.back() != 'Z') return std::nullopt;
    std::tm tm{};
    int consumed = 0;
    const std::string s(iso);
    if (std::sscanf(s.c_str(), "%4d-%2d-%2dT%2d:%2d:%2d%n", &tm.tm_year, &tm.tm_mon, &tm.tm_mday,
                    &tm.tm_hour, &tm.tm_min, &tm.tm_sec, &consumed) != 6 || consumed != 19)
        return std::nullopt;
    if (tm.tm_mon < 1 || tm.tm_mon > 12 || tm.tm_mday < 1 || tm.tm_mday > 31 || tm.tm_hour > 23 ||
        tm.tm_min > 59 || tm.tm_sec > 60)
        return std::nullopt;
    double frac = 0.0;
    std::size_t i = 19;
    if (s[i] == '.') {
        double scale = 0.1;
        for (++i; i + 1 < s.size(); ++i) {
            if (s[i] < '0' || s[i] > '9') return std::nullopt;
            frac += (s[i] - '0') * scale;
            scale /= 10.0;
        }
    }
    if (i != s.size() - 1) return std::nullopt;
    tm.tm_year -= 1900;
    tm.tm_mon -= 1;
    return static_cast<double>(timegm(&tm)) + frac;
}

std::string utc_now_iso() {
    const auto now = std::chrono::system_clock::now();
    const auto us = std::chrono::duration_cast<std::chrono::microseconds>(now.time_since_epoch()).count();
    const std::time_t secs = static_cast<std::time_t>(us / 1000000);
    std::tm tm{};
    gmtime_r(&secs, &tm);
    return fmt::format("{:04d}-{:02d}-{:02d}T{:02d}:{:02d}:{:02d}.{:06d}Z", tm.tm_year + 1900,
                       tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, us % 1000000);
}

Device::Device(DeviceOptions options) : opt_(std::move(options)), base_(opt_.prefix + "/" + opt_.id) {
    add("instrument", "state", "Instrument state", "enum", {},
        "idle,armed,firing,acquiring,calibrating,fault");
    add("instrument", "fault", "Latched fault", "string");
    add("instrument", "operation", "Running operation", "string");
    add("instrument", "simulated", "Simulated hardware", "boolean");
    add("instrument", "uptime", "Uptime", "float", "s");
    add("instrument", "dropped", "Messages dropped while the broker was away", "integer", "#");
    for (const std::string& a : opt_.axes) {
        add("stage", a + "-position", "Axis " + a + " position", "float", "µm");
        add("stage", a + "-trusted", "Axis " + a + " position known", "boolean");
        add("stage", a + "-moving", "Axis " + a + " moving", "boolean");
    }
    add("laser", "armed", "Trigger armed", "boolean");
    add("laser", "firing", "Pulse train running", "boolean");
    add("laser", "inhibited", "Laser inhibit asserted", "boolean");
    add("laser", "rate", "Pulse rate", "float", "Hz");
    add("laser", "pulses", "Pulses since start", "integer", "#");
    add("calibration", "s0", "Infinity focus", "float", "µm");
    add("calibration", "sigma", "Infinity focus uncertainty", "float", "µm");
    add("calibration", "verdict", "Verdict", "string");
    add("calibration", "time", "Time of the calibration", "datetime");
    add("calibration", "age", "Age of the calibration", "float", "s");
    add("monitor", "enabled", "Monitor enabled", "boolean");
    add("monitor", "alarm", "Alarm raised", "boolean");
    add("monitor", "drift", "Focus drift since the calibration", "float", "µm");
    add("monitor", "message", "Last alarm", "string");
    add("acquisition", "summary", "Acquisition summary (JSON)", "string", {}, {}, false);
    if (opt_.profiles) add("acquisition", "profile", "Acquired profile (JSON)", "string", {}, {}, false);
    add("events", "state", "State changed (JSON)", "string", {}, {}, false);
    add("events", "fault", "Fault latched (JSON)", "string", {}, {}, false);
    add("events", "calibration", "Calibration ended (JSON)", "string", {}, {}, false);
    add("events", "alarm", "Monitor alarm (JSON)", "string", {}, {}, false);
    add("events", "storage", "Storage error (JSON)", "string", {}, {}, false);
    add("events", "queue", "Messages dropped while the broker was away (JSON)", "string", {}, {}, false);
    if (opt_.commands) {
        add("rpc", "request", "JSON-RPC request", "string", {}, {}, false, true);
        add("rpc", "reply", "JSON-RPC reply", "string", {}, {}, false);
    }
}

void Device::add(std::string node, std::string id, std::string name, std::string datatype,
                 std::string unit, std::string format, bool retained, bool settable) {
    props_.push_back(Property{std::move(node), std::move(id), std::move(name), std::move(datatype),
                              std::move(unit), std::move(format), retained, settable});
}

std::string Device::topic(std::string_view path) const {
    std::string t;
    t.reserve(base_.size() + 1 + path.size());
    t.append(base_).push_back('/');
    t.append(path);
    return t;
}

Message Device::state(std::string_view homie_state) const {
    return Message{topic("$state"), std::string(homie_state), true};
}

std::string_view Device::state_of(const json::object& status) {
    const json::value* s = member(status, "state");
    return s != nullptr && s->is_string() && s->get_string() == "fault" ? "alert" : "ready";
}

std::vector<Message> Device::attributes() const {
    std::vector<Message> out;
    const auto attr = [&](std::string path, std::string value) {
        out.push_back(Message{topic(path), std::move(value), true});
    };
    attr("$homie", std::string(kHomieVersion));
    attr("$name", opt_.name);
    attr("$extensions", "");
    std::vector<std::string> nodes;
    for (const Property& p : props_) {
        if (nodes.empty() || nodes.back() != p.node) nodes.push_back(p.node);
    }
    attr("$nodes", fmt::format("{}", fmt::join(nodes, ",")));
    for (const std::string& n : nodes) {
        std::vector<std::string> ids;
        for (const Property& p : props_) {
            if (p.node == n) ids.push_back(p.id);
        }
        attr(n + "/$name", n);
        attr(n + "/$type", "lidar-focusd-" + n);
        attr(n + "/$properties", fmt::format("{}", fmt::join(ids, ",")));
    }
    for (const Property& p : props_) {
        const std::string at = p.node + "/" + p.id + "/";
        attr(at + "$name", p.name);
        attr(at + "$datatype", p.datatype);
        if (!p.unit.empty()) attr(at + "$unit", p.unit);
        if (!p.format.empty()) attr(at + "$format", p.format);
        if (!p.retained) attr(at + "$retained", "false");
        if (p.settable) attr(at + "$settable", "true");
    }
    return out;
}

void Device::put(std::vector<Message>& out, std::string path, std::string payload, bool refresh) {
    auto it = last_.find(path);
    if (it != last_.end() && it->second == payload && !refresh) return;
    out.push_back(Message{topic(path), payload, true});
    if (it == last_.end())
        last_.emplace(std::move(path), std::move(payload));
    else
        it->second = std::move(payload);
}

std::vector<Message> Device::values(const json::object& status, double now_unix_s, bool refresh) {
    std::vector<Message> out;
    put(out, "instrument/state", text(status, "state"), refresh);
    const json::object* fault = object_at(status, "fault");
    put(out, "instrument/fault", fault != nullptr ? text(*fault, "message") : std::string(), refresh);
    const json::object* op = object_at(status, "operation");
    put(out, "instrument/operation", op != nullptr ? text(*op, "kind") : std::string(), refresh);
    put(out, "instrument/simulated", boolean(status, "simulated"), refresh);
    if (refresh) put(out, "instrument/uptime", fixed(status, "uptime_s", 0), true);
    if (const json::object* stage = object_at(status, "stage")) {
        if (const json::value* axes = member(*stage, "axes"); axes != nullptr && axes->is_array()) {
            for (const json::value& v : axes->get_array()) {
                const json::object* a = v.if_object();
                if (a == nullptr) continue;
                const std::string axis = text(*a, "axis");
                if (!is_homie_id(axis)) continue;
                put(out, "stage/" + axis + "-position", fixed(*a, "position_um", 2), refresh);
                put(out, "stage/" + axis + "-trusted", boolean(*a, "trusted"), refresh);
                put(out, "stage/" + axis + "-moving", boolean(*a, "moving"), refresh);
            }
        }
    }
    if (const json::object* laser = object_at(status, "laser")) {
        put(out, "laser/armed", boolean(*laser, "armed"), refresh);
        put(out, "laser/firing", boolean(*laser, "firing"), refresh);
        put(out, "laser/inhibited", boolean(*laser, "inhibited"), refresh);
        put(out, "laser/rate", fixed(*laser, "rate_hz", 1), refresh);
        // Counts while firing: with the slow values, or it would be sent at every status.
        if (refresh) put(out, "laser/pulses", integer(*laser, "pulses"), true);
    }
    if (const json::object* cal = object_at(status, "calibration")) {
        put(out, "calibration/s0", fixed(*cal, "s0_um", 2), refresh);
        put(out, "calibration/sigma", fixed(*cal, "sigma_um", 2), refresh);
        put(out, "calibration/verdict", text(*cal, "verdict"), refresh);
        const std::string time = text(*cal, "time");
        const auto before = last_.find("calibration/time");
        const bool new_time = before == last_.end() || before->second != time;
        put(out, "calibration/time", time, refresh);
        const auto t = parse_utc(time);
        // The age with the slow values, and at once for a new calibration.
        if (refresh || new_time)
            put(out, "calibration/age",
                t ? fmt::format("{:.0f}", std::max(0.0, now_unix_s - *t)) : std::string(), true);
    } else {
        // No calibration in this life of the daemon: what the broker may still hold from an
        // earlier one is cleared.
        for (const char* p : {"calibration/s0", "calibration/sigma", "calibration/verdict",
                              "calibration/time", "calibration/age"})
            put(out, p, std::string(), refresh);
    }
    if (const json::object* mon = object_at(status, "monitor")) {
        put(out, "monitor/enabled", boolean(*mon, "enabled"), refresh);
        put(out, "monitor/alarm", boolean(*mon, "alarm"), refresh);
    }
    return out;
}

std::optional<Message> Device::set(std::string_view path, std::string payload, bool force) {
    for (const Property& p : props_) {
        if (path.size() == p.node.size() + 1 + p.id.size() && path.starts_with(p.node) &&
            path.substr(p.node.size() + 1) == p.id && !p.retained)
            return Message{topic(path), std::move(payload), false};
    }
    std::vector<Message> out;
    put(out, std::string(path), std::move(payload), force);
    if (out.empty()) return std::nullopt;
    return std::move(out.front());
}

Message Device::json_message(std::string_view path, json::object body, std::string_view time_iso) {
    json::object o;
    o["seq"] = ++seq_;
    o["time"] = time_iso.empty() ? json::string(utc_now_iso()) : json::string(time_iso);
    for (auto& kv : body) o[kv.key()] = std::move(kv.value());
    return Message{topic(path), json::serialize(o), false};
}

}  // namespace lidar::mqtt
