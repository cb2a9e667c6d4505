// The fleet view (lidar/mqtt/fleet.hpp) fed messages by hand, as a subscription to
// fleet_subscriptions() delivers them: which topics it takes, what a cleared retained value
// does, how the Homie $state becomes the link, the alarms, the calibration's age, and the
// table and JSON it prints; and parse_utc (homie.hpp), which the age rests on.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <boost/json/parse.hpp>
#include <boost/json/value.hpp>
#include <lidar/mqtt/fleet.hpp>
#include <lidar/mqtt/homie.hpp>
#include <string>
#include <vector>

namespace lidar::mqtt {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

// 2026-12-18T15:00:00Z
constexpr double kT = 1797606000.0;

FleetRow only_row(const Fleet& f, double now = kT) {
    const std::vector<FleetRow> rows = f.rows(now);
    EXPECT_EQ(rows.size(), 1U);
    return rows.empty() ? FleetRow{} : rows.front();
}

TEST(Fleet, SubscribesToTheTopicsItReadsUnderThePrefix) {
    EXPECT_THAT(fleet_subscriptions("site/lab"),
                ElementsAre("site/lab/+/$state", "site/lab/+/$name", "site/lab/+/instrument/+",
                            "site/lab/+/calibration/+", "site/lab/+/monitor/+",
                            "site/lab/+/laser/inhibited"));
}

TEST(Fleet, TakesTheTopicsOfInstrumentsUnderItsPrefixOnly) {
    Fleet f("homie");
    EXPECT_TRUE(f.take("homie/x1/$state", "ready"));
    EXPECT_TRUE(f.take("homie/x1/calibration/s0", "1234.5"));
    EXPECT_FALSE(f.take("other/x2/$state", "ready")) << "another prefix";
    EXPECT_FALSE(f.take("homiex/x2/$state", "ready")) << "the prefix is a whole level";
    EXPECT_FALSE(f.take("homie", "ready"));
    EXPECT_FALSE(f.take("homie/", "ready"));
    EXPECT_FALSE(f.take("homie/x2", "ready")) << "a device ID without a path below it";
    EXPECT_FALSE(f.take("homie/x2/", "ready")) << "an empty path";
    EXPECT_FALSE(f.take("homie/X2/$state", "ready")) << "Homie IDs are lowercase";
    EXPECT_FALSE(f.take("homie/-x2/$state", "ready")) << "nor start with a hyphen";
    EXPECT_FALSE(f.take("homie/x_2/$state", "ready"));
    EXPECT_EQ(f.size(), 1U) << "only x1";
    Fleet nested("site/lab");
    EXPECT_TRUE(nested.take("site/lab/x9/$state", "init"));
    EXPECT_FALSE(nested.take("site/x9/$state", "init"));
    EXPECT_EQ(nested.rows(kT).at(0).id, "x9");
}

TEST(Fleet, AClearedRetainedValueIsNoLongerKnown) {
    Fleet f("homie");
    ASSERT_TRUE(f.take("homie/x1/$state", "ready"));
    ASSERT_TRUE(f.take("homie/x1/calibration/s0", "1234.5"));
    ASSERT_TRUE(f.take("homie/x1/calibration/sigma", "3.4"));
    ASSERT_TRUE(f.take("homie/x1/instrument/fault", "stage z: stalled"));
    EXPECT_EQ(only_row(f).s0_um, 1234.5);
    EXPECT_EQ(only_row(f).alarms.size(), 1U);
    // The empty payload is MQTT's way of clearing a retained value.
    EXPECT_TRUE(f.take("homie/x1/calibration/s0", ""));
    EXPECT_TRUE(f.take("homie/x1/instrument/fault", ""));
    const FleetRow r = only_row(f);
    EXPECT_EQ(r.s0_um, std::nullopt);
    EXPECT_EQ(r.sigma_um, 3.4);
    EXPECT_TRUE(r.alarms.empty());
    EXPECT_EQ(r.link, "up");
    EXPECT_TRUE(f.take("homie/x1/$state", ""));
    EXPECT_EQ(only_row(f).link, "unknown");
}

TEST(Fleet, TheHomieStateBecomesTheLink) {
    Fleet f("homie");
    const std::vector<std::pair<std::string, std::string>> cases = {
        {"ready", "up"},          {"alert", "up"},      {"lost", "lost"},
        {"disconnected", "down"}, {"init", "starting"}, {"sleeping", "sleeping"},
    };
    for (std::size_t i = 0; i < cases.size(); ++i)
        ASSERT_TRUE(f.take("homie/d" + std::to_string(i) + "/$state", cases[i].first));
    ASSERT_TRUE(f.take("homie/none/$name", "No state yet"));
    const std::vector<FleetRow> rows = f.rows(kT);
    ASSERT_EQ(rows.size(), cases.size() + 1);
    for (std::size_t i = 0; i < cases.size(); ++i) {
        EXPECT_EQ(rows[i].id, "d" + std::to_string(i)) << "rows come by ID";
        EXPECT_EQ(rows[i].link, cases[i].second) << "$state " << cases[i].first;
    }
    EXPECT_EQ(rows.back().id, "none");
    EXPECT_EQ(rows.back().name, "No state yet");
    EXPECT_EQ(rows.back().link, "unknown");
}

TEST(Fleet, TheAlarmsAreTheFaultTheMonitorAndTheInhibit) {
    Fleet f("homie");
    ASSERT_TRUE(f.take("homie/x1/instrument/fault", "stage z: stalled"));
    ASSERT_TRUE(f.take("homie/x1/monitor/alarm", "true"));
    ASSERT_TRUE(f.take("homie/x1/monitor/message", "focus drift 12 um"));
    ASSERT_TRUE(f.take("homie/x1/laser/inhibited", "true"));
    EXPECT_THAT(only_row(f).alarms, ElementsAre("fault: stage z: stalled",
                                                "monitor: focus drift 12 um", "laser inhibited"));
    ASSERT_TRUE(f.take("homie/x1/monitor/message", ""));
    ASSERT_TRUE(f.take("homie/x1/laser/inhibited", "false"));
    EXPECT_THAT(only_row(f).alarms, ElementsAre("fault: stage z: stalled", "monitor alarm"));
    ASSERT_TRUE(f.take("homie/x1/monitor/alarm", "false"));
    ASSERT_TRUE(f.take("homie/x1/instrument/fault", ""));
    EXPECT_TRUE(only_row(f).alarms.empty());
}

TEST(Fleet, TheCalibrationsAgeIsCountedFromItsTime) {
    Fleet f("homie");
    ASSERT_TRUE(f.take("homie/x1/calibration/time", "2026-12-18T15:00:00.250Z"));
    EXPECT_NEAR(*only_row(f, kT + 90.25).calibration_age_s, 90.0, 1e-3);
    EXPECT_EQ(*only_row(f, kT - 5.0).calibration_age_s, 0.0)
        << "a clock behind the instrument's gives 0, not a negative age";
    ASSERT_TRUE(f.take("homie/x1/calibration/time", "yesterday"));
    EXPECT_EQ(only_row(f).calibration_age_s, std::nullopt);
}

TEST(Fleet, MalformedNumbersAreNotKnown) {
    Fleet f("homie");
    for (const char* bad : {"12x", "abc", "1.5e", "1 2", "1,5"}) {
        ASSERT_TRUE(f.take("homie/x1/calibration/s0", bad));
        ASSERT_TRUE(f.take("homie/x1/calibration/sigma", bad));
        const FleetRow r = only_row(f);
        EXPECT_EQ(r.s0_um, std::nullopt) << bad;
        EXPECT_EQ(r.sigma_um, std::nullopt) << bad;
    }
    ASSERT_TRUE(f.take("homie/x1/calibration/s0", "-12.5e1"));
    EXPECT_EQ(only_row(f).s0_um, -125.0);
}

// strtod reads "nan" and "inf" too, which then reach the table as "nan" and fleet_json as
// NaN, which is not JSON. Enable when as_number (mqtt/src/fleet.cpp) refuses what is not
// finite, as Device does when it publishes.
TEST(Fleet, NonFiniteNumbersAreNotKnown) {
    Fleet f("homie");
    for (const char* bad : {"nan", "NaN", "inf", "-infinity"}) {
        ASSERT_TRUE(f.take("homie/x1/calibration/s0", bad));
        EXPECT_EQ(only_row(f).s0_um, std::nullopt) << bad;
    }
}

TEST(Fleet, TheTableHasAHeaderAndALinePerInstrument) {
    Fleet f("homie");
    ASSERT_TRUE(f.take("homie/x1/$state", "ready"));
    ASSERT_TRUE(f.take("homie/x1/instrument/state", "idle"));
    ASSERT_TRUE(f.take("homie/x1/calibration/s0", "1234.56"));
    ASSERT_TRUE(f.take("homie/x1/calibration/sigma", "3.44"));
    ASSERT_TRUE(f.take("homie/x1/calibration/verdict", "ok"));
    ASSERT_TRUE(f.take("homie/x1/calibration/time", "2026-12-18T15:00:00Z"));
    ASSERT_TRUE(f.take("homie/a-long-instrument-id/$state", "lost"));
    ASSERT_TRUE(f.take("homie/a-long-instrument-id/calibration/s0", "900"));
    ASSERT_TRUE(f.take("homie/a-long-instrument-id/laser/inhibited", "true"));
    const std::string table = fleet_table(f.rows(kT + 3 * 3600));
    EXPECT_EQ(table,
              "INSTRUMENT            LINK      STATE                     S0 (um)  VERDICT     "
              "CAL AGE  ALARMS\n"
              "a-long-instrument-id  lost      -                           900.0  -           "
              "      -  laser inhibited\n"
              "x1                    up        idle                1234.6 +- 3.4  ok          "
              "  3.0 h  -\n");
    const std::string empty = fleet_table({});
    EXPECT_TRUE(empty.starts_with("INSTRUMENT ")) << empty;
    EXPECT_EQ(std::count(empty.begin(), empty.end(), '\n'), 1) << "no rows: the header alone";
}

TEST(Fleet, TheAgeIsShownInAUnitThatFitsIt) {
    const auto age_column = [](double age_s) {
        FleetRow r;
        r.id = "x1";
        r.calibration_age_s = age_s;
        const std::string t = fleet_table({r});
        return t.substr(t.find('\n') + 1);
    };
    EXPECT_THAT(age_column(42), HasSubstr("  42 s  "));
    EXPECT_THAT(age_column(600), HasSubstr("  10 min  "));
    EXPECT_THAT(age_column(3 * 3600), HasSubstr("  3.0 h  "));
    EXPECT_THAT(age_column(3 * 86400), HasSubstr("  3.0 d  "));
}

TEST(Fleet, JsonGivesNullForWhatIsNotKnown) {
    Fleet f("homie");
    ASSERT_TRUE(f.take("homie/x1/$state", "alert"));
    ASSERT_TRUE(f.take("homie/x1/$name", "Station 1"));
    ASSERT_TRUE(f.take("homie/x1/calibration/s0", "1234.5"));
    ASSERT_TRUE(f.take("homie/x1/calibration/time", "2026-12-18T14:00:00Z"));
    ASSERT_TRUE(f.take("homie/x1/instrument/fault", "laser: interlock"));
    const boost::json::value v = boost::json::parse(fleet_json(f.rows(kT)));
    EXPECT_EQ(v, boost::json::parse(R"([{"id":"x1","name":"Station 1","link":"up","state":null,
        "s0_um":1234.5,"sigma_um":null,"verdict":null,"calibration_age_s":3600.0,
        "alarms":["fault: laser: interlock"]}])"));
    EXPECT_EQ(fleet_json({}), "[]\n");
}

