// lidarctl's command table (tools/lidarctl/commands.hpp) against the daemon's method registry,
// built as main() builds it on simulated hardware: every command calls a method the daemon
// has, awaits it as the method completes, and each of its options and arguments sets a
// parameter of that method, of a matching type. A command without a method (fleet) talks to
// no daemon: it awaits nothing and its options set no parameter.
#include "commands.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <lidar/config/config.hpp>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "daemon_methods.hpp"
#include "test_support.hpp"

namespace lidar::ctl_test {
namespace {

using daemon::testing::DaemonMethods;

// The JSON type a binding sends.
proto::ParamType sent_type(ctl::ValueKind kind) {
    switch (kind) {
        case ctl::ValueKind::text:
            return proto::ParamType::string;
        case ctl::ValueKind::number:
            return proto::ParamType::number;
        case ctl::ValueKind::count:
            return proto::ParamType::integer;
        case ctl::ValueKind::numbers:
            return proto::ParamType::number_array;
        case ctl::ValueKind::texts:
            return proto::ParamType::string_array;
        case ctl::ValueKind::off:
            return proto::ParamType::boolean;
    }
    return proto::ParamType::string;
}

class LidarctlCommands : public ::testing::Test {
  protected:
    daemon::test::ScratchDir dir_;
    DaemonMethods daemon_{config::default_config(), dir_.path()};
};

TEST_F(LidarctlCommands, EachCommandCallsAMethodOfTheDaemonAsItCompletes) {
    ASSERT_FALSE(ctl::commands().empty());
    std::set<std::string_view> names;
    for (const ctl::Command& c : ctl::commands()) {
        EXPECT_TRUE(names.insert(c.name).second) << c.name << ": listed twice";
        EXPECT_NE(c.run, nullptr) << c.name;
        if (c.method.empty()) {
            EXPECT_EQ(c.completion, proto::Completion::reply)
                << "lidarctl " << c.name << " calls no method, so it can await none";
            continue;
        }
        const proto::MethodSpec* m = daemon_.methods().find(c.method);
        if (m == nullptr) {
            ADD_FAILURE() << "lidarctl " << c.name << " calls " << c.method
                          << ", which lidar-focusd does not have";
            continue;
        }
        EXPECT_EQ(c.completion, m->completion)
            << "lidarctl " << c.name << " awaits " << c.method << " otherwise than it completes";
    }
}

TEST_F(LidarctlCommands, EachOptionAndArgumentSetsAParameterOfItsMethod) {
    for (const ctl::Command& c : ctl::commands()) {
        const proto::MethodSpec* m = daemon_.methods().find(c.method);
        if (m == nullptr) continue;  // the test above reports it
        std::set<std::string_view> sources;
        std::set<std::string_view> params;
        for (const ctl::Binding& b : c.bindings) {
            if (b.source.empty()) continue;
            const std::string what = "lidarctl " + std::string(c.name) + " " +
                                     std::string(b.source) + " -> " + std::string(b.param);
            EXPECT_TRUE(sources.insert(b.source).second) << what << ": bound twice";
            EXPECT_TRUE(params.insert(b.param).second) << what << ": parameter set twice";
            EXPECT_NE(c.usage.find(b.source), std::string_view::npos)
                << what << ": not in the usage '" << c.usage << "'";
            const proto::ParamSpec* p = m->param(b.param);
            if (p == nullptr) {
                ADD_FAILURE() << what << ": " << c.method << " has no such parameter";
                continue;
            }
            EXPECT_EQ(sent_type(b.kind), p->type)
                << what << ": sends " << proto::describe(sent_type(b.kind)) << ", " << c.method
                << " takes " << proto::describe(p->type);
            if (!b.is_option()) {
                EXPECT_FALSE(b.kind == ctl::ValueKind::off) << what << ": a flag is an option";
            }
        }
        // A parameter that the daemon requires has an option or argument.
        for (const proto::ParamSpec& p : m->params) {
            if (!p.required) continue;
            EXPECT_TRUE(params.count(p.name) > 0) << "lidarctl " << c.name << ": nothing sets "
                                                  << c.method << "'s required " << p.name;
        }
    }
}

TEST_F(LidarctlCommands, ACommandWithoutAMethodTakesOnlyOptionsBoundToNothing) {
    std::set<std::string_view> local;
    for (const ctl::Command& c : ctl::commands()) {
        if (!c.method.empty()) continue;
        local.insert(c.name);
        for (const ctl::Binding& b : c.bindings) {
            if (b.source.empty()) continue;
            const std::string what =
                "lidarctl " + std::string(c.name) + " " + std::string(b.source);
            EXPECT_TRUE(b.is_option()) << what << ": a command without a method takes options only";
            EXPECT_TRUE(b.param.empty()) << what << ": bound to " << b.param << " of no method";
            EXPECT_NE(c.usage.find(b.source), std::string_view::npos)
                << what << ": not in the usage '" << c.usage << "'";
        }
    }
    EXPECT_EQ(local.count("fleet"), 1U) << "lidarctl fleet asks an MQTT broker, not the daemon";
}

TEST_F(LidarctlCommands, TheTargetModesAreTheDaemons) {
    const std::vector<std::string> modes(ctl::target_modes().begin(), ctl::target_modes().end());
    for (const std::string_view method : {"focus.calibrate", "focus.set_target"}) {
        const proto::MethodSpec* m = daemon_.methods().find(method);
        ASSERT_NE(m, nullptr) << method;
        ASSERT_NE(m->param("target"), nullptr) << method;
        EXPECT_EQ(m->param("target")->choices, modes) << method;
    }
}

}  // namespace
}  // namespace lidar::ctl_test
