// api_bench: latency of status.get through the real lidar-focusd on simulated hardware, with
// many clients at once (the acceptance: "64 concurrent clients get status.get answers with a
// p99 latency in docs/BENCHMARKS.md").
//
// Each benchmark run starts the daemon binary (LIDAR_BIN_DIR/lidar-focusd --simulate) as a
// child process on a socket and state directory in a fresh temporary directory, and stops it
// by its pid at the end. N clients each open their own connection, send a warm-up of
// status.get requests, wait for each other, then send a fixed number of status.get requests,
// one outstanding per client: back to back from N threads, back to back from one epoll thread,
// or paced at a fixed polling rate per client. Each round trip (request written to reply line
// complete) is timed with steady_clock; the counters are percentiles over every timed request
// of the run, in microseconds, and the request rate of the timed phase. Every reply is checked
// after its round trip has been timed (see check_reply).
//
// To show where the time goes, the runs also report the CPU time per request of the daemon
// (all its threads, from /proc/PID/task/*/schedstat), the time it was runnable but waited for
// a CPU, and the CPU time of this process's clients (getrusage), over the timed phase, and a
// version.get run gives the cost of the transport and the event loop alone (the same round trip
// with a trivial handler).
#include <benchmark/benchmark.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/epoll.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <barrier>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <lidar/proto/framer.hpp>
#include <lidar/proto/message.hpp>
#include <lidar/proto/methods.hpp>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>
#include <variant>
#include <vector>

#include "web_pages.hpp"

#ifndef LIDAR_BIN_DIR
#error "LIDAR_BIN_DIR must name the directory of lidar-focusd"
#endif

