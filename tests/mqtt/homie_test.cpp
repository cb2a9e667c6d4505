// The instrument's Homie 4 tree (lidar/mqtt/homie.hpp): the attributes the convention
// requires, values published when they change, events with their sequence and time.
#include <gtest/gtest.h>

#include <boost/json.hpp>
#include <cmath>
#include <lidar/mqtt/homie.hpp>
#include <map>
#include <set>

namespace {

namespace json = boost::json;
using lidar::mqtt::Device;
using lidar::mqtt::DeviceOptions;
using lidar::mqtt::Message;

DeviceOptions options(bool commands = false) {
    DeviceOptions o;
    o.id = "raman-1";
    o.name = "lidar-focusd raman-1";
    o.axes = {"z", "x"};
    o.commands = commands;
    return o;
}

json::object status() {
    return json::parse(R"({"state":"armed","fault":null,"simulated":true,"uptime_s":12.7,
        "stage":{"axes":[{"axis":"z","position_um":1234.5,"trusted":true,"moving":false},
                         {"axis":"x","position_um":null,"trusted":false,"moving":false}]},
        "laser":{"armed":true,"firing":false,"inhibited":false,"rate_hz":4000.0,"pulses":1500},
        "operation":null,
        "calibration":{"time":"2026-12-18T15:00:00.000Z","s0_um":1201.25,"sigma_um":2.126,"verdict":"ok"},
        "monitor":{"enabled":true,"alarm":false}})")
        .as_object();
}

std::map<std::string, Message> by_topic(const std::vector<Message>& v) {
    std::map<std::string, Message> m;
    for (const Message& x : v) m[x.topic] = x;
    return m;
}

TEST(Homie, TheBirthAnnouncesEveryNodeAndPropertyAsTheConventionRequires) {
    const Device d(options(true));
    const auto attrs = by_topic(d.attributes());
    EXPECT_EQ(attrs.at("homie/raman-1/$homie").payload, "4.0.0");
    EXPECT_EQ(attrs.at("homie/raman-1/$name").payload, "lidar-focusd raman-1");
    EXPECT_EQ(attrs.count("homie/raman-1/$extensions"), 1U);
    EXPECT_EQ(attrs.at("homie/raman-1/$nodes").payload,
              "instrument,stage,laser,calibration,monitor,acquisition,events,rpc");
    for (const auto& [topic, m] : attrs) EXPECT_TRUE(m.retain) << topic;
    std::set<std::string> nodes;
    for (const auto& p : d.properties()) {
        nodes.insert(p.node);
        EXPECT_TRUE(lidar::mqtt::is_homie_id(p.node)) << p.node;
        EXPECT_TRUE(lidar::mqtt::is_homie_id(p.id)) << p.id;
        const std::string at = "homie/raman-1/" + p.node + "/" + p.id + "/";
        EXPECT_EQ(attrs.at(at + "$name").payload, p.name);
        EXPECT_EQ(attrs.at(at + "$datatype").payload, p.datatype);
        const std::set<std::string> types = {"integer", "float", "boolean", "string", "enum", "datetime"};
        EXPECT_EQ(types.count(p.datatype), 1U) << p.datatype;
        // An enum needs its $format; a retained property leaves $retained out (default true).
        if (p.datatype == "enum") {
            EXPECT_FALSE(attrs.at(at + "$format").payload.empty());
        }
        EXPECT_EQ(attrs.count(at + "$retained"), p.retained ? 0U : 1U) << at;
        EXPECT_EQ(attrs.count(at + "$settable"), p.settable ? 1U : 0U) << at;
    }
    for (const std::string& n : nodes) {
        const std::string props = attrs.at("homie/raman-1/" + n + "/$properties").payload;
        EXPECT_FALSE(props.empty()) << n;
    }
    EXPECT_EQ(attrs.at("homie/raman-1/rpc/request/$settable").payload, "true");
    EXPECT_EQ(d.command_topic(), "homie/raman-1/rpc/request/set");
    EXPECT_EQ(attrs.at("homie/raman-1/stage/x-position/$unit").payload, "µm");
    // Without commands there is no rpc node at all.
    const auto plain = by_topic(Device(options(false)).attributes());
    EXPECT_EQ(plain.at("homie/raman-1/$nodes").payload,
              "instrument,stage,laser,calibration,monitor,acquisition,events");
    EXPECT_EQ(plain.count("homie/raman-1/rpc/request/$settable"), 0U);
}

