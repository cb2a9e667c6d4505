#pragma once
// The end-to-end test harness: the real lidar-focusd binary as a child process on a
// temporary socket and state directory, and a JSON-RPC client that talks to it exactly as
// lidarctl does. Shared by the end-to-end test files of daemon_e2e_tests.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <boost/json.hpp>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <lidar/proto/message.hpp>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "../support/resident_memory.hpp"

namespace lidar::e2e {

namespace json = boost::json;
namespace fs = std::filesystem;
using namespace std::chrono_literals;

inline int free_tcp_port() {
    const int s = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    bind(s, reinterpret_cast<sockaddr*>(&a), sizeof a);
    socklen_t len = sizeof a;
    getsockname(s, reinterpret_cast<sockaddr*>(&a), &len);
    close(s);
    return ntohs(a.sin_port);
}

// The simulated clock of every daemon these tests start (a test may set its own): device
// time runs this many times faster than real time, for the stage, the trigger and the
// digitizer alike. Durations the tests configure (settle_s, cycle_s, velocities) are
// device time; those they wait for are real time.
inline constexpr int kTimeScale = 20;

// For tests that need a calibration to succeed, not to be as accurate as the default
// budget makes it: a fifth of its shots (a fit sigma about twice the default one).
inline std::vector<std::string> quick_calibration() {
    return {"--set", "calibration.budget_shots=40000"};
}

// The daemon as a child process.
class Daemon {
  public:
    Daemon(fs::path dir, std::vector<std::string> extra = {}) : dir_(std::move(dir)) {
        fs::create_directories(dir_);
        socket_ = (dir_ / "api.sock").string();
        std::vector<std::string> argv = {std::string(LIDAR_BIN_DIR) + "/lidar-focusd",
                                         "--simulate",
                                         "--socket",
                                         socket_,
                                         "--state-dir",
                                         (dir_ / "state").string(),
                                         "--set",
                                         "sim.time_scale=" + std::to_string(kTimeScale)};
        argv.insert(argv.end(), extra.begin(), extra.end());
        // A test that gives its own configuration file runs it instead of the default.
        if (std::find(extra.begin(), extra.end(), "--config") != extra.end())
            argv.erase(argv.begin() + 1);
        const std::string log = (dir_ / "daemon.log").string();
        pid_ = fork();
        if (pid_ == 0) {
            const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
            dup2(fd, STDERR_FILENO);
            dup2(fd, STDOUT_FILENO);
            std::vector<char*> args;
            for (auto& a : argv) args.push_back(a.data());
            args.push_back(nullptr);
            execv(args[0], args.data());
            _exit(127);
        }
        // Until it accepts: a socket file left by a killed run may be there before it listens.
        for (int i = 0; i < 300 && !accepts(socket_); ++i) std::this_thread::sleep_for(20ms);
    }
    ~Daemon() { kill_now(); }
    int terminate(std::chrono::milliseconds limit = 20s) {
        if (pid_ <= 0) return -1;
        ::kill(pid_, SIGTERM);
        const auto until = std::chrono::steady_clock::now() + limit;
        int status = 0;
        while (std::chrono::steady_clock::now() < until) {
            if (waitpid(pid_, &status, WNOHANG) == pid_) {
                pid_ = -1;
                return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
            }
            std::this_thread::sleep_for(20ms);
        }
        kill_now();
        return -2;
    }
    void kill_now() {
        if (pid_ <= 0) return;
        ::kill(pid_, SIGKILL);
        int status = 0;
        waitpid(pid_, &status, 0);
        pid_ = -1;
    }
    const std::string& socket() const { return socket_; }
    std::string log() const {
        std::ifstream in(dir_ / "daemon.log");
        return std::string(std::istreambuf_iterator<char>(in), {});
    }
    const fs::path& dir() const { return dir_; }
    pid_t pid() const { return pid_; }
    // The daemon's resident memory in kB, 0 if unknown.
    long rss_kb() const { return lidar::testing::resident_kb(pid_); }

  private:
    static bool accepts(const std::string& path) {
        const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
        sockaddr_un a{};
        a.sun_family = AF_UNIX;
        std::snprintf(a.sun_path, sizeof a.sun_path, "%s", path.c_str());
        const bool ok = ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
        ::close(fd);
        return ok;
    }

