// mqtt_fleet_load: N simulated instruments against one MQTT broker on this machine
// (docs/BENCHMARKS.md, "MQTT fleet telemetry: one broker, N instruments").
//
// Each benchmark run starts its own mosquitto (a child process on a free loopback port, its
// configuration in a fresh temporary directory: anonymous, no persistence, no connection
// limit, $SYS every second) and N instruments in this process, on one io_context and one
// thread (or shared among --processes, each with its own: Workers says why). Each is a
// lidar::mqtt::Client and a lidar::mqtt::Device (instrument.hpp) doing what lidar-focusd's
// bridge does, so that the load is the daemon's own messages and not a model of them:
// - on every connect the birth: $state init, the attributes, every value, $state ready;
// - every status interval a full retained refresh (values(..., true)), the instruments'
//   phases spread over the interval as independently started daemons' are;
// - at the change rate an update of what changed (values(..., false)): the z stage moving,
//   its position at every change, its moving flag at every fifth;
// - per acquisition interval an acquisition/summary, per event interval an events/state
//   (acquiring <-> armed) and the values that change with the state.
// A separate subscriber (subscriber.hpp), on its own thread so that its receive times do not
// wait behind the publishers' work, takes homie/+/events/+ and homie/+/acquisition/summary
// (end-to-end latency: its receive time minus the payload's "time", stamped by json_message
// as the publisher hands the message to its client), homie/+/$state (the births) and the
// broker's $SYS counters.
//
// Phases: connect (until every instrument's "$state ready" has reached the subscriber),
// warm-up, the measuring window, then a grace period for the window's last messages. The
// figures are over the window: messages handed to Client::publish and received by the
// subscriber, per second; the broker's CPU (utime + stime, /proc/PID/stat) as % of one core,
// its RSS (VmRSS at the end; VmHWM, the peak, includes the connect storm); the load's CPU
// (all its processes) and the whole machine's; latency p50/p99/max (nearest rank) over the
// events and summaries stamped within the window; lost (stamped within the window, never
// received); and over the whole run, connect storm included, dropped (the clients' queues,
// the broker's).
#include <benchmark/benchmark.h>
#include <signal.h>
#include <spdlog/spdlog.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <new>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <thread>
#include <utility>
#include <vector>

#include "broker.hpp"
#include "instrument.hpp"
#include "subscriber.hpp"

namespace {

namespace asio = boost::asio;
using lidar::bench::Broker;
using lidar::bench::Clock;
using lidar::bench::Collector;
using lidar::bench::FleetCounts;
using lidar::bench::HostCpu;
using lidar::bench::Instrument;
using lidar::bench::Scenario;
using lidar::bench::seconds;
using lidar::bench::unix_now;
using lidar::bench::Window;
using namespace std::chrono_literals;

Scenario g_scenario;

double seconds_since(Clock::time_point t) {
    return std::chrono::duration<double>(Clock::now() - t).count();
}

inline constexpr int kMaxProcesses = 16;

// What every process of the load writes and the main one reads: in memory mapped shared
// before the workers are forked (lock-free atomics work across processes).
struct Shared {
    Window window;
    FleetCounts counts;
    // Each process's clients, as last reported (every second).
    std::array<std::atomic<std::uint64_t>, kMaxProcesses> dropped{};
    std::array<std::atomic<std::uint64_t>, kMaxProcesses> connected{};
};
static_assert(std::atomic<double>::is_always_lock_free &&
              std::atomic<std::uint64_t>::is_always_lock_free);

class SharedBlock {
  public:
    SharedBlock() {
        void* p = ::mmap(nullptr, sizeof(Shared), PROT_READ | PROT_WRITE,
                         MAP_SHARED | MAP_ANONYMOUS, -1, 0);
        if (p == MAP_FAILED) throw std::runtime_error(lidar::bench::errno_text("mmap"));
        shared_ = new (p) Shared;
    }
    ~SharedBlock() {
        shared_->~Shared();
        ::munmap(shared_, sizeof(Shared));
    }
    SharedBlock(const SharedBlock&) = delete;
    SharedBlock& operator=(const SharedBlock&) = delete;
    [[nodiscard]] Shared& get() const noexcept { return *shared_; }