TEST(Homie, ValuesArePublishedWhenTheyChangeAndAllOfThemAtARefresh) {
    Device d(options());
    const double now = 1797606000.0 + 90.0;  // 90 s after the calibration
    const auto first = by_topic(d.values(status(), now, true));
    EXPECT_EQ(first.at("homie/raman-1/instrument/state").payload, "armed");
    EXPECT_EQ(first.at("homie/raman-1/instrument/fault").payload, "");  // cleared: no fault
    EXPECT_EQ(first.at("homie/raman-1/stage/z-position").payload, "1234.50");
    EXPECT_EQ(first.at("homie/raman-1/stage/x-position").payload, "");  // unknown: cleared
    EXPECT_EQ(first.at("homie/raman-1/laser/armed").payload, "true");
    EXPECT_EQ(first.at("homie/raman-1/laser/pulses").payload, "1500");
    EXPECT_EQ(first.at("homie/raman-1/calibration/s0").payload, "1201.25");
    EXPECT_EQ(first.at("homie/raman-1/calibration/sigma").payload, "2.13");  // 2 decimals
    EXPECT_EQ(first.at("homie/raman-1/calibration/age").payload, "90");
    EXPECT_EQ(first.at("homie/raman-1/instrument/uptime").payload, "13");
    for (const auto& [topic, m] : first) EXPECT_TRUE(m.retain) << topic;

    // Nothing changed: nothing to send. The slow values (uptime, pulses, age) wait for a refresh.
    json::object s = status();
    s["uptime_s"] = 14.0;
    s["laser"].as_object()["pulses"] = 1700;
    EXPECT_TRUE(d.values(s, now + 1, false).empty());
    s["laser"].as_object()["armed"] = false;
    s["state"] = "idle";
    const auto changed = by_topic(d.values(s, now + 2, false));
    EXPECT_EQ(changed.size(), 2U);
    EXPECT_EQ(changed.at("homie/raman-1/laser/armed").payload, "false");
    EXPECT_EQ(changed.at("homie/raman-1/instrument/state").payload, "idle");
    // A new calibration's age goes out with it, not at the next refresh.
    s["calibration"].as_object()["time"] = "2026-12-18T15:01:00.500Z";
    s["calibration"].as_object()["s0_um"] = 1190.0;
    const auto recal = by_topic(d.values(s, 1797606060.5 + 4.0, false));
    EXPECT_EQ(recal.at("homie/raman-1/calibration/age").payload, "4");
    EXPECT_EQ(recal.at("homie/raman-1/calibration/s0").payload, "1190.00");
    const auto refresh = d.values(s, now + 10, true);
    EXPECT_EQ(refresh.size(), first.size());
    // After a reconnection everything is sent again.
    d.forget();
    EXPECT_EQ(d.values(s, now + 11, false).size() + 2, first.size());  // less uptime, pulses
}

TEST(Homie, WithoutACalibrationItsValuesAreCleared) {
    Device d(options());
    json::object s = status();
    s["calibration"] = nullptr;
    const auto v = by_topic(d.values(s, 0.0, true));
    for (const char* p : {"s0", "sigma", "verdict", "time", "age"}) {
        const auto it = v.find(std::string("homie/raman-1/calibration/") + p);
        ASSERT_NE(it, v.end()) << p;
        EXPECT_EQ(it->second.payload, "") << p;
        EXPECT_TRUE(it->second.retain) << p;
    }
}

