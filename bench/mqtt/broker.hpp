#pragma once
// The broker side of mqtt_fleet_load (fleet_load.cpp, its one user): mosquitto as a child
// process on a free loopback port, what /proc says of it, and this machine's CPU counters.
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace lidar::bench {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

inline std::string errno_text(const std::string& what) {
    return what + ": " + std::strerror(errno);
}

// A free TCP port on loopback (bound, read back, released).
inline int free_port() {
    const int s = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ::bind(s, reinterpret_cast<sockaddr*>(&a), sizeof a);
    socklen_t len = sizeof a;
    ::getsockname(s, reinterpret_cast<sockaddr*>(&a), &len);
    ::close(s);
    return ntohs(a.sin_port);
}

inline bool port_open(int port) {
    const int s = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = htons(static_cast<std::uint16_t>(port));
    const bool ok = ::connect(s, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
    ::close(s);
    return ok;
}

// Each instrument costs this process two descriptors (its socket and the dup the loop
// watches) and the broker one: the soft limit is raised as far as the hard one allows (to
// 65536 when this process may raise that), before the broker is forked, which inherits it.
inline rlim_t raise_open_files() {
    rlimit r{};
    ::getrlimit(RLIMIT_NOFILE, &r);
    rlimit want{std::max<rlim_t>(r.rlim_max, 65536), std::max<rlim_t>(r.rlim_max, 65536)};
    if (::setrlimit(RLIMIT_NOFILE, &want) != 0) {
        want = rlimit{r.rlim_max, r.rlim_max};
        ::setrlimit(RLIMIT_NOFILE, &want);
    }
    ::getrlimit(RLIMIT_NOFILE, &r);
    return r.rlim_cur;
}

// CPU time of this process (every thread), seconds.
inline double self_cpu_s() {
    rusage u{};
    ::getrusage(RUSAGE_SELF, &u);
    return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
           static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec) * 1e-6;
}

// The machine's CPU counters (/proc/stat, all CPUs), in ticks.
struct HostCpu {
    double busy = 0.0;
    double total = 0.0;
};
inline HostCpu host_cpu() {
    std::ifstream in("/proc/stat");
    std::string cpu;
    if (!(in >> cpu)) return HostCpu{std::numeric_limits<double>::quiet_NaN(), 0.0};
    HostCpu h;
    for (int i = 0; i < 8; ++i) {
        double v = 0.0;
        if (!(in >> v)) break;
        h.total += v;
        if (i != 3 && i != 4) h.busy += v;  // not idle, not iowait
    }
    return h;
}

// utime + stime of a process so far, seconds (fields 14 and 15 of /proc/PID/stat); NaN when
// unreadable (a process that has ended, or no descriptor left to open the file with).
inline double proc_cpu_s(pid_t pid) {
    std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const auto paren = text.rfind(')');
    if (paren == std::string::npos) return std::numeric_limits<double>::quiet_NaN();
    std::istringstream fields(text.substr(paren + 2));
    std::string f;
    double utime = 0.0;
    double stime = 0.0;
    for (int i = 3; i <= 15 && fields >> f; ++i) {
        if (i == 14) utime = std::stod(f);
        if (i == 15) stime = std::stod(f);
    }
    return (utime + stime) / static_cast<double>(::sysconf(_SC_CLK_TCK));
}

// mosquitto as a child process, in a temporary directory of its own (configuration, log).
// Stopped by its pid and the directory removed on destruction.
class Broker {
  public:
    Broker(const std::string& exe, long max_queued, bool nodelay) : port_(free_port()) {
        std::string templ = (fs::temp_directory_path() / "lidar_fleet_load_XXXXXX").string();
        if (::mkdtemp(templ.data()) == nullptr) throw std::runtime_error(errno_text("mkdtemp"));
        dir_ = templ;
        // mosquitto drops to its own user when started as root: it must read the directory.
        fs::permissions(dir_, fs::perms::owner_all | fs::perms::group_read | fs::perms::group_exec |
                                  fs::perms::others_read | fs::perms::others_exec);
        const std::string conf = (dir_ / "mosquitto.conf").string();
        log_ = (dir_ / "broker.log").string();
        std::ofstream(conf) << "listener " << port_ << " 127.0.0.1\n"
                            << "allow_anonymous true\n"
                            << "persistence false\n"
                            << "max_connections -1\n"
                            // The $SYS counters the window's rates are checked against.
                            << "sys_interval 1\n"
                            // Per client (default 1000): the subscriber is sent 5 messages
                            // per birth, 25 000 when 5000 instruments come up at once.
                            << "max_queued_messages " << max_queued << "\n"
                            << "set_tcp_nodelay " << (nodelay ? "true" : "false") << "\n"
                            << "connection_messages false\n"
                            << "log_dest stderr\n"
                            << "log_type error\nlog_type warning\n";
        std::vector<std::string> argv = {exe, "-c", conf};
        std::vector<char*> args;
        for (auto& a : argv) args.push_back(a.data());
        args.push_back(nullptr);
        pid_ = ::fork();
        if (pid_ < 0) throw std::runtime_error(errno_text("fork"));
        if (pid_ == 0) {
            // Killed with this process, however that ends.
            ::prctl(PR_SET_PDEATHSIG, SIGTERM);
            const int fd = ::open(log_.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
            if (fd >= 0) {
                ::dup2(fd, STDOUT_FILENO);
                ::dup2(fd, STDERR_FILENO);
            }
            ::execv(args[0], args.data());
            _exit(127);
        }
        const auto until = std::chrono::steady_clock::now() + 10s;
        while (!port_open(port_)) {
            int status = 0;
            if (::waitpid(pid_, &status, WNOHANG) == pid_ ||
                std::chrono::steady_clock::now() > until) {
                pid_ = -1;
                const std::string tail = log_tail();
                stop();
                throw std::runtime_error("mosquitto did not start on port " +
                                         std::to_string(port_) + ":\n" + tail);
            }
            std::this_thread::sleep_for(10ms);
        }
    }
    ~Broker() { stop(); }
    Broker(const Broker&) = delete;
    Broker& operator=(const Broker&) = delete;

    [[nodiscard]] int port() const noexcept { return port_; }

    // utime + stime so far, seconds.
    [[nodiscard]] double cpu_s() const { return proc_cpu_s(pid_); }

    // A "VmRSS"/"VmHWM" line of /proc/PID/status, in MiB.
    [[nodiscard]] double memory_mib(const std::string& field) const {
        std::ifstream in("/proc/" + std::to_string(pid_) + "/status");
        std::string line;
        while (std::getline(in, line)) {
            if (line.rfind(field + ":", 0) == 0)
                return std::stod(line.substr(field.size() + 1)) / 1024.0;
        }
        return std::numeric_limits<double>::quiet_NaN();
    }

    [[nodiscard]] bool running() {
        int status = 0;
        if (pid_ > 0 && ::waitpid(pid_, &status, WNOHANG) == pid_) pid_ = -1;
        return pid_ > 0;
    }

    [[nodiscard]] std::string log_tail() const {
        std::ifstream in(log_);
        std::stringstream text;
        text << in.rdbuf();
        const std::string s = text.str();
        return s.size() > 2000 ? s.substr(s.size() - 2000) : s;
    }

  private:
    void stop() noexcept {
        if (pid_ > 0) {
            ::kill(pid_, SIGTERM);
            int status = 0;
            const auto until = std::chrono::steady_clock::now() + 10s;
            while (::waitpid(pid_, &status, WNOHANG) != pid_) {
                if (std::chrono::steady_clock::now() > until) {
                    ::kill(pid_, SIGKILL);
                    ::waitpid(pid_, &status, 0);
                    break;
                }
                std::this_thread::sleep_for(5ms);
            }
            pid_ = -1;
        }
        std::error_code ec;
        if (!dir_.empty()) fs::remove_all(dir_, ec);
        dir_.clear();
    }

    int port_;
    fs::path dir_;
    std::string log_;
    pid_t pid_ = -1;
};

}  // namespace lidar::bench