  private:
    Shared* shared_ = nullptr;
};

// Instruments first + 1 .. first + count on one io_context, run by a thread of their own.
class Fleet {
  public:
    Fleet(const Scenario& sc, int port, int first, int count, Shared& shared, int slot)
        : shared_(shared), slot_(static_cast<std::size_t>(slot)), rate_(sc.connect_rate) {
        for (int i = first + 1; i <= first + count; ++i)
            instruments_.push_back(
                std::make_unique<Instrument>(io_, sc, port, i, shared.counts, shared.window));
        // A batch per turn of the loop: the loop goes on with the first connections' births
        // while the rest start (each start is a short-lived connect thread). All at once is
        // a fleet coming back after a broker restart (the clients' backoff spreads it over
        // about a second); a rate is a fleet started over minutes.
        asio::post(io_, [this, batch = sc.connect_batch] { start_from(0, batch); });
        report();
        thread_ = std::thread([this] { io_.run(); });
    }
    ~Fleet() {
        asio::post(io_, [this] {
            pace_.cancel();
            report_.cancel();
            for (auto& i : instruments_) i->stop();
            work_.reset();
        });
        thread_.join();
        instruments_.clear();
    }
    Fleet(const Fleet&) = delete;
    Fleet& operator=(const Fleet&) = delete;

  private:
    // The clients' counts for the main process, every second (they are not thread-safe).
    void report() {
        std::uint64_t dropped = 0;
        std::uint64_t connected = 0;
        for (const auto& i : instruments_) {
            dropped += i->dropped();
            connected += i->connected() ? 1U : 0U;
        }
        shared_.dropped[slot_] = dropped;
        shared_.connected[slot_] = connected;
        report_.expires_after(1s);
        report_.async_wait([this](boost::system::error_code ec) {
            if (!ec) report();
        });
    }

    void start_from(std::size_t first, std::size_t batch) {
        const std::size_t last = std::min(instruments_.size(), first + batch);
        for (std::size_t i = first; i < last; ++i) instruments_[i]->start();
        if (last >= instruments_.size()) return;
        if (rate_ <= 0.0) {
            asio::post(io_, [this, last, batch] { start_from(last, batch); });
            return;
        }
        pace_.expires_after(seconds(static_cast<double>(batch) / rate_));
        pace_.async_wait([this, last, batch](boost::system::error_code ec) {
            if (!ec) start_from(last, batch);
        });
    }

