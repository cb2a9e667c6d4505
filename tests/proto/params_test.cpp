// The typed parameter helpers: values, and -32602 errors that name the parameter.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <boost/json.hpp>
#include <cstdint>
#include <lidar/proto/params.hpp>
#include <limits>

namespace lidar::proto {
namespace {

namespace json = boost::json;

template <class T>
std::string error_of(const Result<T>& r) {
    EXPECT_FALSE(r.ok());
    if (r.ok()) return "";
    EXPECT_EQ(r.error().code, kInvalidParams);
    return r.error().message;
}

const json::value kParams = json::parse(R"({"position_um":12.5,"axis":"z","shots":100,
    "big":1e3,"half":2.5,"neg":-1,"name":7,"record":false,"z_m":[10,100.5],"bad_list":[1,"x"],
    "events":["fault","state.changed"],"nothing":null,"target":"best"})");

TEST(Params, Numbers) {
    EXPECT_EQ(get_number(kParams, "position_um").value(), 12.5);
    EXPECT_EQ(get_number(kParams, "shots").value(), 100.0) << "integers are numbers";
    EXPECT_EQ(error_of(get_number(kParams, "missing_um")), "missing parameter 'missing_um'");
    EXPECT_EQ(error_of(get_number(kParams, "axis")),
              "parameter 'axis' must be a number, got string");
    EXPECT_FALSE(get_optional_number(kParams, "absent").value().has_value());
    EXPECT_FALSE(get_optional_number(kParams, "nothing").value().has_value()) << "null is absent";
    EXPECT_EQ(error_of(get_number(json::parse("{\"x\":1e999}"), "x")),
              "parameter 'x' must be a finite number");
}

TEST(Params, Integers) {
    EXPECT_EQ(get_integer(kParams, "shots", 1, 1000000).value(), 100);
    EXPECT_EQ(get_integer(kParams, "big", 1, 1000000).value(), 1000) << "1e3 is whole";
    EXPECT_EQ(error_of(get_integer(kParams, "half", 1, 10)),
              "parameter 'half' must be a whole number, got 2.5");
    EXPECT_EQ(error_of(get_integer(kParams, "neg", 1, 10)),
              "parameter 'neg' must be in [1, 10], got -1");
    EXPECT_EQ(error_of(get_optional_operation(kParams, "neg")),
              "parameter 'neg' must be at least 1, got -1");
    EXPECT_EQ(error_of(get_integer(kParams, "axis", 1, 10)),
              "parameter 'axis' must be an integer, got string");
}

// Found while writing the range check of the proto_message fuzz target (its regression
// input: tests/fuzz/corpus/proto_message/regression-uint64-negative-range): 2^64 - 1 came
// back as -1 from a range [-10, -1].
TEST(Params, NumbersBeyondInt64AreOutsideEveryRange) {
    const json::value huge = json::parse(R"({"u":18446744073709551615,"v":9223372036854775808})");
    EXPECT_EQ(error_of(get_integer(huge, "u", -10, -1)), "parameter 'u' must be at most -1");
    EXPECT_EQ(error_of(get_integer(huge, "v", std::numeric_limits<std::int64_t>::min(), 0)),
              "parameter 'v' must be at most 0");
    EXPECT_EQ(error_of(get_integer(huge, "u", 1, std::numeric_limits<std::int64_t>::max())),
              "parameter 'u' must be at most 9223372036854775807");
}

TEST(Params, StringsChoicesBooleansArrays) {
    EXPECT_EQ(get_string(kParams, "axis").value(), "z");
    EXPECT_EQ(error_of(get_string(kParams, "name")),
              "parameter 'name' must be a string, got number");
    EXPECT_EQ(error_of(get_optional_choice(kParams, "target", {"infinity", "max-capture"})),
              "parameter 'target' must be one of infinity, max-capture, got 'best'");
    EXPECT_EQ(get_optional_choice(kParams, "axis", {"x", "y", "z"}).value(), "z");
    EXPECT_EQ(get_optional_bool(kParams, "record").value(), false);
    EXPECT_EQ(error_of(get_optional_bool(kParams, "axis")),
              "parameter 'axis' must be a boolean, got string");
    EXPECT_EQ(get_number_array(kParams, "z_m").value(), (std::vector<double>{10.0, 100.5}));
    EXPECT_EQ(error_of(get_number_array(kParams, "bad_list")),
              "parameter 'bad_list' item 1 must be a number, got string");
    EXPECT_EQ(error_of(get_number_array(kParams, "axis")),
              "parameter 'axis' must be an array of numbers, got string");
    EXPECT_EQ(get_optional_string_array(kParams, "events").value(),
              (std::vector<std::string>{"fault", "state.changed"}));
}

TEST(Params, ParamsMustBeNamed) {
    const json::value positional = json::parse("[1200]");
    EXPECT_EQ(error_of(get_number(positional, "position_um")),
              "params must be an object (named parameters), got array");
    EXPECT_EQ(error_of(check_params(positional, "stage.move", {"position_um"})),
              "params must be an object (named parameters), got array");
    EXPECT_EQ(error_of(get_number(nullptr, "position_um")), "missing parameter 'position_um'")
        << "absent params read as {}";
}

TEST(Params, UnknownParametersAreNamed) {
    EXPECT_TRUE(check_params(json::parse(R"({"axis":"z","position_um":1})"), "stage.move",
                             {"axis", "position_um"})
                    .ok());
    EXPECT_TRUE(check_params(nullptr, "status.get", {}).ok());
    EXPECT_EQ(error_of(check_params(json::parse(R"({"positon_um":1})"), "stage.move",
                                    {"axis", "position_um"})),
              "unknown parameter 'positon_um' (stage.move takes: axis, position_um)");
    EXPECT_EQ(error_of(check_params(json::parse(R"({"x":1})"), "status.get", {})),
              "unknown parameter 'x' (status.get takes none)");
}

}  // namespace
}  // namespace lidar::proto
