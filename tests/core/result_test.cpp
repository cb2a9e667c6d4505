// core::Result: a value or an error, never both; the void case (a Status); and the aliases
// of the drivers and the API, which must stay the one template.
#include <gtest/gtest.h>

#include <lidar/core/result.hpp>
#include <lidar/drivers/result.hpp>
#include <lidar/proto/result.hpp>
#include <memory>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace lidar::core {
namespace {

struct TestError {
    int code = 0;
    std::string why;
};

using IntResult = Result<int, TestError>;
using TestStatus = Result<void, TestError>;

IntResult parse_digit(char c) {
    if (c < '0' || c > '9') return TestError{22, std::string("not a digit: ") + c};
    return c - '0';
}

TEST(CoreResult, HoldsTheValueItWasMadeWith) {
    const IntResult r = parse_digit('7');
    ASSERT_TRUE(r.ok());
    EXPECT_TRUE(static_cast<bool>(r));
    EXPECT_EQ(r.value(), 7);
}

TEST(CoreResult, HoldsTheErrorItWasMadeWith) {
    const IntResult r = parse_digit('x');
    ASSERT_FALSE(r.ok());
    EXPECT_FALSE(static_cast<bool>(r));
    EXPECT_EQ(r.error().code, 22);
    EXPECT_EQ(r.error().why, "not a digit: x");
}

TEST(CoreResult, MovesOutMoveOnlyValues) {
    Result<std::unique_ptr<std::string>, TestError> r = std::make_unique<std::string>("lens");
    ASSERT_TRUE(r.ok());
    EXPECT_EQ(*r.value(), "lens");
    std::unique_ptr<std::string> taken = std::move(r).value();
    ASSERT_NE(taken, nullptr);
    EXPECT_EQ(*taken, "lens");
}

TEST(CoreResult, ArrowReachesTheValuesMembers) {
    Result<std::vector<int>, TestError> r = std::vector<int>{1, 2, 3};
    EXPECT_EQ(r->size(), 3U);
    r->push_back(4);
    EXPECT_EQ(r.value().back(), 4);
    const auto& cr = r;
    EXPECT_EQ(cr->front(), 1);
}

TEST(CoreResult, CopiesAreIndependent) {
    IntResult a = TestError{5, "five"};
    IntResult b = a;
    a = 3;
    ASSERT_TRUE(a.ok());
    EXPECT_EQ(a.value(), 3);
    ASSERT_FALSE(b.ok());
    EXPECT_EQ(b.error().why, "five");
}

TEST(CoreResult, VoidResultIsOkByDefaultAndOtherwiseCarriesTheError) {
    const TestStatus fine;
    EXPECT_TRUE(fine.ok());
    EXPECT_TRUE(static_cast<bool>(fine));
    const TestStatus failed = TestError{1, "no"};
    ASSERT_FALSE(failed.ok());
    EXPECT_EQ(failed.error().why, "no");
    EXPECT_TRUE((std::is_same_v<TestStatus::value_type, void>));
}

TEST(CoreResult, DriversAndProtoResultsAreTheCoreTemplate) {
    EXPECT_TRUE((std::is_same_v<drivers::Result<int>, Result<int, drivers::Error>>));
    EXPECT_TRUE((std::is_same_v<drivers::Status, Result<void, drivers::Error>>));
    EXPECT_TRUE((std::is_same_v<proto::Result<int>, Result<int, proto::RpcError>>));
    EXPECT_TRUE((std::is_same_v<proto::Status, Result<void, proto::RpcError>>));

    const drivers::Result<double> d = drivers::make_error(drivers::errc::timeout, "axis z: late");
    ASSERT_FALSE(d.ok());
    EXPECT_EQ(d.error().code, drivers::errc::timeout);
    const drivers::Status s;
    EXPECT_TRUE(s.ok());
}

// Deduction through the alias: a function template over drivers::Result<T> still takes the
// core type.
template <class T>
T value_or(const drivers::Result<T>& r, T fallback) {
    return r.ok() ? r.value() : fallback;
}

TEST(CoreResult, FunctionTemplatesDeduceThroughTheAliases) {
    const Result<int, drivers::Error> ok = 4;
    const Result<int, drivers::Error> bad = drivers::make_error(drivers::errc::busy, "busy");
    EXPECT_EQ(value_or(ok, -1), 4);
    EXPECT_EQ(value_or(bad, -1), -1);
}

}  // namespace
}  // namespace lidar::core