    Shared& shared_;
    std::size_t slot_;
    double rate_;
    asio::io_context io_;
    asio::executor_work_guard<asio::io_context::executor_type> work_ = asio::make_work_guard(io_);
    std::vector<std::unique_ptr<Instrument>> instruments_;
    asio::steady_timer pace_{io_};
    asio::steady_timer report_{io_};
    std::thread thread_;
};

// Process k's share of n instruments: [begin(k), begin(k + 1)).
int share_begin(int n, int processes, int k) {
    return static_cast<int>(static_cast<long>(n) * k / processes);
}

// A worker process: its share of the instruments, started on the main process's word and
// stopped when the main process closes the pipe (or ends).
[[noreturn]] void run_worker(const Scenario& sc, int port, int n, int k, Shared& shared,
                             int go_fd) {
    ::prctl(PR_SET_PDEATHSIG, SIGTERM);
    int status = 0;
    try {
        char c = 0;
        if (::read(go_fd, &c, 1) == 1) {
            const int first = share_begin(n, sc.processes, k);
            Fleet fleet(sc, port, first, share_begin(n, sc.processes, k + 1) - first, shared, k);
            while (::read(go_fd, &c, 1) > 0) {
            }
        }
    } catch (const std::exception& e) {
        std::fprintf(stderr, "worker %d: %s\n", k, e.what());
        status = 1;
    }
    ::_exit(status);
}

// Processes 1 .. P - 1 of the load. One process holds at most about 4990 instruments: each
// client takes 4 descriptors (its socket, the loop's dup of it, libmosquitto's socketpair),
// and the hard limit of open files here is 20 000. Forked before this process starts any
// thread, so that each child is a whole copy.
class Workers {
  public:
    Workers(const Scenario& sc, int port, int n, Shared& shared) {
        for (int k = 1; k < sc.processes; ++k) {
            int fds[2];
            if (::pipe(fds) != 0) throw std::runtime_error(lidar::bench::errno_text("pipe"));
            const pid_t pid = ::fork();
            if (pid < 0) throw std::runtime_error(lidar::bench::errno_text("fork"));
            if (pid == 0) {
                // The siblings' pipes: held open here, they would never see their end.
                for (const int fd : go_) ::close(fd);
                ::close(fds[1]);
                run_worker(sc, port, n, k, shared, fds[0]);
            }
            ::close(fds[0]);
            go_.push_back(fds[1]);
            pids_.push_back(pid);
        }
    }
    ~Workers() {
        for (const int fd : go_) ::close(fd);
        for (const pid_t pid : pids_) {
            int status = 0;
            const auto until = Clock::now() + 20s;
            while (::waitpid(pid, &status, WNOHANG) != pid) {
                if (Clock::now() > until) {
                    ::kill(pid, SIGKILL);
                    ::waitpid(pid, &status, 0);
                    break;
                }
                std::this_thread::sleep_for(10ms);
            }
        }
    }
    Workers(const Workers&) = delete;
    Workers& operator=(const Workers&) = delete;

    void go() const {
        for (const int fd : go_) {
            if (::write(fd, "g", 1) != 1)
                throw std::runtime_error(lidar::bench::errno_text("write"));
        }
    }
    [[nodiscard]] double cpu_s() const {
        double total = 0.0;
        for (const pid_t pid : pids_) total += lidar::bench::proc_cpu_s(pid);
        return total;
    }

