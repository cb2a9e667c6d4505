#pragma once
// A real Mosquitto broker for the tests that talk MQTT (lidarctl fleet, the daemon's MQTT
// bridge): /usr/sbin/mosquitto on a free loopback port, with its configuration, its log and
// whatever files a test adds (password_file, acl_file) in a temporary directory of its own,
// killed and removed when the object goes. Header only, no GoogleTest: a test skips with
// GTEST_SKIP() when available() is false, and asserts that start() returned "".
//
//   if (!MosquittoBroker::available()) GTEST_SKIP() << MosquittoBroker::missing();
//   MosquittoBroker broker;
//   ASSERT_EQ(broker.start(), "");
//   ... 127.0.0.1:broker.port() ...
//
// The broker runs as a child of the test process; fork/exec with only async-signal-safe
// calls in the child, so that it is safe from a test process with threads. The child dies
// with the thread that started it (PR_SET_PDEATHSIG), so that a test that crashes leaves no
// broker behind.
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

namespace lidar::testing {

inline constexpr const char* kMosquittoPath = "/usr/sbin/mosquitto";

/// Waits until something accepts TCP connections on `host`:`port` (IPv4), trying every
/// 10 ms; false when nothing did within `limit`.
inline bool wait_port(int port, std::chrono::milliseconds limit = std::chrono::seconds(5),
                      const char* host = "127.0.0.1") {
    const auto deadline = std::chrono::steady_clock::now() + limit;
    while (true) {
        const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
        if (fd >= 0) {
            sockaddr_in a{};
            a.sin_family = AF_INET;
            a.sin_port = htons(static_cast<std::uint16_t>(port));
            ::inet_pton(AF_INET, host, &a.sin_addr);
            const bool ok = ::connect(fd, reinterpret_cast<const sockaddr*>(&a), sizeof a) == 0;
            ::close(fd);
            if (ok) return true;
        }
        if (std::chrono::steady_clock::now() >= deadline) return false;
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
}

/// A loopback TCP port nothing listens on right now (the kernel's choice for port 0).
inline int free_port() {
    const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (fd < 0) return 0;
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    socklen_t len = sizeof a;
    int port = 0;
    if (::bind(fd, reinterpret_cast<const sockaddr*>(&a), sizeof a) == 0 &&
        ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) == 0)
        port = ntohs(a.sin_port);
    ::close(fd);
    return port;
}

class MosquittoBroker {
  public:
    [[nodiscard]] static bool available() { return ::access(kMosquittoPath, X_OK) == 0; }
    /// The reason to give GTEST_SKIP() when it is not.
    [[nodiscard]] static std::string missing() {
        return std::string(kMosquittoPath) +
               " is not installed (Debian: apt-get install mosquitto)";
    }

    MosquittoBroker() {
        const char* tmp = std::getenv("TMPDIR");
        std::string pattern =
            std::string(tmp != nullptr && *tmp != '\0' ? tmp : "/tmp") + "/lidar-mosquitto-XXXXXX";
        if (::mkdtemp(pattern.data()) != nullptr) dir_ = pattern;
    }
    ~MosquittoBroker() {
        kill();
        if (!dir_.empty()) {
            std::error_code ignored;
            std::filesystem::remove_all(dir_, ignored);
        }
    }
    MosquittoBroker(const MosquittoBroker&) = delete;
    MosquittoBroker& operator=(const MosquittoBroker&) = delete;

    /// Starts the broker: "listener PORT 127.0.0.1", "allow_anonymous true" (unless one of
    /// `extra_config_lines` sets allow_anonymous), "persistence false", its log in dir(), then
    /// `extra_config_lines` ("password_file " + dir() + "/passwd", "acl_file ..."). Waits until
    /// the port accepts. Returns "" when it runs, else why not, with the broker's output.
    /// After stop() or kill(), starts it again on the same port (a broker that comes back).
    [[nodiscard]] std::string start(const std::vector<std::string>& extra_config_lines = {}) {
        if (running()) return "the broker is running already";
        if (dir_.empty()) return "cannot create a temporary directory for the broker";
        for (int attempt = 0; attempt < 5; ++attempt) {
            // A port of its own: another test may have taken the one just found meanwhile.
            const bool restart = port_ != 0 && attempt == 0;
            if (!restart) port_ = free_port();
            if (port_ == 0) return "no free loopback port";
            const std::string why = launch(extra_config_lines);
            if (why.empty() || restart) return why;
            if (log().find("Address already in use") == std::string::npos) return why;
        }
        return "no loopback port the broker could listen on after 5 attempts:\n" + log();
    }