TEST(Homie, AHostileStatusGivesEmptyValuesNotGarbage) {
    Device d(options());
    json::object s = status();
    s["stage"].as_object()["axes"].as_array()[0].as_object()["position_um"] = std::nan("");
    s["stage"].as_object()["axes"].as_array().emplace_back("not an object");
    s["stage"].as_object()["axes"].as_array().emplace_back(json::parse(R"({"axis":"Z/#","position_um":1})"));
    s["laser"].as_object()["rate_hz"] = "fast";
    s["calibration"].as_object()["time"] = "yesterday";
    const auto v = by_topic(d.values(s, 0.0, true));
    EXPECT_EQ(v.at("homie/raman-1/stage/z-position").payload, "");
    EXPECT_EQ(v.at("homie/raman-1/laser/rate").payload, "");
    EXPECT_EQ(v.at("homie/raman-1/calibration/age").payload, "");
    for (const auto& [topic, m] : v) EXPECT_EQ(topic.find('#'), std::string::npos) << topic;
    EXPECT_EQ(Device::state_of(json::parse(R"({"state":"fault"})").as_object()), "alert");
    EXPECT_EQ(Device::state_of(json::parse(R"({"state":7})").as_object()), "ready");
}

TEST(Homie, EventsCarryASequenceAndTheTimeAndAreNotRetained) {
    Device d(options());
    json::object body;
    body["state"] = "armed";
    const Message a = d.json_message("events/state", body);
    const Message b = d.json_message("events/state", body, "2026-12-18T15:00:00.000001Z");
    EXPECT_FALSE(a.retain);
    EXPECT_EQ(a.topic, "homie/raman-1/events/state");
    const json::object ja = json::parse(a.payload).as_object();
    const json::object jb = json::parse(b.payload).as_object();
    EXPECT_EQ(ja.at("seq").to_number<std::int64_t>() + 1, jb.at("seq").to_number<std::int64_t>());
    EXPECT_EQ(jb.at("time").as_string(), "2026-12-18T15:00:00.000001Z");
    EXPECT_EQ(ja.at("state").as_string(), "armed");
    EXPECT_TRUE(lidar::mqtt::parse_utc(std::string(ja.at("time").as_string())));
    // set(): a retained value only when it changed, a non-retained one always.
    EXPECT_TRUE(d.set("monitor/drift", "1.00"));
    EXPECT_FALSE(d.set("monitor/drift", "1.00"));
    EXPECT_TRUE(d.set("monitor/drift", "1.00", true));
    EXPECT_TRUE(d.set("acquisition/summary", "{}"));
    EXPECT_TRUE(d.set("acquisition/summary", "{}"));
    EXPECT_FALSE(d.set("acquisition/summary", "{}")->retain);
}

TEST(Homie, UtcTimesParseExactlyAndNothingElseDoes) {
    using lidar::mqtt::parse_utc;
    EXPECT_DOUBLE_EQ(*parse_utc("2026-12-18T15:00:00Z"), 1797606000.0);
    EXPECT_DOUBLE_EQ(*parse_utc("2026-12-18T15:00:00.250Z"), 1797606000.25);
    EXPECT_NEAR(*parse_utc("2026-12-18T15:00:00.000001Z"), 1797606000.000001, 1e-6);
    for (const char* bad : {"", "Z", "2026-12-18T15:00:00", "2026-13-18T15:00:00Z", "2026-12-18 15:00:00Z",
                            "2026-12-18T15:00:00.12a4Z", "2026-12-18T25:00:00Z", "x026-12-18T15:00:00Z",
                            "2026-12-18T15:00:00.Z.Z", "2026-12-18T15:00:00+01:00"}) {
        EXPECT_FALSE(parse_utc(bad)) << bad;
    }
    const auto now = lidar::mqtt::utc_now_iso();
    EXPECT_EQ(now.size(), 27U) << now;  // microseconds
    EXPECT_TRUE(parse_utc(now));
}

}  // namespace