  private:
    std::vector<int> go_;
    std::vector<pid_t> pids_;
};

// Everything read at the start and at the end of the window.
struct Snapshot {
    Clock::time_point at;
    double broker_cpu_s = 0.0;
    double self_cpu_s = 0.0;
    HostCpu host;
    std::uint64_t published = 0;
    std::uint64_t received = 0;
    // The broker's own counts: packets of every kind (PUBLISH, PUBACK, PINGREQ) in and out, as
    // mosquitto 2.0.11's publish/messages/received leaves out retained messages, which are
    // most of this load; bytes.
    std::optional<Collector::Sys> sys_in, sys_out, bytes_in, bytes_out;
};

Snapshot snapshot(const Broker& broker, const Workers& workers, const Shared& shared,
                  const Collector& sub) {
    Snapshot s;
    s.at = Clock::now();
    s.broker_cpu_s = broker.cpu_s();
    s.self_cpu_s = lidar::bench::self_cpu_s() + workers.cpu_s();
    s.host = lidar::bench::host_cpu();
    s.published = shared.counts.published.load();
    s.received = sub.received();
    s.sys_in = sub.sys("messages/received");
    s.sys_out = sub.sys("messages/sent");
    s.bytes_in = sub.sys("bytes/received");
    s.bytes_out = sub.sys("bytes/sent");
    return s;
}

// The rate of a $SYS counter between two of its values (each timed by its arrival), or -1.
double sys_rate(const std::optional<Collector::Sys>& a, const std::optional<Collector::Sys>& b) {
    if (!a || !b || b->at <= a->at) return -1.0;
    return (b->value - a->value) / (b->at - a->at);
}

double nearest_rank(std::vector<double>& v, double p) {
    if (v.empty()) return -1.0;
    std::sort(v.begin(), v.end());
    const auto rank = static_cast<std::size_t>(std::ceil(p * static_cast<double>(v.size())));
    return v[std::clamp<std::size_t>(rank, 1, v.size()) - 1];
}

struct Result {
    std::size_t born = 0;
    double connect_s = 0.0;
    double in_per_s = 0.0, out_per_s = 0.0;
    double broker_in_per_s = -1.0, broker_out_per_s = -1.0, broker_dropped = -1.0;
    double broker_kib_in_per_s = -1.0, broker_kib_out_per_s = -1.0;
    double broker_cpu_pct = 0.0, load_cpu_pct = 0.0, host_cpu_pct = 0.0, other_cpu_pct = 0.0;
    double rss_mib = 0.0, hwm_mib = 0.0, retained = -1.0;
    double p50_ms = -1.0, p99_ms = -1.0, max_ms = -1.0;
    std::size_t samples = 0;
    std::uint64_t stamped = 0, dropped = 0, disconnects = 0;
    std::uint64_t connected = 0;
    std::int64_t lost = 0;
};

void figures(Result& r, const Snapshot& a, const Snapshot& b) {
    const double dt = std::chrono::duration<double>(b.at - a.at).count();
    r.in_per_s = static_cast<double>(b.published - a.published) / dt;
    r.out_per_s = static_cast<double>(b.received - a.received) / dt;
    r.broker_in_per_s = sys_rate(a.sys_in, b.sys_in);
    r.broker_out_per_s = sys_rate(a.sys_out, b.sys_out);
    r.broker_kib_in_per_s = sys_rate(a.bytes_in, b.bytes_in) / 1024.0;
    r.broker_kib_out_per_s = sys_rate(a.bytes_out, b.bytes_out) / 1024.0;
    r.broker_cpu_pct = 100.0 * (b.broker_cpu_s - a.broker_cpu_s) / dt;
    r.load_cpu_pct = 100.0 * (b.self_cpu_s - a.self_cpu_s) / dt;
    r.host_cpu_pct =
        100.0 * (b.host.busy - a.host.busy) / std::max(1.0, b.host.total - a.host.total);
    // What the rest of the machine took, in % of one core: the machine is shared, and a
    // compile beside the run takes the CPU the broker and the clients would have had.
    const auto cpus = static_cast<double>(std::max(1L, ::sysconf(_SC_NPROCESSORS_ONLN)));
    r.other_cpu_pct = r.host_cpu_pct * cpus - r.broker_cpu_pct - r.load_cpu_pct;
}

Result run_fleet(int n, const Scenario& sc) {
    Result r;
    Broker broker(sc.mosquitto, sc.max_queued, sc.nodelay);
    const SharedBlock block;
    Shared& shared = block.get();
    const Workers workers(sc, broker.port(), n, shared);
    const auto subscriber =
        lidar::bench::make_subscriber(sc.subscriber, broker.port(), shared.window);
    subscriber->wait_subscribed();
    const Collector& sub = subscriber->collector();

    const auto t_start = Clock::now();
    workers.go();
    const Fleet fleet(sc, broker.port(), 0, share_begin(n, sc.processes, 1), shared, 0);
    const auto connect_until = t_start + seconds(sc.connect_timeout_s);
    while (sub.born() < static_cast<std::size_t>(n) && Clock::now() < connect_until &&
           broker.running())
        std::this_thread::sleep_for(10ms);
    r.born = sub.born();
    r.connect_s = seconds_since(t_start);
    std::fprintf(stderr, "N=%d: %zu born in %.2f s; warm-up %.0f s, window %.0f s\n", n, r.born,
                 r.connect_s, sc.warmup_s, sc.window_s);
    if (!broker.running()) throw std::runtime_error("mosquitto exited:\n" + broker.log_tail());

    std::this_thread::sleep_for(seconds(sc.warmup_s));
    const double t0 = unix_now();
    shared.window.end = t0 + sc.window_s;
    shared.window.begin = t0;
    const Snapshot a = snapshot(broker, workers, shared, sub);
    std::this_thread::sleep_until(a.at + seconds(sc.window_s));
    const Snapshot b = snapshot(broker, workers, shared, sub);
    r.rss_mib = broker.memory_mib("VmRSS");
    r.hwm_mib = broker.memory_mib("VmHWM");
    if (const auto ret = sub.sys("retained messages/count")) r.retained = ret->value;
    figures(r, a, b);

    // The window's last messages still on their way (and a report of every process's clients).
    std::this_thread::sleep_for(seconds(std::max(sc.grace_s, 1.5)));
    for (int k = 0; k < sc.processes; ++k) {
        r.dropped += shared.dropped[static_cast<std::size_t>(k)].load();
        r.connected += shared.connected[static_cast<std::size_t>(k)].load();
    }
    if (const auto d = sub.sys("publish/messages/dropped")) r.broker_dropped = d->value;
    r.disconnects = shared.counts.disconnects.load();
    r.stamped = shared.counts.stamped.load();
    std::vector<double> lat = sub.latencies();
    r.samples = lat.size();
    r.lost = static_cast<std::int64_t>(r.stamped) - static_cast<std::int64_t>(r.samples);
    r.p50_ms = 1e3 * nearest_rank(lat, 0.50);
    r.p99_ms = 1e3 * nearest_rank(lat, 0.99);
    r.max_ms = lat.empty() ? -1.0 : 1e3 * lat.back();
    return r;
}

void BM_Fleet(benchmark::State& state) {
    const int n = static_cast<int>(state.range(0));
    Result r;
    for (auto _ : state) {
        try {
            r = run_fleet(n, g_scenario);
        } catch (const std::exception& e) {
            state.SkipWithError(e.what());
            return;
        }
        state.SetIterationTime(g_scenario.window_s);
    }
    auto& k = state.counters;
    k["born"] = static_cast<double>(r.born);
    k["connect_s"] = r.connect_s;
    k["in/s"] = r.in_per_s;
    k["out/s"] = r.out_per_s;
    k["brk_pkt_in/s"] = r.broker_in_per_s;
    k["brk_pkt_out/s"] = r.broker_out_per_s;
    k["brk_KiB_in/s"] = r.broker_kib_in_per_s;
    k["brk_KiB_out/s"] = r.broker_kib_out_per_s;
    k["brk_cpu%"] = r.broker_cpu_pct;
    k["brk_rss_MiB"] = r.rss_mib;
    k["brk_peak_MiB"] = r.hwm_mib;
    k["retained"] = r.retained;
    k["load_cpu%"] = r.load_cpu_pct;
    k["host_cpu%"] = r.host_cpu_pct;
    k["other_cpu%"] = r.other_cpu_pct;
    k["p50_ms"] = r.p50_ms;
    k["p99_ms"] = r.p99_ms;
    k["max_ms"] = r.max_ms;
    k["samples"] = static_cast<double>(r.samples);
    k["lost"] = static_cast<double>(r.lost);
    k["dropped"] = static_cast<double>(r.dropped);
    k["brk_dropped"] = r.broker_dropped;
    k["reconnects"] = static_cast<double>(r.disconnects);
}

// --name=value options of this program, taken out of argv before Google Benchmark reads it.
bool take_option(std::string_view arg, std::string_view name, std::string& value) {
    const std::string prefix = "--" + std::string(name) + "=";
    if (!arg.starts_with(prefix)) return false;
    value = std::string(arg.substr(prefix.size()));
    return true;
}

void usage() {
    std::fprintf(
        stderr,
        "usage: mqtt_fleet_load [--instruments=10,100,1000] [--window=S] [--warmup=S]\n"
        "  [--status-interval=S] [--change-hz=X] [--summary-interval=S] [--event-interval=S]\n"
        "  [--connect-timeout=S] [--connect-batch=N] [--connect-rate=X] [--processes=P]\n"
        "  [--max-queued=N] [--nodelay=true|false] [--subscriber=client|poll] [--mosquitto=PATH]\n"
        "  [Google Benchmark flags]\n");
}

std::vector<long> parse_options(int& argc, char** argv) {
    std::vector<long> sizes = {10, 100, 1000};
    Scenario& sc = g_scenario;
    const std::vector<std::pair<const char*, double*>> numbers = {
        {"window", &sc.window_s},
        {"warmup", &sc.warmup_s},
        {"grace", &sc.grace_s},
        {"status-interval", &sc.status_interval_s},
        {"change-hz", &sc.change_hz},
        {"summary-interval", &sc.summary_interval_s},
        {"event-interval", &sc.event_interval_s},
        {"connect-timeout", &sc.connect_timeout_s}};
    int out = 1;
    for (int i = 1; i < argc; ++i) {
        const std::string_view arg = argv[i];
        std::string v;
        bool ours = false;
        for (const auto& [name, target] : numbers) {
            if (take_option(arg, name, v)) {
                *target = std::stod(v);
                ours = true;
            }
        }
        if (take_option(arg, "instruments", v)) {
            sizes.clear();
            std::istringstream in(v);
            for (std::string item; std::getline(in, item, ',');) sizes.push_back(std::stol(item));
            ours = true;
        } else if (take_option(arg, "connect-batch", v)) {
            sc.connect_batch = std::max<std::size_t>(1U, std::stoul(v));
            ours = true;
        } else if (take_option(arg, "processes", v)) {
            sc.processes = std::clamp(std::stoi(v), 1, kMaxProcesses);
            ours = true;
        } else if (take_option(arg, "connect-rate", v)) {
            sc.connect_rate = std::stod(v);
            ours = true;
        } else if (take_option(arg, "nodelay", v)) {
            sc.nodelay = v == "true" || v == "1";
            ours = true;
        } else if (take_option(arg, "max-queued", v)) {
            sc.max_queued = std::stol(v);
            ours = true;
        } else if (take_option(arg, "subscriber", v)) {
            sc.subscriber = v;
            ours = true;
        } else if (take_option(arg, "mosquitto", v)) {
            sc.mosquitto = v;
            ours = true;
        } else if (arg == "--help" || arg == "-h") {
            usage();
        }
        if (!ours) argv[out++] = argv[i];
    }
    argc = out;
    return sizes;
}

}  // namespace