    [[nodiscard]] int port() const noexcept { return port_; }
    /// The broker's directory: its configuration, its log and the files a test adds.
    [[nodiscard]] const std::string& dir() const noexcept { return dir_; }
    [[nodiscard]] pid_t pid() const noexcept { return pid_; }
    [[nodiscard]] bool running() const noexcept { return pid_ > 0; }
    /// What the broker wrote: its log file, then its stdout and stderr.
    [[nodiscard]] std::string log() const {
        return slurp(dir_ + "/mosquitto.log") + slurp(dir_ + "/mosquitto.out");
    }

    /// SIGTERM, as systemd stops it (clients see a clean close); SIGKILL after 5 s.
    void stop() { end(SIGTERM, std::chrono::seconds(5)); }
    /// SIGKILL: the broker vanishes (its clients' last wills are not sent).
    void kill() { end(SIGKILL, std::chrono::seconds(5)); }

  private:
    static std::string slurp(const std::string& path) {
        std::ifstream in(path, std::ios::binary);
        std::ostringstream s;
        s << in.rdbuf();
        return s.str();
    }

    std::string launch(const std::vector<std::string>& extra) {
        const std::string conf = dir_ + "/mosquitto.conf";
        {
            std::ofstream c(conf, std::ios::trunc);
            c << "listener " << port_ << " 127.0.0.1\n";
            bool anonymous_set = false;
            for (const std::string& l : extra) anonymous_set |= l.rfind("allow_anonymous", 0) == 0;
            if (!anonymous_set) c << "allow_anonymous true\n";
            c << "persistence false\n"
              << "log_dest file " << dir_ << "/mosquitto.log\n"
              << "log_type all\n";
            // As root it would change to the user "mosquitto", which cannot write here.
            if (::geteuid() == 0) c << "user root\n";
            for (const std::string& l : extra) c << l << "\n";
            if (!c) return "cannot write " + conf;
        }
        // Everything the child needs, prepared before the fork.
        const std::string out = dir_ + "/mosquitto.out";
        std::vector<std::string> args{kMosquittoPath, "-c", conf};
        std::vector<char*> argv;
        for (std::string& a : args) argv.push_back(a.data());
        argv.push_back(nullptr);
        const pid_t parent = ::getpid();
        const pid_t pid = ::fork();
        if (pid < 0) return std::string("fork: ") + std::strerror(errno);
        if (pid == 0) {
            ::prctl(PR_SET_PDEATHSIG, SIGKILL);
            if (::getppid() != parent) ::_exit(127);  // the parent went already
            sigset_t none;
            sigemptyset(&none);
            ::sigprocmask(SIG_SETMASK, &none, nullptr);  // not the test's blocked signals
            const int in = ::open("/dev/null", O_RDONLY);
            const int fd = ::open(out.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0600);
            if (in >= 0) ::dup2(in, 0);
            if (fd >= 0) {
                ::dup2(fd, 1);
                ::dup2(fd, 2);
            }
            ::execv(argv[0], argv.data());
            ::_exit(127);
        }
        pid_ = pid;
        const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
        while (std::chrono::steady_clock::now() < deadline) {
            int status = 0;
            if (::waitpid(pid_, &status, WNOHANG) == pid_) {
                pid_ = -1;
                return "mosquitto exited at once (status " + std::to_string(status) + "):\n" +
                       log();
            }
            if (wait_port(port_, std::chrono::milliseconds(50))) return "";
        }
        kill();
        return "mosquitto did not accept connections on port " + std::to_string(port_) +
               " within 10 s:\n" + log();
    }

    void end(int signal, std::chrono::milliseconds patience) {
        if (pid_ <= 0) return;
        ::kill(pid_, signal);
        const auto deadline = std::chrono::steady_clock::now() + patience;
        int status = 0;
        while (::waitpid(pid_, &status, WNOHANG) != pid_) {
            if (std::chrono::steady_clock::now() >= deadline) {
                ::kill(pid_, SIGKILL);
                ::waitpid(pid_, &status, 0);
                break;
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(5));
        }
        pid_ = -1;
    }

    std::string dir_;
    int port_ = 0;
    pid_t pid_ = -1;
};

}  // namespace lidar::testing