TEST(ParseUtc, ReadsTheDaemonsTimesWithAnyDecimals) {
    EXPECT_EQ(parse_utc("2026-12-18T15:00:00Z"), kT);
    EXPECT_EQ(parse_utc("1970-01-01T00:00:00Z"), 0.0);
    EXPECT_EQ(parse_utc("2000-02-29T00:00:00Z"), 951782400.0);
    EXPECT_DOUBLE_EQ(*parse_utc("2026-12-18T15:00:00.5Z"), kT + 0.5);
    EXPECT_NEAR(*parse_utc("2026-12-18T15:00:00.123456Z"), kT + 0.123456, 1e-6);
}

TEST(ParseUtc, RefusesWhatIsNotAnIsoUtcTime) {
    for (const char* bad :
         {"", "2026-12-18T15:00:00", "2026-12-18T15:00:00+01:00", "2026-12-18 15:00:00Z",
          "2026-13-18T15:00:00Z", "2026-12-32T15:00:00Z", "2026-12-18T24:00:00Z",
          "2026-12-18T15:60:00Z", "2026-12-18T15:00:00.1aZ", "26-12-18T15:00:00Z", "yesterday",
          "2026-12-18T15:00:00ZZ"}) {
        EXPECT_EQ(parse_utc(bad), std::nullopt) << "'" << bad << "'";
    }
}

}  // namespace
}  // namespace lidar::mqtt