int main(int argc, char** argv) {
    std::vector<long> sizes;
    try {
        sizes = parse_options(argc, argv);
    } catch (const std::exception& e) {
        std::fprintf(stderr, "mqtt_fleet_load: bad option: %s\n", e.what());
        usage();
        return 2;
    }
    ::signal(SIGPIPE, SIG_IGN);
    // N clients each log their connection at info level.
    spdlog::set_level(spdlog::level::err);
    const rlim_t files = lidar::bench::raise_open_files();
    const Scenario& sc = g_scenario;
    std::fprintf(stderr,
                 "per instrument: refresh every %.1f s, %.2f changes/s, a summary every %.1f s, an "
                 "event every %.1f s; warm-up %.0f s, window %.0f s; open files %llu\n",
                 sc.status_interval_s, sc.change_hz, sc.summary_interval_s, sc.event_interval_s,
                 sc.warmup_s, sc.window_s, static_cast<unsigned long long>(files));
    for (const long n : sizes) {
        // 4 descriptors per client (Workers).
        const long need = 4 * ((n + sc.processes - 1) / sc.processes) + 64;
        if (static_cast<rlim_t>(need) > files)
            std::fprintf(stderr,
                         "N=%ld needs about %ld open files per process, the limit is %llu: try "
                         "--processes\n",
                         n, need, static_cast<unsigned long long>(files));
        benchmark::RegisterBenchmark("BM_Fleet", BM_Fleet)
            ->Arg(n)
            ->Iterations(1)
            ->UseManualTime()
            ->Unit(benchmark::kSecond);
    }
    benchmark::Initialize(&argc, argv);
    if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
    benchmark::RunSpecifiedBenchmarks();
    benchmark::Shutdown();
    return 0;
}