namespace {

namespace fs = std::filesystem;
using lidar::bench::connect_unix;
using lidar::bench::errno_text;
using lidar::bench::free_port;
using lidar::bench::Pages;
using lidar::bench::Workload;
using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;

constexpr int kWarmupRequests = 20;

// lidar-focusd --simulate as a child process, in a temporary directory of its own (socket,
// state directory, log). Killed by its pid and the directory removed on destruction.
class Daemon {
  public:
    explicit Daemon(std::vector<std::string> extra = {}) {
        std::string templ = (fs::temp_directory_path() / "lidar_api_bench_XXXXXX").string();
        if (::mkdtemp(templ.data()) == nullptr) throw std::runtime_error(errno_text("mkdtemp"));
        dir_ = templ;
        socket_ = (dir_ / "api.sock").string();
        log_ = (dir_ / "daemon.log").string();
        std::vector<std::string> argv = {std::string(LIDAR_BIN_DIR) + "/lidar-focusd",
                                         "--simulate",
                                         "--socket",
                                         socket_,
                                         "--state-dir",
                                         (dir_ / "state").string()};
        argv.insert(argv.end(), extra.begin(), extra.end());
        // Everything the child needs is built before fork(): after it, only
        // async-signal-safe calls.
        std::vector<char*> args;
        for (auto& a : argv) args.push_back(a.data());
        args.push_back(nullptr);
        pid_ = ::fork();
        if (pid_ < 0) throw std::runtime_error(errno_text("fork"));
        if (pid_ == 0) {
            const int fd = ::open(log_.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
            if (fd >= 0) {
                ::dup2(fd, STDOUT_FILENO);
                ::dup2(fd, STDERR_FILENO);
            }
            ::execv(args[0], args.data());
            _exit(127);
        }
        wait_until_listening();
    }
    ~Daemon() { stop(); }
    Daemon(const Daemon&) = delete;
    Daemon& operator=(const Daemon&) = delete;

    [[nodiscard]] const std::string& socket() const noexcept { return socket_; }

    // True while the child has not exited.
    [[nodiscard]] bool running() {
        if (pid_ <= 0) return false;
        int status = 0;
        if (::waitpid(pid_, &status, WNOHANG) == pid_) {
            pid_ = -1;
            return false;
        }
        return true;
    }

    // Time every thread of the daemon has spent on a CPU, and waiting for one while
    // runnable, so far (/proc/PID/task/*/schedstat), in seconds; 0 if unreadable.
    struct Schedstat {
        double on_cpu_s = 0.0;
        double runqueue_wait_s = 0.0;
    };
    [[nodiscard]] Schedstat schedstat() const {
        Schedstat total;
        std::error_code ec;
        for (const auto& task :
             fs::directory_iterator("/proc/" + std::to_string(pid_) + "/task", ec)) {
            std::ifstream in(task.path() / "schedstat");
            unsigned long long on_cpu_ns = 0;
            unsigned long long wait_ns = 0;
            if (in >> on_cpu_ns >> wait_ns) {
                total.on_cpu_s += static_cast<double>(on_cpu_ns) * 1e-9;
                total.runqueue_wait_s += static_cast<double>(wait_ns) * 1e-9;
            }
        }
        return total;
    }

    [[nodiscard]] std::string log_tail() const {
        std::ifstream in(log_);
        std::stringstream text;
        text << in.rdbuf();
        std::string s = text.str();
        constexpr std::size_t kTail = 2000;
        return s.size() > kTail ? s.substr(s.size() - kTail) : s;
    }

  private:
    void wait_until_listening() {
        const auto until = Clock::now() + 20s;
        while (Clock::now() < until) {
            if (!running()) {
                const std::string tail = log_tail();
                remove_dir();
                throw std::runtime_error("lidar-focusd exited at start-up:\n" + tail);
            }
            if (const int fd = connect_unix(socket_); fd >= 0) {
                ::close(fd);
                return;
            }
            std::this_thread::sleep_for(10ms);
        }
        const std::string tail = log_tail();
        stop();
        throw std::runtime_error("lidar-focusd did not listen on " + socket_ + " within 20 s:\n" +
                                 tail);
    }

    void stop() noexcept {
        if (pid_ > 0) {
            ::kill(pid_, SIGTERM);
            const auto until = Clock::now() + 10s;
            int status = 0;
            bool reaped = false;
            while (Clock::now() < until) {
                if (::waitpid(pid_, &status, WNOHANG) == pid_) {
                    reaped = true;
                    break;
                }
                std::this_thread::sleep_for(5ms);
            }
            if (!reaped) {
                ::kill(pid_, SIGKILL);
                ::waitpid(pid_, &status, 0);
            }
            pid_ = -1;
        }
        remove_dir();
    }

    void remove_dir() noexcept {
        std::error_code ec;
        if (!dir_.empty()) fs::remove_all(dir_, ec);
        dir_.clear();
    }

    fs::path dir_;
    std::string socket_;
    std::string log_;
    pid_t pid_ = -1;
};

// How a reply is checked. full: parsed as JSON-RPC, a result object whose first member is
// `expect`, and the request's id. quick: the same facts read from the text the daemon writes
// ({"jsonrpc":"2.0","id":ID,"result":{"expect":...}}) without parsing it, so that 64 clients
// checking every reply do not take the CPU the daemon is being measured with (a full parse of
// a status reply costs about as much as the daemon's handler). The warm-up, every 16th reply
// and the last reply of every client are checked in full.
enum class Check { full, quick };

Check check_for(std::size_t index, std::size_t count) {
    return index % 16 == 0 || index + 1 == count ? Check::full : Check::quick;
}

void check_reply(const std::string& line, std::int64_t id, const char* expect, Check check) {
    if (check == Check::quick) {
        const std::string head = "{\"jsonrpc\":\"2.0\",\"id\":" + std::to_string(id) +
                                 ",\"result\":{\"" + expect + "\":";
        if (line.compare(0, head.size(), head) != 0 || line.size() < head.size() + 3 ||
            line.compare(line.size() - 2, 2, "}}") != 0)
            throw std::runtime_error("unexpected reply to id " + std::to_string(id) + ": " + line);
        return;
    }
    const lidar::proto::ParsedMessage message = lidar::proto::parse_message(line);
    const auto* response = std::get_if<lidar::proto::Response>(&message);
    if (response == nullptr) throw std::runtime_error("not a response: " + line);
    if (!response->ok()) throw std::runtime_error("error reply: " + line);
    const auto* got = response->id.if_int64();
    if (got == nullptr || *got != id)
        throw std::runtime_error("reply to another id (expected " + std::to_string(id) +
                                 "): " + line);
    if (!response->result->is_object() || response->result->as_object().empty() ||
        response->result->as_object().begin()->key() != expect)
        throw std::runtime_error(std::string("result not led by '") + expect + "': " + line);
}

// One client: its own connection, one request outstanding at a time.
class Client {
  public:
    explicit Client(const std::string& socket_path) : fd_(connect_unix(socket_path)) {
        if (fd_ < 0) throw std::runtime_error(errno_text("connect"));
        // A daemon that stops answering fails the run instead of hanging it.
        timeval timeout{};
        timeout.tv_sec = 10;
        ::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
        ::setsockopt(fd_, SOL_SOCKET, SO_SNDTIMEO, &timeout, sizeof timeout);
    }
    ~Client() {
        if (fd_ >= 0) ::close(fd_);
    }
    Client(const Client&) = delete;
    Client& operator=(const Client&) = delete;

