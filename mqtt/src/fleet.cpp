// lidar::mqtt::Fleet (fleet.hpp).
#include <fmt/format.h>

#include <boost/json/array.hpp>
#include <boost/json/object.hpp>
#include <boost/json/serialize.hpp>
#include <cmath>
#include <cstdlib>
#include <lidar/mqtt/fleet.hpp>
#include <lidar/mqtt/homie.hpp>

namespace lidar::mqtt {

std::vector<std::string> fleet_subscriptions(const std::string& prefix) {
    return {prefix + "/+/$state",         prefix + "/+/$name",           prefix + "/+/instrument/+",
            prefix + "/+/calibration/+", prefix + "/+/monitor/+", prefix + "/+/laser/inhibited"};
}

Fleet::Fleet(std::string prefix) : prefix_(std::move(prefix)) {}

bool Fleet::take(std::string_view topic, std::string_view payload) {
    if (topic.size() <= prefix_.size() + 1 || !topic.starts_with(prefix_) ||
        topic[prefix_.size()] != '/')
        return false;
    const std::string_view rest = topic.substr(prefix_.size() + 1);
    const auto slash = rest.find('/');
    if (slash == std::string_view::npos) return false;
    const std::string_view id = rest.substr(0, slash);
    if (!is_homie_id(id)) return false;
    const std::string_view path = rest.substr(slash + 1);
    if (path.empty()) return false;
    auto& device = devices_[std::string(id)];
    if (payload.empty()) {
        device.erase(std::string(path));  // a retained value cleared
        if (device.empty()) devices_.erase(std::string(id));  // the whole device removed
    } else {
        device[std::string(path)] = std::string(payload);
    }
    return true;
}

namespace {

std::optional<double> as_number(const std::map<std::string, std::string, std::less<>>& d,
                                std::string_view path) {
    const auto it = d.find(path);
    if (it == d.end() || it->second.empty()) return std::nullopt;
    char* end = nullptr;
    const double x = std::strtod(it->second.c_str(), &end);
    if (end == nullptr || *end != '\0' || !std::isfinite(x)) return std::nullopt;  // "nan", "inf"
    return x;
}

std::string value(const std::map<std::string, std::string, std::less<>>& d, std::string_view path) {
    const auto it = d.find(path);
    return it == d.end() ? std::string() : it->second;
}

}  // namespace

std::vector<FleetRow> Fleet::rows(double now_unix_s) const {
    std::vector<FleetRow> out;
    for (const auto& [id, d] : devices_) {
        FleetRow r;
        r.id = id;
        r.name = value(d, "$name");
        const std::string homie = value(d, "$state");
        r.link = homie == "ready" || homie == "alert" ? "up"
                 : homie == "lost"                    ? "lost"
                 : homie == "disconnected"            ? "down"
                 : homie == "init"                    ? "starting"
                 : homie.empty()                      ? "unknown"
                                                      : homie;
        r.state = value(d, "instrument/state");
        r.s0_um = as_number(d, "calibration/s0");
        r.sigma_um = as_number(d, "calibration/sigma");
        r.verdict = value(d, "calibration/verdict");
        if (const auto t = parse_utc(value(d, "calibration/time")))
            r.calibration_age_s = std::max(0.0, now_unix_s - *t);
        if (const std::string f = value(d, "instrument/fault"); !f.empty()) r.alarms.push_back("fault: " + f);
        if (value(d, "monitor/alarm") == "true") {
            const std::string m = value(d, "monitor/message");
            r.alarms.push_back(m.empty() ? std::string("monitor alarm") : "monitor: " + m);
        }
        if (value(d, "laser/inhibited") == "true") r.alarms.emplace_back("laser inhibited");
        out.push_back(std::move(r));
    }
    return out;
}

namespace {

std::string age_text(std::optional<double> s) {
    if (!s) return "-";
    if (*s < 120) return fmt::format("{:.0f} s", *s);
    if (*s < 7200) return fmt::format("{:.0f} min", *s / 60);
    if (*s < 172800) return fmt::format("{:.1f} h", *s / 3600);
    return fmt::format("{:.1f} d", *s / 86400);
}

}  // namespace

std::string fleet_table(const std::vector<FleetRow>& rows) {
    std::size_t w = 10;
    for (const FleetRow& r : rows) w = std::max(w, r.id.size());
    std::string out = fmt::format("{:<{}}  {:<8}  {:<11}  {:>20}  {:<8}  {:>9}  {}\n", "INSTRUMENT", w,
                                  "LINK", "STATE", "S0 (um)", "VERDICT", "CAL AGE", "ALARMS");
    for (const FleetRow& r : rows) {
        const std::string s0 = r.s0_um ? (r.sigma_um ? fmt::format("{:.1f} +- {:.1f}", *r.s0_um, *r.sigma_um)
                                                     : fmt::format("{:.1f}", *r.s0_um))
                                       : std::string("-");
        out += fmt::format("{:<{}}  {:<8}  {:<11}  {:>20}  {:<8}  {:>9}  {}\n", r.id, w, r.link,
                           r.state.empty() ? "-" : r.state, s0, r.verdict.empty() ? "-" : r.verdict,
                           age_text(r.calibration_age_s),
                           r.alarms.empty() ? std::string("-") : fmt::format("{}", fmt::join(r.alarms, "; ")));
    }
    return out;
}

std::string fleet_json(const std::vector<FleetRow>& rows) {
    namespace json = boost::json;
    json::array a;
    const auto opt = [](std::optional<double> x) { return x ? json::value(*x) : json::value(nullptr); };
    for (const FleetRow& r : rows) {
        json::object o;
        o["id"] = r.id;
        o["name"] = r.name;
        o["link"] = r.link;
        o["state"] = r.state.empty() ? json::value(nullptr) : json::value(r.state);
        o["s0_um"] = opt(r.s0_um);
        o["sigma_um"] = opt(r.sigma_um);
        o["verdict"] = r.verdict.empty() ? json::value(nullptr) : json::value(r.verdict);
        o["calibration_age_s"] = opt(r.calibration_age_s);
        json::array al;
        for (const auto& x : r.alarms) al.emplace_back(x);
        o["alarms"] = std::move(al);
        a.push_back(std::move(o));
    }
    return json::serialize(a) + "\n";
}

}  // namespace lidar::mqtt
