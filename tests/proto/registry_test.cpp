// MethodRegistry: what add() refuses, how a call is checked before its handler runs (the
// error codes and messages the API documents), replies given at once and later, and Args.
#include <gtest/gtest.h>

#include <boost/json.hpp>
#include <lidar/proto/error_codes.hpp>
#include <lidar/proto/registry.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace lidar::proto {
namespace {

namespace json = boost::json;

Handler echo() {
    return at_once([](const json::object& params, const CallContext&) { return params; });
}

// The registry of a few methods shaped like the daemon's.
void add_examples(MethodRegistry& r) {
    r.add({.name = "version.get", .access = Access::read_only, .summary = "version"}, echo());
    r.add({.name = "stage.move",
           .completion = Completion::move_done,
           .summary = "move",
           .params = {param::string("axis"), param::number("position_um", param::required)}},
          echo());
    r.add({.name = "focus.history",
           .access = Access::read_only,
           .summary = "history",
           .params = {param::integer("limit", 1, 1000)}},
          echo());
    r.add({.name = "focus.cancel",
           .summary = "cancel",
           .params = {param::integer("operation", 1, std::numeric_limits<std::int64_t>::max())}},
          echo());
    r.add(
        {.name = "focus.set_target",
         .summary = "target",
         .params = {param::choice("target", {"infinity", "max-capture", "dynamic-range", "given-q"},
                                  param::required),
                    param::number("target_q_um")}},
        echo());
    r.add({.name = "model.efficiency",
           .access = Access::read_only,
           .summary = "eta",
           .params = {param::numbers("z_m", param::required), param::number("q_um")}},
          echo());
    r.add({.name = "events.subscribe",
           .access = Access::read_only,
           .summary = "events",
           .params = {param::strings("events")}},
          echo());
    r.add({.name = "sim.control",
           .summary = "sim",
           .params = {param::string("action", param::required), param::boolean("value"),
                      param::number_in("s", 0.0, 60.0)}},
          echo());
}

// The reply of one call that is answered at once.
Result<json::object> call(const MethodRegistry& r, std::string_view method, json::value params,
                          bool is_operator = true) {
    std::optional<Result<json::object>> answer;
    r.call(method, params, CallContext{7, is_operator, {}},
           [&](Result<json::object> result) { answer.emplace(std::move(result)); });
    EXPECT_TRUE(answer.has_value()) << method << ": no reply";
    if (!answer) return RpcError{kInternalError, "no reply", {}};
    return std::move(*answer);
}

std::string message_of(const Result<json::object>& r) {
    EXPECT_FALSE(r.ok());
    return r.ok() ? std::string() : r.error().message;
}

int code_of(const Result<json::object>& r) {
    return r.ok() ? 0 : r.error().code;
}

TEST(Registry, AddRefusesADuplicateAndKeepsTheOrder) {
    MethodRegistry r;
    add_examples(r);
    EXPECT_THROW(r.add({.name = "stage.move", .summary = "again"}, echo()), std::logic_error);
    std::vector<std::string> names;
    for (const MethodSpec* m : r.methods()) names.push_back(m->name);
    EXPECT_EQ(names,
              (std::vector<std::string>{"version.get", "stage.move", "focus.history",
                                        "focus.cancel", "focus.set_target", "model.efficiency",
                                        "events.subscribe", "sim.control"}));
    EXPECT_EQ(r.size(), names.size());
    ASSERT_NE(r.find("stage.move"), nullptr);
    EXPECT_TRUE(r.find("stage.move")->long_running());
    EXPECT_FALSE(r.find("stage.move")->read_only());
    EXPECT_TRUE(r.find("version.get")->read_only());
    EXPECT_EQ(r.find("stage.fly"), nullptr);
    ASSERT_NE(r.find("stage.move")->param("position_um"), nullptr);
    EXPECT_TRUE(r.find("stage.move")->param("position_um")->required);
    EXPECT_EQ(r.find("stage.move")->param("speed"), nullptr);
}

TEST(Registry, AddRefusesAMethodThatCannotBeServed) {
    MethodRegistry r;
    EXPECT_THROW(r.add({.name = "", .summary = "no name"}, echo()), std::logic_error);
    EXPECT_THROW(r.add({.name = "a.b", .summary = "no handler"}, Handler{}), std::logic_error);
    EXPECT_THROW(r.add({.name = "a.b",
                        .access = Access::read_only,
                        .completion = Completion::operation_done,
                        .summary = "a read-only session cannot own an operation"},
                       echo()),
                 std::logic_error);
    EXPECT_THROW(
        r.add(
            {.name = "a.b", .summary = "twice", .params = {param::number("x"), param::string("x")}},
            echo()),
        std::logic_error);
    EXPECT_THROW(
        r.add({.name = "a.b", .summary = "empty", .params = {param::integer("n", 2, 1)}}, echo()),
        std::logic_error);
    EXPECT_EQ(r.size(), 0U);
}

TEST(Registry, UnknownMethodWrongRoleAndParamsThatAreNoObject) {
    MethodRegistry r;
    add_examples(r);
    const auto unknown = call(r, "stage.fly", nullptr);
    EXPECT_EQ(code_of(unknown), kMethodNotFound);
    EXPECT_EQ(message_of(unknown), "unknown method 'stage.fly'");

    const auto read_only = call(r, "stage.move", json::object{{"position_um", 1.0}}, false);
    EXPECT_EQ(code_of(read_only), kNotPermitted);
    EXPECT_EQ(message_of(read_only),
              "stage.move needs the operator role: this TCP session is read-only "
              "(session.authenticate with the operator token)");
    EXPECT_TRUE(call(r, "focus.history", nullptr, false).ok()) << "read-only: any session";

    const auto array = call(r, "focus.history", json::array{1});
    EXPECT_EQ(code_of(array), kInvalidParams);
    EXPECT_EQ(message_of(array), "params must be an object");
}

TEST(Registry, ParamsAreCheckedAgainstTheSpec) {
    MethodRegistry r;
    add_examples(r);
    const auto check = [&](std::string_view method, std::string_view params) {
        const auto res = call(r, method, json::parse(params));
        EXPECT_EQ(code_of(res), kInvalidParams) << method << " " << params;
        return res.ok() ? std::string("(accepted)") : res.error().message;
    };
    EXPECT_EQ(check("stage.move", R"({"positon_um":1})"),
              "unknown parameter 'positon_um' (stage.move takes: axis, position_um)");
    EXPECT_EQ(check("version.get", R"({"x":1})"), "unknown parameter 'x' (version.get takes none)");
    EXPECT_EQ(check("stage.move", R"({"position_um":"1"})"),
              "parameter 'position_um' must be a number, got string");
    EXPECT_EQ(check("stage.move", R"({"axis":3,"position_um":1})"),
              "parameter 'axis' must be a string, got number");
    EXPECT_EQ(check("stage.move", R"({"axis":"z"})"), "missing parameter 'position_um'");
    EXPECT_EQ(check("stage.move", R"({"position_um":null})"), "missing parameter 'position_um'");
    EXPECT_EQ(check("focus.history", R"({"limit":0})"),
              "parameter 'limit' must be in [1, 1000], got 0");
    EXPECT_EQ(check("focus.history", R"({"limit":2.5})"),
              "parameter 'limit' must be a whole number, got 2.5");
    EXPECT_EQ(check("focus.history", R"({"limit":"5"})"),
              "parameter 'limit' must be an integer, got string");
    EXPECT_EQ(check("focus.cancel", R"({"operation":0})"),
              "parameter 'operation' must be at least 1, got 0");
    EXPECT_EQ(check("focus.set_target", R"({"target":"best"})"),
              "parameter 'target' must be one of infinity, max-capture, dynamic-range, given-q, "
              "got 'best'");
    EXPECT_EQ(check("focus.set_target", "{}"), "missing parameter 'target'");
    EXPECT_EQ(check("model.efficiency", R"({"z_m":[1,"2"]})"),
              "parameter 'z_m' item 1 must be a number, got string");
    EXPECT_EQ(check("model.efficiency", R"({"z_m":5})"),
              "parameter 'z_m' must be an array of numbers, got number");
    EXPECT_EQ(check("events.subscribe", R"({"events":["fault",1]})"),
              "parameter 'events' item 1 must be a string, got number");
    EXPECT_EQ(check("sim.control", R"({"action":"x","value":1})"),
              "parameter 'value' must be a boolean, got number");
    EXPECT_EQ(check("sim.control", R"({"action":"x","s":61})"),
              "parameter 's' must be in [0, 60], got 61");
    // The first problem in the spec's order is the one reported.
    EXPECT_EQ(check("stage.move", R"({"position_um":"x","axis":1})"),
              "parameter 'axis' must be a string, got number");
}

TEST(Registry, TheHandlerGetsTheParamsAndTheContext) {
    MethodRegistry r;
    CallContext seen;
    json::object got;
    r.add({.name = "a.b", .summary = "x", .params = {param::number("x")}},
          [&](const json::object& params, const CallContext& context, Reply reply) {
              seen = context;
              got = params;
              reply(json::object{{"ok", true}});
          });
    std::optional<Result<json::object>> answer;
    r.call("a.b", json::object{{"x", 2}}, CallContext{42, true, {}},
           [&](Result<json::object> res) { answer.emplace(std::move(res)); });
    ASSERT_TRUE(answer && answer->ok());
    EXPECT_EQ(seen.session, 42U);
    EXPECT_TRUE(seen.is_operator);
    EXPECT_EQ(got, (json::object{{"x", 2}}));
    // Absent params reach the handler as an empty object.
    EXPECT_TRUE(call(r, "a.b", nullptr).ok());
    EXPECT_TRUE(got.empty());
}

TEST(Registry, AHandlerMayReplyLater) {
    MethodRegistry r;
    Reply pending;
    r.add({.name = "slow.op", .summary = "x"}, [&](const json::object&, const CallContext&,
                                                   Reply reply) { pending = std::move(reply); });
    std::optional<Result<json::object>> answer;
    r.call("slow.op", nullptr, CallContext{1, true, {}},
           [&](Result<json::object> res) { answer.emplace(std::move(res)); });
    EXPECT_FALSE(answer.has_value());
    ASSERT_TRUE(pending);
    pending(RpcError{kBusy, "later", {}});
    ASSERT_TRUE(answer.has_value());
    EXPECT_EQ(code_of(*answer), kBusy);
}

TEST(Registry, ArgsReadTheCheckedParams) {
    const json::object p = json::parse(R"({"n":1e3,"big":18446744073709551615,"x":2,"s":"z",
        "b":false,"zs":[1,2.5],"names":["a","b"],"none":null})")
                               .as_object();
    const Args a(p);
    EXPECT_EQ(a.integer("n"), 1000);
    EXPECT_EQ(a.integer("big"), std::nullopt) << "not wrapped to a negative value";
    EXPECT_EQ(a.number("x"), 2.0);
    EXPECT_EQ(a.string("s"), "z");
    EXPECT_EQ(a.boolean("b"), false);
    EXPECT_EQ(a.numbers("zs"), (std::vector<double>{1.0, 2.5}));
    EXPECT_EQ(a.strings("names"), (std::vector<std::string>{"a", "b"}));
    EXPECT_EQ(a.number("none"), std::nullopt);
    EXPECT_EQ(a.number("absent"), std::nullopt);
    EXPECT_EQ(a.number("s"), std::nullopt) << "a string is not a number";
}

TEST(Registry, DescribeNamesTheTypesAsTheMessagesDo) {
    EXPECT_EQ(describe(ParamType::number), "a number");
    EXPECT_EQ(describe(ParamType::integer), "an integer");
    EXPECT_EQ(describe(ParamType::string_array), "an array of strings");
}

}  // namespace
}  // namespace lidar::proto