    // Sends one request of `method` (no params) and waits for its reply line. Returns the
    // round-trip time; the reply is then checked (outside the timed interval, see
    // check_reply). Throws on any failure.
    Clock::duration call(const std::string& method, const char* expect, Check check) {
        const std::int64_t id = next_id_++;
        const std::string request = lidar::proto::request_line(id, method, nullptr);
        const auto start = Clock::now();
        write_all(request);
        std::string line = read_line();
        const auto elapsed = Clock::now() - start;
        check_reply(line, id, expect, check);
        return elapsed;
    }

  private:
    void write_all(std::string_view bytes) const {
        while (!bytes.empty()) {
            const ssize_t n = ::send(fd_, bytes.data(), bytes.size(), MSG_NOSIGNAL);
            if (n < 0) {
                if (errno == EINTR) continue;
                throw std::runtime_error(errno_text("send"));
            }
            bytes.remove_prefix(static_cast<std::size_t>(n));
        }
    }

    // Waits for the socket to be readable, then reads, as lidarctl does (ppoll, then read).
    // A thread asleep in a blocking recv() on a Unix stream socket is also woken each time
    // the daemon consumes one of its requests (the kernel's write-space wake-up on that
    // socket); poll() waits for input only.
    std::string read_line() {
        while (true) {
            if (auto line = framer_.next()) return std::move(*line);
            if (framer_.oversized()) throw std::runtime_error("reply line too long");
            pollfd readable{fd_, POLLIN, 0};
            const int ready = ::poll(&readable, 1, 10'000);
            if (ready < 0 && errno == EINTR) continue;
            if (ready < 0) throw std::runtime_error(errno_text("poll"));
            if (ready == 0) throw std::runtime_error("no reply within 10 s");
            const ssize_t n = ::recv(fd_, buffer_.data(), buffer_.size(), 0);
            if (n < 0) {
                if (errno == EINTR) continue;
                throw std::runtime_error(errno_text("recv"));
            }
            if (n == 0) throw std::runtime_error("the daemon closed the connection");
            framer_.append(std::string_view(buffer_.data(), static_cast<std::size_t>(n)));
        }
    }

    int fd_;
    std::int64_t next_id_ = 1;
    lidar::proto::LineFramer framer_;
    std::array<char, 16384> buffer_{};
};

struct RunResult {
    std::vector<double> latencies_us;  // every timed request, sorted
    double seconds = 0.0;              // timed phase: all clients released to the last reply
    double daemon_cpu_s = 0.0;         // CPU time of the daemon during the timed phase
    double daemon_wait_s = 0.0;        // time the daemon was runnable but had no CPU
    double client_cpu_s = 0.0;         // CPU time of this process during the timed phase
    std::string error;                 // the first failure of any client
};

double process_cpu_seconds() {
    rusage usage{};
    ::getrusage(RUSAGE_SELF, &usage);
    const auto seconds = [](const timeval& t) {
        return static_cast<double>(t.tv_sec) + static_cast<double>(t.tv_usec) * 1e-6;
    };
    return seconds(usage.ru_utime) + seconds(usage.ru_stime);
}

// `clients` threads, each with its own connection: warm-up, a common start, then
// `requests` timed round trips of `method` each. rate_hz 0: back to back (closed loop).
// rate_hz > 0: each client polls at that rate, as a status display does, with the clients'
// schedules spread evenly over one period; request k of a client is due at
// start + phase + k / rate_hz and is sent then, or as soon as the previous reply is in if that
// is later. A request sent on time counts from when it was sent (not from when it was due: the
// client's own late wake-up is not the daemon's). One held up by the previous reply counts
// from when it was due, so a slow reply also counts against the requests it delays, as wrk2
// counts them.
RunResult run_clients(const Daemon& daemon, const std::string& method, const char* expect,
                      int clients, int requests, double rate_hz = 0.0) {
    const auto n_clients = static_cast<std::size_t>(clients);
    const auto n_requests = static_cast<std::size_t>(requests);
    std::vector<std::vector<double>> latencies(n_clients);
    std::vector<std::string> errors(n_clients);
    std::vector<Clock::time_point> finished(n_clients);
    Clock::time_point released;
    Daemon::Schedstat daemon_at_start;
    double client_cpu_at_start = 0.0;
    std::barrier start(static_cast<std::ptrdiff_t>(clients), [&]() noexcept {
        daemon_at_start = daemon.schedstat();
        client_cpu_at_start = process_cpu_seconds();
        released = Clock::now();
    });
    const std::chrono::duration<double> period(rate_hz > 0.0 ? 1.0 / rate_hz : 0.0);
    std::vector<std::thread> threads;
    threads.reserve(n_clients);
    for (std::size_t c = 0; c < n_clients; ++c) {
        threads.emplace_back([&, c] {
            std::optional<Client> client;
            bool arrived = false;
            try {
                client.emplace(daemon.socket());
                for (int i = 0; i < kWarmupRequests; ++i)
                    (void)client->call(method, expect, Check::full);
                latencies[c].reserve(n_requests);
                // Wake-ups from sleep_until as close to the schedule as the kernel allows
                // (the default slack is 50 us).
                if (rate_hz > 0.0) ::prctl(PR_SET_TIMERSLACK, 1UL, 0UL, 0UL, 0UL);
                arrived = true;
                start.arrive_and_wait();
                const auto t0 = released;  // one schedule for all clients
                const auto phase = period * (static_cast<double>(c) / static_cast<double>(clients));
                for (std::size_t i = 0; i < n_requests; ++i) {
                    const Check check = check_for(i, n_requests);
                    if (rate_hz <= 0.0) {
                        const auto rtt = client->call(method, expect, check);
                        latencies[c].push_back(
                            std::chrono::duration<double, std::micro>(rtt).count());
                        continue;
                    }
                    const auto due = t0 + std::chrono::duration_cast<Clock::duration>(
                                              phase + period * static_cast<double>(i));
                    const bool held_up = Clock::now() > due;
                    if (!held_up) std::this_thread::sleep_until(due);
                    const auto sent = Clock::now();
                    const auto rtt = client->call(method, expect, check);
                    const auto latency = held_up ? sent + rtt - due : rtt;
                    latencies[c].push_back(
                        std::chrono::duration<double, std::micro>(latency).count());
                }
            } catch (const std::exception& e) {
                errors[c] = e.what();
                // Do not leave the others waiting for a client that will never arrive.
                if (!arrived) start.arrive_and_drop();
            }
            finished[c] = Clock::now();
        });
    }
    for (auto& t : threads) t.join();

    RunResult result;
    const Daemon::Schedstat daemon_at_end = daemon.schedstat();
    result.daemon_cpu_s = daemon_at_end.on_cpu_s - daemon_at_start.on_cpu_s;
    result.daemon_wait_s = daemon_at_end.runqueue_wait_s - daemon_at_start.runqueue_wait_s;
    result.client_cpu_s = process_cpu_seconds() - client_cpu_at_start;
    for (std::size_t c = 0; c < n_clients; ++c) {
        if (!errors[c].empty() && result.error.empty())
            result.error = "client " + std::to_string(c) + ": " + errors[c];
        result.latencies_us.insert(result.latencies_us.end(), latencies[c].begin(),
                                   latencies[c].end());
    }
    std::sort(result.latencies_us.begin(), result.latencies_us.end());
    const auto last = *std::max_element(finished.begin(), finished.end());
    result.seconds = std::chrono::duration<double>(last - released).count();
    return result;
}

// `clients` connections driven by one thread through epoll, as event-driven load generators
// (wrk-style) do: the same round trips as run_clients, without 64 client threads competing
// with the daemon for the machine's two cores. Replies are checked as in run_clients.
RunResult run_multiplexed(const Daemon& daemon, const std::string& method, const char* expect,
                          int clients, int requests) {
    struct Conn {
        int fd = -1;
        lidar::proto::LineFramer framer;
        std::int64_t id = 0;
        int done = 0;
        Clock::time_point sent;
    };
    const auto n_clients = static_cast<std::size_t>(clients);
    std::vector<Conn> conns(n_clients);
    RunResult result;
    auto send_next = [&](Conn& c) {
        c.id += 1;
        const std::string request = lidar::proto::request_line(c.id, method, nullptr);
        c.sent = Clock::now();
        if (::send(c.fd, request.data(), request.size(), MSG_NOSIGNAL) !=
            static_cast<ssize_t>(request.size()))
            throw std::runtime_error(errno_text("send"));
    };
    const int epoll_fd = ::epoll_create1(EPOLL_CLOEXEC);
    try {
        if (epoll_fd < 0) throw std::runtime_error(errno_text("epoll_create1"));
        // Warm-up on one connection (closed again: the daemon admits max_clients = 64), then
        // all 64 start together.
        {
            Client warm(daemon.socket());
            for (int i = 0; i < kWarmupRequests; ++i) (void)warm.call(method, expect, Check::full);
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
        for (std::size_t i = 0; i < n_clients; ++i) {
            Conn& c = conns[i];
            c.fd = connect_unix(daemon.socket());
            if (c.fd < 0) throw std::runtime_error(errno_text("connect"));
            epoll_event event{};
            event.events = EPOLLIN;
            event.data.u64 = i;
            if (::epoll_ctl(epoll_fd, EPOLL_CTL_ADD, c.fd, &event) != 0)
                throw std::runtime_error(errno_text("epoll_ctl"));
        }
        const Daemon::Schedstat daemon_at_start = daemon.schedstat();
        const double client_cpu_at_start = process_cpu_seconds();
        const auto released = Clock::now();
        for (auto& c : conns) send_next(c);
        std::vector<epoll_event> events(n_clients);
        std::array<char, 16384> buffer{};
        std::size_t finished = 0;
        result.latencies_us.reserve(n_clients * static_cast<std::size_t>(requests));
        while (finished < n_clients) {
            const int n =
                ::epoll_wait(epoll_fd, events.data(), static_cast<int>(events.size()), 10000);
            if (n < 0 && errno == EINTR) continue;
            if (n <= 0) throw std::runtime_error("no reply within 10 s");
            for (int k = 0; k < n; ++k) {
                Conn& c = conns[events[static_cast<std::size_t>(k)].data.u64];
                const ssize_t got = ::recv(c.fd, buffer.data(), buffer.size(), 0);
                if (got <= 0) throw std::runtime_error("the daemon closed a connection");
                c.framer.append(std::string_view(buffer.data(), static_cast<std::size_t>(got)));
                while (auto line = c.framer.next()) {
                    const auto now = Clock::now();
                    result.latencies_us.push_back(
                        std::chrono::duration<double, std::micro>(now - c.sent).count());
                    check_reply(*line, c.id, expect,
                                check_for(static_cast<std::size_t>(c.done),
                                          static_cast<std::size_t>(requests)));
                    if (++c.done < requests)
                        send_next(c);
                    else
                        ++finished;
                }
            }
        }
        result.seconds = std::chrono::duration<double>(Clock::now() - released).count();
        const Daemon::Schedstat daemon_at_end = daemon.schedstat();
        result.daemon_cpu_s = daemon_at_end.on_cpu_s - daemon_at_start.on_cpu_s;
        result.daemon_wait_s = daemon_at_end.runqueue_wait_s - daemon_at_start.runqueue_wait_s;
        result.client_cpu_s = process_cpu_seconds() - client_cpu_at_start;
    } catch (const std::exception& e) {
        result.error = e.what();
    }
    for (auto& c : conns)
        if (c.fd >= 0) ::close(c.fd);
    if (epoll_fd >= 0) ::close(epoll_fd);
    std::sort(result.latencies_us.begin(), result.latencies_us.end());
    return result;
}

// Nearest-rank percentile of sorted values (p in (0, 100]).
double percentile(const std::vector<double>& sorted, double p) {
    const auto rank =
        static_cast<std::size_t>(std::ceil(p / 100.0 * static_cast<double>(sorted.size())));
    return sorted[std::clamp<std::size_t>(rank, 1, sorted.size()) - 1];
}

// Args: clients, timed requests per client, and for the paced runs the polling rate of each
// client in Hz. One iteration is one whole run against a fresh daemon; the reported time is
// the timed phase.
enum class Load { back_to_back, paced, multiplexed };

void run_benchmark(benchmark::State& state, const std::string& method, const char* expect,
                   Load load = Load::back_to_back) {
    const auto clients = static_cast<int>(state.range(0));
    const auto requests = static_cast<int>(state.range(1));
    const double rate_hz = load == Load::paced ? static_cast<double>(state.range(2)) : 0.0;
    const bool multiplexed = load == Load::multiplexed;
    std::optional<Daemon> daemon;
    try {
        daemon.emplace();
    } catch (const std::exception& e) {
        state.SkipWithError(e.what());
        return;
    }
    RunResult run;
    for (auto _ : state) {
        run = multiplexed ? run_multiplexed(*daemon, method, expect, clients, requests)
                          : run_clients(*daemon, method, expect, clients, requests, rate_hz);
        state.SetIterationTime(run.seconds);
    }
    if (!daemon->running()) {
        state.SkipWithError(("lidar-focusd exited during the run:\n" + daemon->log_tail()).c_str());
        return;
    }
    if (!run.error.empty()) {
        state.SkipWithError(run.error.c_str());
        return;
    }
    const std::vector<double>& us = run.latencies_us;
    state.counters["clients"] = clients;
    state.counters["requests"] = static_cast<double>(us.size());
    state.counters["p50_us"] = percentile(us, 50.0);
    state.counters["p90_us"] = percentile(us, 90.0);
    state.counters["p99_us"] = percentile(us, 99.0);
    state.counters["max_us"] = us.back();
    state.counters["requests_per_s"] = static_cast<double>(us.size()) / run.seconds;
    const double n = static_cast<double>(us.size());
    state.counters["daemon_cpu_us_per_req"] = run.daemon_cpu_s * 1e6 / n;
    state.counters["daemon_wait_us_per_req"] = run.daemon_wait_s * 1e6 / n;
    state.counters["client_cpu_us_per_req"] = run.client_cpu_s * 1e6 / n;
}

void BM_StatusGet(benchmark::State& state) {
    run_benchmark(state, "status.get", "state");
}

// 64 clients that each poll status.get at a fixed rate (see run_clients).
void BM_StatusGetPaced(benchmark::State& state) {
    run_benchmark(state, "status.get", "state", Load::paced);
}

// 64 connections from one event-driven client thread (see run_multiplexed).
void BM_StatusGetOneClientThread(benchmark::State& state) {
    run_benchmark(state, "status.get", "state", Load::multiplexed);
}

// The same round trip with a handler that does next to nothing: transport, framing, parsing
// and the event loop.
void BM_VersionGet(benchmark::State& state) {
    run_benchmark(state, "version.get", "version");
}

// status.get polled by `clients` Unix-socket clients at `rate_hz` each while an instrument
// calibrates back to back, with no web page open and with `pages` of them (Pages), in
// alternating phases against one daemon: `rounds` times without, then with. Alternating
// spreads what else the machine does (the calibration's fits, other processes) over both
// conditions alike. Reported: the median over the rounds of each condition's p50 and p99,
// and their ratios (docs/BENCHMARKS.md, "API latency with web pages open").
void BM_StatusGetWithPages(benchmark::State& state) {
    const auto pages = static_cast<int>(state.range(0));
    const auto rounds = static_cast<int>(state.range(1));
    const auto clients = static_cast<int>(state.range(2));
    const auto requests = static_cast<int>(state.range(3));
    const auto rate_hz = static_cast<double>(state.range(4));
    const int port = free_port();
    std::optional<Daemon> daemon;
    try {
        daemon.emplace(std::vector<std::string>{"--set", "web.enabled=true", "--set",
                                                "web.port=" + std::to_string(port)});
    } catch (const std::exception& e) {
        state.SkipWithError(e.what());
        return;
    }
    std::this_thread::sleep_for(500ms);  // the web listener starts once the devices opened
    Workload work(daemon->socket());
    std::this_thread::sleep_for(2s);  // homed, armed, the first calibration under way
    std::vector<double> p50[2];
    std::vector<double> p99[2];
    double messages_per_s = 0.0;
    double kb_per_s = 0.0;
    std::string error;
    double seconds = 0.0;
    for (auto _ : state) {
        for (int r = 0; r < rounds && error.empty(); ++r) {
            for (int with = 0; with < 2 && error.empty(); ++with) {
                std::optional<Pages> open;
                if (with) {
                    open.emplace(port, pages);
                    std::this_thread::sleep_for(2s);  // connected, their first reads done
                }
                const std::uint64_t m0 = open ? open->messages() : 0;
                const std::uint64_t b0 = open ? open->bytes() : 0;
                const RunResult run =
                    run_clients(*daemon, "status.get", "state", clients, requests, rate_hz);
                seconds += run.seconds;
                if (!run.error.empty()) error = run.error;
                if (open) {
                    if (!open->error().empty()) error = open->error();
                    if (open->connected() != pages)
                        error = std::to_string(open->connected()) + " of " +
                                std::to_string(pages) + " pages connected";
                    messages_per_s += static_cast<double>(open->messages() - m0) / run.seconds;
                    kb_per_s += static_cast<double>(open->bytes() - b0) / run.seconds / 1e3;
                }
                if (!run.latencies_us.empty()) {
                    p50[with].push_back(percentile(run.latencies_us, 50.0));
                    p99[with].push_back(percentile(run.latencies_us, 99.0));
                    std::fprintf(stderr, "round %d, %2d pages: p50 %6.1f us, p99 %6.1f us\n", r + 1,
                                 with ? pages : 0, p50[with].back(), p99[with].back());
                }
            }
        }
        state.SetIterationTime(seconds);
    }
    if (!daemon->running()) {
        state.SkipWithError(("lidar-focusd exited during the run:\n" + daemon->log_tail()).c_str());
        return;
    }
    if (error.empty() && !work.error().empty()) error = "workload: " + work.error();
    if (!error.empty()) {
        state.SkipWithError(error.c_str());
        return;
    }
    const auto median = [](std::vector<double> v) {
        std::sort(v.begin(), v.end());
        return v[v.size() / 2];
    };
    state.counters["pages"] = pages;
    state.counters["p50_us_without"] = median(p50[0]);
    state.counters["p50_us_with"] = median(p50[1]);
    state.counters["p99_us_without"] = median(p99[0]);
    state.counters["p99_us_with"] = median(p99[1]);
    state.counters["p99_ratio"] = median(p99[1]) / median(p99[0]);
    state.counters["p50_ratio"] = median(p50[1]) / median(p50[0]);
    state.counters["page_messages_per_s"] = messages_per_s / rounds;
    state.counters["page_kB_per_s"] = kb_per_s / rounds;
    state.counters["calibrations"] = work.calibrations();
}

// 1 client: the unloaded round trip. 64 clients: the acceptance case (max_clients is 64 in
// the default configuration, so this is also the most the daemon admits).
BENCHMARK(BM_StatusGet)
    ->ArgNames({"clients", "requests_per_client"})
    ->Args({1, 2000})
    ->Args({64, 1000})
    ->Iterations(1)
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond);

// 64 clients polling at 100 Hz and at 250 Hz each: 6 400 and 16 000 requests/s in all, about
// a tenth and a quarter of what the daemon answers back to back here.
BENCHMARK(BM_StatusGetPaced)
    ->ArgNames({"clients", "requests_per_client", "rate_hz"})
    ->Args({64, 300, 100})
    ->Args({64, 1000, 250})
    ->Iterations(1)
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond);

BENCHMARK(BM_StatusGetOneClientThread)
    ->ArgNames({"clients", "requests_per_client"})
    ->Args({64, 1000})
    ->Iterations(1)
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond);

// 8 clients at 50 Hz (400 requests/s: a handful of displays and scripts), 10 s per phase,
// seven rounds without and with twenty pages.
BENCHMARK(BM_StatusGetWithPages)
    ->ArgNames({"pages", "rounds", "clients", "requests_per_client", "rate_hz"})
    ->Args({20, 7, 8, 500, 50})
    ->Iterations(1)
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond);

BENCHMARK(BM_VersionGet)
    ->ArgNames({"clients", "requests_per_client"})
    ->Args({1, 2000})
    ->Args({64, 1000})
    ->Iterations(1)
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
