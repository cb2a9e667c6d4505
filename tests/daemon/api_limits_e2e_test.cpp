// lidar-focusd end to end against clients that are slow, silent, flooding or lying: TCP
// clients never take the local operator's place, unfinished lines and silent read-only
// sessions time out, wrong tokens are slowed and locked out, and no request or client can
// make the daemon hold unbounded memory.
#include <gtest/gtest.h>

#include <sys/socket.h>

#include <boost/json.hpp>
#include <cerrno>
#include <fstream>
#include <chrono>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "e2e_support.hpp"

namespace {

using namespace lidar::e2e;
namespace json = boost::json;
using namespace std::chrono_literals;

std::vector<std::string> tcp_args(int port, std::vector<std::string> more = {}) {
    std::vector<std::string> a = {"--set", "api.tcp_enabled=true", "--set",
                                  "api.tcp_port=" + std::to_string(port)};
    a.insert(a.end(), more.begin(), more.end());
    return a;
}

// How much the daemon may grow while it serves a client that does not read: a few queues
// of 8 MiB and the buffers of the requests in flight. Under AddressSanitizer (the asan
// preset builds these tests too) freed memory waits in a 256 MB quarantine before it is
// reused, so resident memory grows by about that much whatever the daemon does; without
// the bound the daemon grew by more than a gigabyte.
#if defined(__SANITIZE_ADDRESS__)
constexpr long kMemorySlackKb = 320L * 1024L;
#else
constexpr long kMemorySlackKb = 64L * 1024L;
#endif

std::size_t count_of(const std::string& text, const std::string& what) {
    std::size_t n = 0;
    for (auto pos = text.find(what); pos != std::string::npos; pos = text.find(what, pos + 1)) ++n;
    return n;
}

// 64 idle TCP connections once filled max_clients and locked the Unix-socket operator out.
TEST(ApiLimits, TcpClientsNeverTakeTheOperatorsPlace) {
    const int port = free_tcp_port();
    Daemon d(temp_dir("limits-tcp"),
             tcp_args(port, {"--set", "api.max_tcp_clients_per_address=64"}));
    std::vector<std::unique_ptr<Client>> idle;
    for (int i = 0; i < 64; ++i) idle.push_back(std::make_unique<Client>(port));
    std::this_thread::sleep_for(300ms);
    // Those past max_tcp_clients (16) are told so and closed.
    std::size_t refused = 0;
    for (auto& c : idle) refused += c->closed_by_peer(50ms) ? 1U : 0U;
    EXPECT_EQ(refused, 64U - 16U);
    Client local(d.socket());
    ASSERT_TRUE(local.connected());
    EXPECT_TRUE(local.call("status.get").contains("result")) << d.log();
    EXPECT_TRUE(local.call("laser.arm").contains("result"));
    EXPECT_EQ(d.terminate(), 0);
}

TEST(ApiLimits, OneAddressGetsAtMostItsShareOfTcpSessions) {
    const int port = free_tcp_port();
    Daemon d(temp_dir("limits-per-address"), tcp_args(port));
    std::vector<std::unique_ptr<Client>> clients;
    for (int i = 0; i < 8; ++i) clients.push_back(std::make_unique<Client>(port));
    std::this_thread::sleep_for(300ms);
    std::size_t refused = 0;
    for (auto& c : clients) refused += c->closed_by_peer(50ms) ? 1U : 0U;
    EXPECT_EQ(refused, 8U - 4U);  // api.max_tcp_clients_per_address = 4
    EXPECT_EQ(d.terminate(), 0);
}

// A slowloris client (1 byte at a time, never a whole line) is closed after line_timeout_s;
// a silent read-only TCP session after tcp_idle_timeout_s.
TEST(ApiLimits, UnfinishedLinesAndSilentReadOnlySessionsTimeOut) {
    const int port = free_tcp_port();
    Daemon d(temp_dir("limits-slow"),
             tcp_args(port, {"--set", "api.line_timeout_s=1", "--set", "api.tcp_idle_timeout_s=2"}));
    Client slow(d.socket());
    ASSERT_TRUE(slow.connected()) << d.log();
    const std::string request = R"({"jsonrpc":"2.0","id":1,"method":"status.get"})";
    bool closed = false;
    for (std::size_t i = 0; i < request.size() && i < 12 && !closed; ++i) {
        slow.send_raw(request.substr(i, 1));
        closed = slow.closed_by_peer(300ms);
    }
    EXPECT_TRUE(closed || slow.closed_by_peer(2s)) << d.log();
    Client silent(port);
    ASSERT_TRUE(silent.connected());
    EXPECT_TRUE(silent.call("status.get").contains("result"));
    EXPECT_TRUE(silent.closed_by_peer(5s)) << d.log();
    // A Unix-socket client that keeps talking is not touched.
    Client local(d.socket());
    for (int i = 0; i < 6; ++i) {
        ASSERT_TRUE(local.call("status.get").contains("result"));
        std::this_thread::sleep_for(500ms);
    }
    EXPECT_EQ(d.terminate(), 0);
}

// 5000 wrong tokens a second once went through at full speed: each wrong answer now comes
// after a second, a burst from one address locks it out (the right token too), and the log
// has a line per burst, not per attempt.
TEST(ApiLimits, WrongTokensAreSlowedAndLockTheAddressOut) {
    const auto dir = temp_dir("limits-token");
    fs::create_directories(dir);
    const auto token = dir / "token";
    { std::ofstream(token) << "0123456789abcdef0123\n"; }
    fs::permissions(token, fs::perms::owner_read | fs::perms::owner_write);
    const int port = free_tcp_port();
    Daemon d(dir, tcp_args(port, {"--set", "api.operator_token_file=" + token.string()}));
    std::vector<std::unique_ptr<Client>> clients;  // three of the four an address may have
    for (int i = 0; i < 3; ++i) clients.push_back(std::make_unique<Client>(port));
    json::object wrong;
    wrong["token"] = "not-the-token-at-all";
    const std::string line = lidar::proto::request_line(99, "session.authenticate", wrong);
    std::string burst;
    for (int i = 0; i < 50; ++i) burst += line;
    const auto t0 = std::chrono::steady_clock::now();
    for (auto& c : clients) c->send_raw(burst);
    // In 1.5 s each connection has had at most two answers.
    std::size_t answers = 0;
    for (auto& c : clients) {
        while (c->read_line(t0 + 1500ms)) ++answers;
    }
    EXPECT_LE(answers, 6U);
    // After ten failures (between three and four seconds with three connections) the
    // address is locked out: the right token is refused too.
    std::this_thread::sleep_for(3000ms);
    Client fresh(port);
    json::object right;
    right["token"] = "0123456789abcdef0123";
    const auto r = fresh.call("session.authenticate", right, 15s);
    EXPECT_EQ(error_code(r), -32002) << json::serialize(r);
    EXPECT_NE(json::serialize(r).find("locked out"), std::string::npos) << json::serialize(r);
    const std::string log = d.log();
    EXPECT_LE(count_of(log, "wrong operator token"), 3U) << log;
    EXPECT_EQ(count_of(log, "locked out for"), 1U) << log;
    // The local operator is never locked out.
    Client local(d.socket());
    EXPECT_TRUE(local.call("laser.arm").contains("result"));
    EXPECT_EQ(d.terminate(), 0);
}

TEST(ApiLimits, ModelEfficiencyIsBoundedAndAClientThatDoesNotReadIsDropped) {
    // Lines long enough for the largest request (16384 altitudes, about 0.2 MB).
    Daemon d(temp_dir("limits-efficiency"), {"--set", "api.max_message_bytes=1048576"});
    Client c(d.socket());
    ASSERT_TRUE(c.connected()) << d.log();
    json::array too_many;
    for (int i = 0; i < 16385; ++i) too_many.push_back(100.0 + i);
    json::object p;
    p["z_m"] = too_many;
    EXPECT_EQ(error_code(c.call("model.efficiency", p)), -32602);
    json::object bad;
    bad["z_m"] = json::array{100.0, -5.0};
    EXPECT_EQ(error_code(c.call("model.efficiency", bad)), -32602);
    // The largest request, 200 times, never read: about 80 MB of replies. The session is
    // dropped once 8 MiB wait for it, and the daemon stays small.
    too_many.pop_back();
    p["z_m"] = too_many;
    const std::string line = lidar::proto::request_line(5, "model.efficiency", p);
    Client greedy(d.socket());
    const long rss_before = d.rss_kb();
    bool dropped = false;
    std::size_t sent = 0;
    const auto until = std::chrono::steady_clock::now() + 20s;
    while (!dropped && std::chrono::steady_clock::now() < until) {
        const ssize_t n = ::send(greedy.fd(), line.data() + sent % line.size(),
                                 line.size() - sent % line.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
        if (n > 0) {
            sent += static_cast<std::size_t>(n);
        } else if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
            std::this_thread::sleep_for(10ms);
        } else {
            dropped = true;
        }
        if (sent >= 200 * line.size()) break;
    }
    std::this_thread::sleep_for(1s);
    EXPECT_TRUE(dropped || greedy.closed_by_peer(5s)) << d.log();
    EXPECT_LT(d.rss_kb() - rss_before, kMemorySlackKb) << "kB grown";
    EXPECT_TRUE(c.call("status.get").contains("result"));
    EXPECT_NE(d.log().find("dropped"), std::string::npos) << d.log();
    EXPECT_EQ(d.terminate(), 0);
}

// An id the server could not echo back unchanged is an invalid request: not run.
TEST(ApiLimits, AnIdThatCannotComeBackUnchangedDoesNotRunTheRequest) {
    Daemon d(temp_dir("limits-id"));
    Client c(d.socket());
    ASSERT_TRUE(c.connected()) << d.log();
    c.send_raw("{\"jsonrpc\":\"2.0\",\"id\":1e999,\"method\":\"laser.arm\"}\n");
    const auto r = c.response(0);
    EXPECT_EQ(error_code(r), -32600) << json::serialize(r);
    EXPECT_TRUE(r.at("id").is_null());
    EXPECT_FALSE(result(c.call("status.get")).at("laser").as_object().at("armed").as_bool());
    EXPECT_EQ(d.terminate(), 0);
}

}  // namespace
