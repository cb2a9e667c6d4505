// parse_message and the serialisers: round trips, and every malformed input answered with
// the right JSON-RPC code and a message that names the problem.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <boost/json.hpp>
#include <new>
#include <lidar/proto/message.hpp>
#include <lidar/proto/methods.hpp>
#include <system_error>

#include "failing_allocation.hpp"

namespace lidar::proto {
namespace {

namespace json = boost::json;
using ::testing::HasSubstr;

template <class T>
T as(ParsedMessage m) {
    EXPECT_TRUE(std::holds_alternative<T>(m)) << "variant index " << m.index();
    if (!std::holds_alternative<T>(m)) return T{};
    return std::get<T>(std::move(m));
}

ParseFailure failure_of(std::string_view line) {
    return as<ParseFailure>(parse_message(line));
}

std::string without_newline(const std::string& line) {
    EXPECT_FALSE(line.empty());
    EXPECT_EQ(line.back(), '\n');
    EXPECT_EQ(line.find('\n'), line.size() - 1) << "exactly one line";
    return line.substr(0, line.size() - 1);
}

TEST(Codec, RequestRoundTrip) {
    const json::value params = {{"axis", "z"}, {"position_um", 1234.5}};
    const std::string line = request_line(7, "stage.move", params);
    EXPECT_EQ(
        line,
        R"({"jsonrpc":"2.0","id":7,"method":"stage.move","params":{"axis":"z","position_um":1234.5}})"
        "\n");
    const Request r = as<Request>(parse_message(without_newline(line)));
    EXPECT_EQ(r.id, json::value(7));
    EXPECT_EQ(r.method, "stage.move");
    EXPECT_EQ(r.params, params);
}

TEST(Codec, StringIdsAndAbsentParams) {
    const std::string line = request_line("abc", "status.get", nullptr);
    EXPECT_EQ(line, "{\"jsonrpc\":\"2.0\",\"id\":\"abc\",\"method\":\"status.get\"}\n");
    const Request r = as<Request>(parse_message(without_newline(line)));
    EXPECT_EQ(r.id, json::value("abc"));
    EXPECT_TRUE(r.params.is_null());
    const Request arr =
        as<Request>(parse_message(R"({"jsonrpc":"2.0","id":-9,"method":"m","params":[1,2]})"));
    EXPECT_EQ(arr.id, json::value(-9));
    EXPECT_TRUE(arr.params.is_array());
    const Request big = as<Request>(
        parse_message(R"({"jsonrpc":"2.0","id":18446744073709551615,"method":"m"})"));
    EXPECT_EQ(big.id, json::value(18446744073709551615ULL));
}

// An id is echoed back exactly, so one the parser can only hold as a double (a fraction,
// an exponent, beyond 64 bits, 1e999) is an invalid request answered with id null, and the
// method is not run.
TEST(Codec, IdsThatWouldNotComeBackUnchangedAreInvalid) {
    for (const std::string id : {"1.5", "1e999", "-1e999", "1180591620717411303424",
                                 "123456789012345678901", "1e3", "null", "true", "[1]"}) {
        SCOPED_TRACE(id);
        const auto f = as<ParseFailure>(
            parse_message(R"({"jsonrpc":"2.0","id":)" + id + R"(,"method":"laser.start"})"));
        EXPECT_EQ(f.error.code, kInvalidRequest);
        EXPECT_TRUE(f.id.is_null());
        EXPECT_NE(f.error.message.find("id must be"), std::string::npos) << f.error.message;
    }
}

TEST(Codec, NotificationRoundTrip) {
    const json::value params = {{"state", "armed"}, {"previous", "idle"}, {"reason", "laser.arm"}};
    const std::string line = notification_line("state.changed", params);
    const Notification n = as<Notification>(parse_message(without_newline(line)));
    EXPECT_EQ(n.method, "state.changed");
    EXPECT_EQ(n.params, params);
}

TEST(Codec, ResultAndErrorRoundTrip) {
    const json::value result = {{"version", "0.1.0"}, {"api", kApiVersion}};
    const Response ok = as<Response>(parse_message(without_newline(result_line("x", result))));
    EXPECT_TRUE(ok.ok());
    EXPECT_EQ(ok.id, json::value("x"));
    EXPECT_EQ(*ok.result, result);

    const json::value data = {{"operation", 4}};
    const Response busy = as<Response>(
        parse_message(without_newline(error_line(3, kBusy, "calibration 4 is running", data))));
    ASSERT_FALSE(busy.ok());
    EXPECT_EQ(busy.error->code, kBusy);
    EXPECT_EQ(busy.error->message, "calibration 4 is running");
    EXPECT_EQ(*busy.error->data, data);

    // An error to a request whose id could not be read goes with id null.
    const std::string unknown = error_line(nullptr, kParseError, "malformed JSON");
    EXPECT_THAT(unknown, HasSubstr("\"id\":null"));
    EXPECT_THAT(unknown, ::testing::Not(HasSubstr("data")));
    const Response r = as<Response>(parse_message(without_newline(unknown)));
    EXPECT_TRUE(r.id.is_null());
}

TEST(Codec, DevicesErrorsCarryTheErrorObject) {
    const std::error_code code = std::make_error_code(std::errc::timed_out);
    const RpcError e = device_error(code, "axis z: no answer from the controller");
    EXPECT_EQ(e.code, kDeviceError);
    EXPECT_EQ(e.message, "axis z: no answer from the controller");
    ASSERT_TRUE(e.data);
    EXPECT_EQ(*e.data, json::value({{"message", "axis z: no answer from the controller"},
                                    {"category", "generic"},
                                    {"code", static_cast<int>(std::errc::timed_out)}}));
}

TEST(Codec, NumbersAreWrittenReadablyAndReadBackExactly) {
    const json::value v = {1.5, 0.1, 100.0, -2.5e-7, 1e300, 42, -3};
    EXPECT_EQ(to_json(v), "[1.5,0.1,100.0,-2.5e-07,1e+300,42,-3]");
    EXPECT_EQ(json::parse(to_json(v)), v) << "kinds and values survive";
    // JSON has no infinities: they are written as null rather than as invalid text.
    EXPECT_EQ(to_json(json::value(std::numeric_limits<double>::infinity())), "null");
    EXPECT_EQ(to_json(json::value(std::nan(""))), "null");
    // Control characters and quotes are escaped, so a message is always one line.
    EXPECT_EQ(to_json(json::value("a\nb\"c")), R"("a\nb\"c")");
}

TEST(Codec, EveryByteIsEscapedAsJsonRequiresAndReadsBack) {
    std::string all;
    for (int c = 1; c < 0x80; ++c) all += static_cast<char>(c);
    all += "\xC3\xA9\xE2\x82\xAC";  // UTF-8 passes through
    const std::string text = to_json(json::value(all));
    EXPECT_EQ(text.find('\n'), std::string::npos);
    EXPECT_THAT(text, HasSubstr(R"(\u0001\u0002)"));
    EXPECT_THAT(text, HasSubstr(R"(\b\t\n\u000b\f\r)"));
    EXPECT_THAT(text, HasSubstr(R"( !\"#)"));
    EXPECT_THAT(text, HasSubstr(R"([\\])"));
    EXPECT_EQ(json::parse(text), json::value(all));
    // Escapes at either end of a string, and strings with nothing else.
    EXPECT_EQ(to_json(json::value("\"")), R"("\"")");
    EXPECT_EQ(to_json(json::value("\\x\\")), R"("\\x\\")");
    EXPECT_EQ(to_json(json::value("")), R"("")");
}

TEST(Codec, AFailedAppendLeavesTheStringAsItWas) {
    json::array big;
    for (int i = 0; i < 2000; ++i) big.push_back(json::value("item " + std::to_string(i)));
    const std::string expected = "PREFIX:" + to_json(big);
    bool completed = false;
    for (int n = 0; n < 64 && !completed; ++n) {
        std::string out = "PREFIX:";
        out.reserve(8);
        lidar::test::fail_allocation_after(n);
        try {
            append_json(out, big);
            completed = true;
            EXPECT_EQ(out, expected);
        } catch (const std::bad_alloc&) {
            EXPECT_EQ(out, "PREFIX:") << "after failing allocation " << n;
        }
        lidar::test::fail_allocation_after(-1);
    }
    EXPECT_TRUE(completed);
}

TEST(Codec, ShortenedValuesInMessagesStayValidUtf8) {
    std::string version;
    for (int i = 0; i < 50; ++i) version += "\xC3\xA9";  // U+00E9, two bytes each
    const ParseFailure f =
        failure_of(R"({"jsonrpc":")" + version + R"(","id":1,"method":"status.get"})");
    EXPECT_EQ(f.error.code, kInvalidRequest);
    EXPECT_THAT(f.error.message, HasSubstr("..."));
    const std::string reply = error_line(f.id, f.error);
    // parse_message rejects invalid UTF-8: the reply reads back.
    const Response r = as<Response>(parse_message(without_newline(reply)));
    EXPECT_EQ(r.error->message, f.error.message);
}

TEST(Codec, LargeValuesAndAppendingKeepEveryByte) {
    // Far more than the writer's first allocation, with escapes spread through it.
    json::object big;
    for (int i = 0; i < 500; ++i)
        big["key " + std::to_string(i)] =
            json::array{i, i * 0.25, std::string(static_cast<std::size_t>(i % 40), 'x') + "\t"};
    const std::string text = to_json(big);
    EXPECT_GT(text.size(), 20'000U);
    EXPECT_EQ(json::parse(text), json::value(big));

    std::string out = "prefix ";
    append_json(out, json::value({{"a", 1}}));
    append_json_string(out, "q\"");
    EXPECT_EQ(out, R"(prefix {"a":1}"q\"")");

    // The longest doubles and integers are written whole.
    const json::value extremes = {-2.2250738585072014e-308, -1.7976931348623157e308,
                                  std::numeric_limits<std::int64_t>::min(),
                                  std::numeric_limits<std::uint64_t>::max()};
    EXPECT_EQ(to_json(extremes),
              "[-2.2250738585072014e-308,-1.7976931348623157e+308,-9223372036854775808,"
              "18446744073709551615]");
}

TEST(Codec, TrailingCarriageReturnAndWhitespaceAreAccepted) {
    EXPECT_EQ(
        as<Request>(parse_message("  {\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"m\"} \r")).method,
        "m");
}

struct Malformed {
    std::string line;
    int code;
    std::string message;   // a part of the message
    bool id_kept = false;  // the failure carries the request's id (1)
};

void PrintTo(const Malformed& m, std::ostream* os) {
    *os << m.line;
}

class MalformedInput : public ::testing::TestWithParam<Malformed> {};

TEST_P(MalformedInput, GivesTheRightCodeAndNamesTheProblem) {
    const Malformed& m = GetParam();
    const ParseFailure f = failure_of(m.line);
    EXPECT_EQ(f.error.code, m.code) << m.line;
    EXPECT_THAT(f.error.message, HasSubstr(m.message)) << m.line;
    if (m.id_kept) {
        EXPECT_EQ(f.id, json::value(1)) << m.line;
    } else {
        EXPECT_TRUE(f.id.is_null()) << m.line;
    }
    // The answer is itself a valid error response.
    const Response r = as<Response>(parse_message(without_newline(error_line(f.id, f.error))));
    EXPECT_EQ(r.error->code, m.code);
}

INSTANTIATE_TEST_SUITE_P(
    Codec, MalformedInput,
    ::testing::Values(
        Malformed{R"({"jsonrpc":"2.0","id":1,"method":"m")", kParseError,
                  "ends inside a JSON value"},
        Malformed{R"({"jsonrpc":"2.0","id":1,"method":tru})", kParseError,
                  "malformed JSON at byte 33"},
        Malformed{R"({"jsonrpc":"2.0","id":1,"method":"m"} {})", kParseError,
                  "unexpected text after the JSON value at byte 38"},
        Malformed{"", kParseError, "empty message"},
        Malformed{"{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"\xC3\x28\"}", kParseError,
                  "invalid UTF-8 at byte 34"},
        Malformed{"{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"\xED\xA0\x80\"}", kParseError,
                  "invalid UTF-8"},  // an encoded surrogate
        Malformed{"{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"\xC0\xAF\"}", kParseError,
                  "invalid UTF-8"},  // an overlong form
        Malformed{"{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"\xE2\x82\"}", kParseError,
                  "invalid UTF-8"},  // a truncated sequence
        Malformed{R"([{"jsonrpc":"2.0","id":1,"method":"m"}])", kInvalidRequest,
                  "must be a JSON object, got array (batch requests are not supported)"},
        Malformed{R"("status.get")", kInvalidRequest, "must be a JSON object, got string"},
        Malformed{R"(42)", kInvalidRequest, "must be a JSON object, got number"},
        Malformed{R"({"id":1,"method":"m"})", kInvalidRequest, "missing \"jsonrpc\": \"2.0\"",
                  true},
        Malformed{R"({"jsonrpc":"1.0","id":1,"method":"m"})", kInvalidRequest,
                  "\"jsonrpc\" must be \"2.0\", got \"1.0\"", true},
        Malformed{R"({"jsonrpc":2,"id":1,"method":"m"})", kInvalidRequest,
                  "\"jsonrpc\" must be \"2.0\", got 2", true},
        Malformed{R"({"jsonrpc":"2.0","id":true,"method":"m"})", kInvalidRequest,
                  "id must be a string or an integer, got boolean"},
        Malformed{R"({"jsonrpc":"2.0","id":null,"method":"m"})", kInvalidRequest,
                  "id must be a string or an integer, got null"},
        Malformed{R"({"jsonrpc":"2.0","id":{"a":1},"method":"m"})", kInvalidRequest,
                  "id must be a string or an integer, got object"},
        Malformed{R"({"jsonrpc":"2.0","id":[1],"method":"m"})", kInvalidRequest,
                  "id must be a string or an integer, got array"},
        Malformed{R"({"jsonrpc":"2.0","id":1})", kInvalidRequest, "missing method", true},
        Malformed{R"({"jsonrpc":"2.0","id":1,"method":5})", kInvalidRequest,
                  "method must be a string, got number", true},
        Malformed{R"({"jsonrpc":"2.0","id":1,"method":""})", kInvalidRequest,
                  "method must not be empty", true},
        Malformed{R"({"jsonrpc":"2.0","id":1,"method":"m","params":"x"})", kInvalidRequest,
                  "params must be an object or an array, got string", true},
        Malformed{R"({"jsonrpc":"2.0","id":1,"method":"m","params":3})", kInvalidRequest,
                  "params must be an object or an array, got number", true},
        Malformed{R"({"jsonrpc":"2.0","method":"m","params":null})", kInvalidRequest,
                  "params must be an object or an array, got null"},
        Malformed{R"({"jsonrpc":"2.0","id":1,"result":1,"error":{"code":1,"message":"x"}})",
                  kInvalidRequest, "both result and error", true},
        Malformed{R"({"jsonrpc":"2.0","id":1,"error":{"code":"x","message":"x"}})", kInvalidRequest,
                  "error.code must be an integer", true},
        Malformed{R"({"jsonrpc":"2.0","result":1})", kInvalidRequest,
                  "a response must have an id"}));

}  // namespace
}  // namespace lidar::proto