    fs::path dir_;
    std::string socket_;
    pid_t pid_ = -1;
};

// A JSON-RPC client over a Unix or TCP socket.
class Client {
  public:
    explicit Client(const std::string& path) {
        fd_ = ::socket(AF_UNIX, SOCK_STREAM, 0);
        sockaddr_un a{};
        a.sun_family = AF_UNIX;
        std::snprintf(a.sun_path, sizeof a.sun_path, "%s", path.c_str());
        connected_ = ::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
    }
    explicit Client(int tcp_port) {
        fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
        sockaddr_in a{};
        a.sin_family = AF_INET;
        a.sin_port = htons(static_cast<std::uint16_t>(tcp_port));
        a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        connected_ = ::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
    }
    ~Client() { close(fd_); }
    bool connected() const { return connected_; }
    void shut_down_sending() { ::shutdown(fd_, SHUT_WR); }
    void close_now() {
        ::close(fd_);
        fd_ = -1;
    }
    void send_raw(const std::string& bytes) {
        // MSG_NOSIGNAL: a daemon that closes the connection fails the test, it does not kill it.
        ASSERT_EQ(::send(fd_, bytes.data(), bytes.size(), MSG_NOSIGNAL),
                  static_cast<ssize_t>(bytes.size()));
    }
    // Sends a request and returns its response (notifications meanwhile are kept).
    json::object call(const std::string& method, json::object params = {},
                      std::chrono::milliseconds limit = 10s) {
        const std::int64_t id = next_id_++;
        send_raw(lidar::proto::request_line(id, method, params));
        return response(id, limit);
    }
    json::object response(std::int64_t id, std::chrono::milliseconds limit = 10s) {
        const auto until = std::chrono::steady_clock::now() + limit;
        while (std::chrono::steady_clock::now() < until) {
            auto line = read_line(until);
            if (!line) break;
            json::value v = json::parse(*line);
            auto& o = v.as_object();
            if (o.contains("method")) {
                notes_.push_back(o);
                continue;
            }
            if (o.contains("id") && o.at("id").is_int64() && o.at("id").as_int64() == id) return o;
            if (o.contains("id") && o.at("id").is_null()) return o;
        }
        ADD_FAILURE() << "no response to request " << id;
        return {};
    }
    // The next notification named `method` (optionally for one operation).
    std::optional<json::object> wait_note(const std::string& method,
                                          std::optional<std::int64_t> operation = {},
                                          std::chrono::milliseconds limit = 60s) {
        const auto until = std::chrono::steady_clock::now() + limit;
        for (;;) {
            for (auto it = notes_.begin(); it != notes_.end(); ++it) {
                if (it->at("method").as_string() != method) continue;
                const auto& p = it->at("params").as_object();
                if (operation && p.at("operation").as_int64() != *operation) continue;
                json::object out = *it;
                notes_.erase(it);
                return out;
            }
            auto line = read_line(until);
            if (!line) return std::nullopt;
            json::value v = json::parse(*line);
            if (v.as_object().contains("method")) notes_.push_back(v.as_object());
        }
    }
    std::optional<std::string> read_line(std::chrono::steady_clock::time_point until) {
        for (;;) {
            if (auto nl = buf_.find('\n'); nl != std::string::npos) {
                std::string line = buf_.substr(0, nl);
                buf_.erase(0, nl + 1);
                return line;
            }
            const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
                until - std::chrono::steady_clock::now());
            if (left.count() <= 0) return std::nullopt;
            pollfd p{fd_, POLLIN, 0};
            if (poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
            char chunk[65536];
            const ssize_t n = ::read(fd_, chunk, sizeof chunk);
            if (n <= 0) return std::nullopt;
            buf_.append(chunk, static_cast<std::size_t>(n));
        }
    }
    void forget_notes() { notes_.clear(); }
    int fd() const { return fd_; }
    bool closed_by_peer(std::chrono::milliseconds limit = 3s) {
        const auto until = std::chrono::steady_clock::now() + limit;
        while (std::chrono::steady_clock::now() < until) {
            pollfd p{fd_, POLLIN, 0};
            if (poll(&p, 1, 100) <= 0) continue;
            char chunk[4096];
            const ssize_t n = ::read(fd_, chunk, sizeof chunk);
            if (n <= 0) return true;
        }
        return false;
    }

  private:
    int fd_ = -1;
    bool connected_ = false;
    std::int64_t next_id_ = 1;
    std::string buf_;
    std::vector<json::object> notes_;
};

inline fs::path temp_dir(const std::string& name) {
    auto d = fs::temp_directory_path() / ("lidar-e2e-" + std::to_string(getpid()) + "-" + name);
    fs::remove_all(d);
    return d;
}

inline json::object result(const json::object& response) {
    if (!response.contains("result")) {
        ADD_FAILURE() << "error response: " << json::serialize(response);
        return {};
    }
    return response.at("result").as_object();
}

inline int error_code(const json::object& response) {
    if (!response.contains("error")) return 0;
    return static_cast<int>(response.at("error").as_object().at("code").as_int64());
}

inline std::int64_t operation_of(const json::object& response) {
    return result(response).at("operation").as_int64();
}

// Homes z and arms the laser.
inline void prepare(Client& c) {
    ASSERT_TRUE(c.call("events.subscribe").contains("result"));
    const auto home = c.call("stage.home");
    const auto done = c.wait_note("stage.move_done", operation_of(home), 30s);
    ASSERT_TRUE(done);
    ASSERT_TRUE(done->at("params").as_object().at("ok").as_bool()) << json::serialize(*done);
    ASSERT_TRUE(c.call("laser.arm").contains("result"));
}

// sim.control stage_fault on the first axis; `extra` adds parameters (e.g. "slip_um").
inline bool inject_stage_fault(Client& c, std::string_view fault, json::object extra = {}) {
    extra["action"] = "stage_fault";
    extra["fault"] = fault;
    return c.call("sim.control", std::move(extra)).contains("result");
}

inline double num(const json::value& v) {
    return v.to_number<double>();
}

}  // namespace lidar::e2e
