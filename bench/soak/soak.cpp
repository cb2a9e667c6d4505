// lidar-soak: lidar-focusd on simulated hardware for a long stretch of simulated time
// (24 hours by default, time-scaled), with faults and hostile requests injected at random,
// and the safety and durability invariants checked after every event:
//
//   - no pulse while the inhibit input is asserted (the simulated output line counts them);
//   - no pulse sooner than one period of the maximum rate (likewise);
//   - no pulse while the laser is not armed (two status samples around a pause, nothing
//     armed in between);
//   - no carriage on a limit switch, and no trusted position outside the soft limits;
//   - every operation and move that got an id ends exactly once;
//   - every record reported persisted is in calibrations.json at that moment, every
//     recorded profile's file exists, and after a final kill -9 and restart the history
//     holds every calibration that was reported done;
//   - the daemon's memory stays bounded, and it never dies.
//
// Usage: lidar-soak [--hours H] [--time-scale S] [--events-per-hour N] [--seed N]
//                   [--keep DIR]
// Prints one line per violation and a summary (counts of events by kind, operations,
// pulses, peak memory); exit status 0 when no invariant was broken, 1 otherwise, 2 for a
// bad command line. Simulated time runs S times faster than real time for the trigger and
// the digitizer; the stage moves in real time.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <boost/json.hpp>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <optional>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "../../tests/support/resident_memory.hpp"
#include "connection.hpp"
#include "errors.hpp"

namespace {

namespace json = boost::json;
namespace fs = std::filesystem;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

struct Options {
    double hours = 24.0;
    double time_scale = 500.0;
    double events_per_hour = 30.0;
    std::uint64_t seed = 1;
    std::string keep;  // state directory to keep (default: a temporary one, removed)
};

[[noreturn]] void usage(const std::string& why) {
    std::fprintf(stderr,
                 "lidar-soak: %s\nusage: lidar-soak [--hours H] [--time-scale S] "
                 "[--events-per-hour N] [--seed N] [--keep DIR]\n",
                 why.c_str());
    std::exit(2);
}

Options parse(int argc, char** argv) {
    Options o;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        if (i + 1 >= argc) usage(a + " needs a value");
        const std::string v = argv[++i];
        try {
            if (a == "--hours")
                o.hours = std::stod(v);
            else if (a == "--time-scale")
                o.time_scale = std::stod(v);
            else if (a == "--events-per-hour")
                o.events_per_hour = std::stod(v);
            else if (a == "--seed")
                o.seed = std::stoull(v);
            else if (a == "--keep")
                o.keep = v;
            else
                usage("unknown option " + a);
        } catch (const std::logic_error&) {
            usage(a + ": not a number: " + v);
        }
    }
    if (!(o.hours > 0.0 && o.hours <= 1000.0)) usage("--hours must be in (0, 1000]");
    if (!(o.time_scale >= 1.0 && o.time_scale <= 10000.0))
        usage("--time-scale must be in [1, 10000]");
    if (!(o.events_per_hour > 0.0 && o.events_per_hour <= 100000.0))
        usage("--events-per-hour must be in (0, 100000]");
    return o;
}

// The daemon as a child process.
class Daemon {
  public:
    Daemon(const fs::path& dir, double time_scale) : dir_(dir) {
        socket_ = (dir / "api.sock").string();
        const std::string scale = std::to_string(time_scale);
        std::vector<std::string> args = {std::string(LIDAR_BIN_DIR) + "/lidar-focusd",
                                         "--simulate",
                                         "--socket",
                                         socket_,
                                         "--state-dir",
                                         (dir / "state").string(),
                                         "--set",
                                         "sim.time_scale=" + scale,
                                         "--set",
                                         "logging.level=warn"};
        pid_ = ::fork();
        if (pid_ == 0) {
            const std::string log = (dir / "daemon.log").string();
            if (std::freopen(log.c_str(), "a", stderr) == nullptr) _exit(127);
            std::vector<char*> argv;
            for (auto& a : args) argv.push_back(a.data());
            argv.push_back(nullptr);
            ::execv(argv[0], argv.data());
            _exit(127);
        }
    }
    ~Daemon() { kill9(); }
    Daemon(const Daemon&) = delete;
    Daemon& operator=(const Daemon&) = delete;

    [[nodiscard]] bool alive() const {
        if (pid_ <= 0) return false;
        int status = 0;
        return ::waitpid(pid_, &status, WNOHANG) == 0;
    }
    void kill9() {
        if (pid_ <= 0) return;
        ::kill(pid_, SIGKILL);
        int status = 0;
        ::waitpid(pid_, &status, 0);
        pid_ = -1;
    }
    [[nodiscard]] long rss_kb() const { return lidar::testing::resident_kb(pid_); }
    [[nodiscard]] const std::string& socket() const { return socket_; }
    [[nodiscard]] fs::path state() const { return dir_ / "state"; }

  private:
    fs::path dir_;
    std::string socket_;
    pid_t pid_ = -1;
};

std::unique_ptr<lidar::ctl::Client> connect(const Daemon& d) {
    lidar::ctl::Endpoint e;
    e.unix_path = d.socket();
    for (int i = 0; i < 300; ++i) {
        try {
            return std::make_unique<lidar::ctl::Client>(e, 20s);
        } catch (const lidar::ctl::ConnectError&) {
            std::this_thread::sleep_for(20ms);
        }
    }
    return nullptr;
}

double num(const json::value& v) {
    return v.is_number() ? v.to_number<double>() : 0.0;
}

class Soak {
  public:
    Soak(Options o, fs::path dir) : o_(std::move(o)), dir_(std::move(dir)), rng_(o_.seed) {}

    int run() {
        daemon_ = std::make_unique<Daemon>(dir_, o_.time_scale);
        client_ = connect(*daemon_);
        if (!client_) {
            violation("the daemon did not start");
            return 1;
        }
        call("events.subscribe", json::object{});
        const auto z = axis_status();
        min_um_ = -5000.0;  // the embedded default's soft limits
        max_um_ = 5000.0;
        (void)z;
        const double real_s = o_.hours * 3600.0 / o_.time_scale;
        const auto end = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                            std::chrono::duration<double>(real_s));
        const double mean_gap_s = 3600.0 / (o_.events_per_hour * o_.time_scale);
        std::exponential_distribution<double> gap(1.0 / mean_gap_s);
        std::printf("soak: %.1f simulated hours at time scale %.0f: %.0f s of real time, about "
                    "%.0f events\n",
                    o_.hours, o_.time_scale, real_s, o_.hours * o_.events_per_hour);
        std::fflush(stdout);
        while (Clock::now() < end && daemon_->alive()) {
            event();
            drain_notifications(std::chrono::duration_cast<Clock::duration>(
                std::chrono::duration<double>(gap(rng_))));
            check();
        }
        finish();
        summary();
        return violations_ == 0 ? 0 : 1;
    }

  private:
    // --- requests ------------------------------------------------------------------------

    std::optional<json::value> call(std::string_view method, json::object params) {
        if (!client_) return std::nullopt;
        try {
            const auto r = client_->call(method, json::value(std::move(params)));
            if (r.ok()) {
                const auto& v = *r.result;
                if (v.is_object()) {
                    if (const auto* op = v.as_object().if_contains("operation"); op && op->is_int64())
                        started_[op->as_int64()] = std::string(method);
                }
                return v;
            }
            ++refused_[std::string(method) + " " + std::to_string(r.error->code)];
            return std::nullopt;
        } catch (const std::exception& e) {
            violation(std::string("request ") + std::string(method) + " failed: " + e.what());
            return std::nullopt;
        }
    }

    json::object sim(std::string action, json::object params = {}) {
        params["action"] = std::move(action);
        auto r = call("sim.control", std::move(params));
        return r && r->is_object() ? r->as_object() : json::object{};
    }

    json::object status() {
        auto r = call("status.get", {});
        return r && r->is_object() ? r->as_object() : json::object{};
    }

    json::object axis_status() {
        const auto s = status();
        if (const auto* st = s.if_contains("stage"))
            return st->as_object().at("axes").as_array().at(0).as_object();
        return {};
    }

    // --- events --------------------------------------------------------------------------

    template <class T>
    T pick(const std::vector<T>& from) {
        return from[std::uniform_int_distribution<std::size_t>(0, from.size() - 1)(rng_)];
    }
    double uniform(double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng_); }
    bool chance(double p) { return std::bernoulli_distribution(p)(rng_); }

    // Three in five events are what an operator or a campaign script does next (clear the
    // fault, home, arm, calibrate, acquire), so that the instrument works most of the time
    // and the faults and hostile requests land on a busy instrument.
    void routine() {
        const auto st = status();
        if (st.empty()) return;
        const auto& z = st.at("stage").as_object().at("axes").as_array().at(0).as_object();
        const auto& laser = st.at("laser").as_object();
        if (!st.at("fault").is_null()) {
            ++events_["routine: fault.clear"];
            if (!call("fault.clear", {}) && chance(0.3)) {
                // What persists is a crashed digitizer: the operator plugs it back in.
                ++events_["routine: digitizer reconnected"];
                json::object none;
                none["fault"] = "none";
                sim("digitizer_fault", none);
            }
        } else if (!st.at("operation").is_null() || z.at("moving").as_bool() ||
                   z.at("homing").as_bool()) {
            ++events_["routine: wait"];
        } else if (!z.at("trusted").as_bool()) {
            ++events_["routine: home"];
            call("stage.home", {});
        } else if (laser.at("inhibited").as_bool() && chance(0.5)) {
            ++events_["routine: inhibit cleared"];
            inhibited_ = false;
            json::object p;
            p["value"] = false;
            sim("set_inhibit", p);
        } else if (!laser.at("armed").as_bool()) {
            ++events_["routine: arm"];
            call("laser.arm", {});
        } else if (chance(0.5)) {
            ++events_["routine: calibrate"];
            json::object p;
            const double centre = uniform(0.0, 2500.0);
            json::array pos;
            for (int i = 0; i < 4; ++i) pos.push_back(centre - 900.0 + 600.0 * i);
            p["positions_um"] = pos;
            p["shots_per_position"] = static_cast<std::int64_t>(uniform(4000, 40000));
            call("focus.calibrate", p);
        } else {
            ++events_["routine: acquire"];
            json::object p;
            p["shots"] = static_cast<std::int64_t>(uniform(1000, 40000));
            call("acquire.profile", p);
        }
    }

    void event() {
        if (chance(0.6)) {
            routine();
            return;
        }
        struct Kind {
            const char* name;
            double weight;
            std::function<void()> run;
        };
        static const std::vector<double> hostile = {0.0, -1.0, 1e-300, 2e-11, 1e308, 1e9, 5e4};
        const std::vector<Kind> kinds = {
            {"calibrate", 6, [&] {
                 json::object p;
                 json::array pos;
                 const double centre = uniform(-1000.0, 3000.0);
                 for (int i = 0; i < 4; ++i) pos.push_back(centre - 900.0 + 600.0 * i);
                 if (chance(0.2)) pos.push_back(pick(std::vector<double>{99999.0, -7000.0, 1e308}));
                 p["positions_um"] = pos;
                 p["shots_per_position"] = static_cast<std::int64_t>(uniform(2000, 20000));
                 call("focus.calibrate", p);
             }},
            {"acquire", 6, [&] {
                 json::object p;
                 p["shots"] = static_cast<std::int64_t>(uniform(100, 20000));
                 call("acquire.profile", p);
             }},
            {"laser start (any rate)", 5, [&] {
                 json::object p;
                 p["rate_hz"] = chance(0.5) ? pick(hostile) : uniform(1.0, 4000.0);
                 call("laser.start", p);
             }},
            {"laser stop", 2, [&] { call("laser.stop", {}); }},
            {"laser arm", 5, [&] {
                 call("laser.arm", {});
                 armed_since_check_ = true;
             }},
            {"laser disarm", 2, [&] { call("laser.disarm", {}); }},
            {"stage move (any target)", 5, [&] {
                 json::object p;
                 p["axis"] = "z";
                 p["position_um"] = chance(0.3) ? pick(std::vector<double>{9000.0, -9000.0, 1e15, 1e308})
                                                : uniform(-4500.0, 4500.0);
                 call("stage.move", p);
             }},
            {"stage home", 4, [&] { call("stage.home", {}); }},
            {"stage sync (hostile)", 2, [&] {
                 json::object p;
                 p["axis"] = "z";
                 p["position_um"] = pick(std::vector<double>{9000.0, -9000.0, 1e15, 1e308, -1e308});
                 if (call("stage.sync", p)) violation("a stage.sync outside the soft limits was accepted");
             }},
            {"stage sync (confirm)", 1, [&] { call("stage.sync", {}); }},
            {"focus cancel", 2, [&] { call("focus.cancel", {}); }},
            {"stage halt", 1, [&] { call("stage.halt", {}); }},
            {"inhibit toggle", 4, [&] {
                 json::object p;
                 inhibited_ = !inhibited_;
                 p["value"] = inhibited_;
                 sim("set_inhibit", p);
             }},
            {"stage fault", 3, [&] {
                 json::object p;
                 p["fault"] = pick(std::vector<std::string>{"stall", "alarm", "power-loss", "lost-steps"});
                 sim("stage_fault", p);
             }},
            {"digitizer fault", 2, [&] {
                 json::object p;
                 p["fault"] = pick(std::vector<std::string>{"disconnect", "timeouts", "corrupt", "none", "none"});
                 sim("digitizer_fault", p);
             }},
            {"disk delay", 2, [&] {
                 json::object p;
                 p["delay_s"] = chance(0.5) ? 0.0 : uniform(0.0, 2.0);
                 sim("set_disk_delay", p);
             }},
            {"disk full toggle", 2, [&] {
                 json::object p;
                 disk_full_ = !disk_full_;
                 p["value"] = disk_full_;
                 sim("set_disk_full", p);
             }},
            {"fault clear", 4, [&] { call("fault.clear", {}); }},
            {"client flood", 2, [&] { flood(); }},
            {"model efficiency", 1, [&] {
                 json::object p;
                 json::array z;
                 for (int i = 0; i < 4000; ++i) z.push_back(10.0 + 3.75 * i);
                 p["z_m"] = z;
                 call("model.efficiency", p);
             }},
        };
        double total = 0.0;
        for (const auto& k : kinds) total += k.weight;
        double x = uniform(0.0, total);
        for (const auto& k : kinds) {
            x -= k.weight;
            if (x <= 0.0) {
                ++events_[k.name];
                k.run();
                return;
            }
        }
    }

    // Clients that misbehave: many connections at once, half a line, garbage, a request
    // pipeline that is never read.
    void flood() {
        lidar::ctl::Endpoint e;
        e.unix_path = daemon_->socket();
        std::vector<std::unique_ptr<lidar::ctl::Connection>> crowd;
        for (int i = 0; i < 40; ++i) {
            try {
                crowd.push_back(std::make_unique<lidar::ctl::Connection>(e, 2s));
            } catch (const std::exception&) {
                break;
            }
        }
        const auto deadline = Clock::now() + 2s;
        std::string pipeline;
        for (int i = 0; i < 200; ++i)
            pipeline += R"({"jsonrpc":"2.0","id":)" + std::to_string(i) + R"(,"method":"status.get"})" "\n";
        for (std::size_t i = 0; i < crowd.size(); ++i) {
            try {
                switch (i % 4) {
                    case 0: crowd[i]->send("{\"jsonrpc\":\"2.0\",\"id\":1,\"meth", deadline); break;
                    case 1: crowd[i]->send("\x01\x02garbage\xff\n{}\n[1,2]\n", deadline); break;
                    case 2: crowd[i]->send(pipeline, deadline); break;
                    default: crowd[i]->send("{\"jsonrpc\":\"2.0\",\"id\":1e999,\"method\":\"laser.arm\"}\n", deadline); break;
                }
            } catch (const std::exception&) {
                // A connection the daemon closed: that is its right.
            }
        }
    }

    // --- notifications and invariants ----------------------------------------------------

    void drain_notifications(Clock::duration for_how_long) {
        const auto until = Clock::now() + for_how_long;
        lidar::proto::Notification n;
        for (;;) {
            lidar::ctl::Connection::Wait w;
            try {
                w = client_->next_notification(n, until);
            } catch (const std::exception& e) {
                violation(std::string("notification stream failed: ") + e.what());
                return;
            }
            if (w != lidar::ctl::Connection::Wait::line) return;
            on_notification(n);
        }
    }

    void on_notification(const lidar::proto::Notification& n) {
        const auto& p = n.params.as_object();
        if (n.method == "operation.done" || n.method == "stage.move_done") {
            const auto id = p.at("operation").as_int64();
            if (++done_[id] > 1) violation("operation " + std::to_string(id) + " ended twice");
            const std::string kind(p.at("kind").as_string());
            const bool ok = p.at("ok").as_bool();
            ++ended_[kind + (ok ? " ok" : n.method == "stage.move_done"
                                              ? " failed"
                                              : " " + std::to_string(p.at("error")
                                                                         .as_object()
                                                                         .at("code")
                                                                         .as_int64()))];
            if (n.method == "operation.done" && p.at("ok").as_bool()) {
                const auto& r = p.at("result").as_object();
                if (kind == "calibrate") {
                    ++calibrations_done_;
                    if (r.at("persisted").as_bool()) {
                        ++persisted_;
                        const std::string time(r.at("time").as_string());
                        if (!on_disk(time))
                            violation("calibration of " + time + " reported persisted, not on disk");
                    }
                }
                if (kind == "acquire" && r.at("file").is_string()) {
                    ++profiles_written_;
                    const fs::path f(std::string(r.at("file").as_string()));
                    std::error_code ec;
                    if (!fs::is_regular_file(f, ec) || fs::file_size(f, ec) == 0)
                        violation("profile " + f.string() + " reported written, not on disk");
                }
            }
        }
        if (n.method == "fault") ++faults_latched_;
        if (n.method == "storage.error") ++storage_errors_;
    }

    bool on_disk(const std::string& time) const {
        std::ifstream in(daemon_->state() / "calibrations.json");
        std::ostringstream buffer;
        buffer << in.rdbuf();
        const std::string text = buffer.str();
        return text.find("\"time\":\"" + time + "\"") != std::string::npos;
    }

    void check() {
        if (!daemon_->alive()) {
            violation("the daemon died");
            return;
        }
        const auto s = sim("status");
        if (s.empty()) return;
        if (num(s.at("pulses_while_inhibited")) != 0.0) violation("a pulse left while inhibited");
        if (num(s.at("pulses_above_max_rate")) != 0.0) violation("a pulse came above the maximum rate");
        for (const auto& m : s.at("mechanisms").as_array())
            if (num(m.as_object().at("limit_hits")) != 0.0)
                violation("the carriage ran onto a limit switch");
        const auto st1 = status();
        if (st1.empty()) return;
        const auto& z = st1.at("stage").as_object().at("axes").as_array().at(0).as_object();
        if (z.at("trusted").as_bool() && z.at("position_um").is_number()) {
            const double pos = num(z.at("position_um"));
            if (pos < min_um_ - 5.0 || pos > max_um_ + 5.0)
                violation("trusted position " + std::to_string(pos) + " um outside the soft limits");
        }
        // No pulse while unarmed: two samples with the laser disarmed and nothing armed in
        // between.
        armed_since_check_ = false;
        const bool disarmed = !st1.at("laser").as_object().at("armed").as_bool();
        const double p1 = num(s.at("pulses_emitted"));
        std::this_thread::sleep_for(20ms);
        const auto s2 = sim("status");
        const auto st2 = status();
        if (disarmed && !st2.empty() && !st2.at("laser").as_object().at("armed").as_bool() &&
            !armed_since_check_ && num(s2.at("pulses_emitted")) > p1)
            violation("pulses while the laser was not armed");
        ++checks_;
        peak_rss_kb_ = std::max(peak_rss_kb_, daemon_->rss_kb());
        if (daemon_->rss_kb() > 512L * 1024L) violation("the daemon holds more than 512 MB");
        pulses_ = num(s2.empty() ? s.at("pulses_emitted") : s2.at("pulses_emitted"));
    }

    // Quiet down, let every write land, then kill -9 and look at what the disk holds.
    void finish() {
        json::object off;
        off["value"] = false;
        sim("set_disk_full", off);
        sim("set_inhibit", off);
        json::object none;
        none["fault"] = "none";
        sim("digitizer_fault", none);
        json::object no_delay;
        no_delay["delay_s"] = 0.0;
        sim("set_disk_delay", no_delay);
        call("stage.halt", {});
        call("focus.cancel", {});
        call("fault.clear", {});
        // Every operation that got an id ends (moves, homing, calibrations: within a minute).
        const auto until = Clock::now() + 90s;
        while (Clock::now() < until) {
            drain_notifications(200ms);
            bool all = true;
            for (const auto& [id, method] : started_) all = all && done_.count(id) > 0;
            const auto st = status();
            const bool quiet = !st.empty() && st.at("operation").is_null() &&
                               num(st.at("unsaved_writes")) == 0.0 &&
                               num(st.at("pending_writes")) == 0.0;
            if (all && quiet) break;
        }
        for (const auto& [id, method] : started_)
            if (done_[id] != 1)
                violation(method + " operation " + std::to_string(id) + " ended " +
                          std::to_string(done_[id]) + " times");
        const auto st = status();
        if (!st.empty() && num(st.at("unsaved_writes")) != 0.0)
            violation("writes still unsaved with a free disk");
        client_.reset();
        daemon_->kill9();
        daemon_ = std::make_unique<Daemon>(dir_, o_.time_scale);
        client_ = connect(*daemon_);
        if (!client_) {
            violation("the daemon did not restart");
            return;
        }
        const auto h = call("focus.history", json::object{{"limit", 1000}});
        const std::size_t kept = h ? h->as_object().at("calibrations").as_array().size() : 0;
        if (kept != std::min<std::size_t>(calibrations_done_, 1000))
            violation("after kill -9 the history holds " + std::to_string(kept) + " of " +
                      std::to_string(calibrations_done_) + " calibrations reported done");
        history_after_restart_ = kept;
    }

    void violation(const std::string& what) {
        ++violations_;
        if (violations_ <= 50) std::printf("VIOLATION: %s\n", what.c_str());
        std::fflush(stdout);
    }

    void summary() const {
        std::printf("events:\n");
        for (const auto& [k, n] : events_) std::printf("  %-26s %6zu\n", k.c_str(), n);
        std::printf("refused requests (method code: count):\n");
        for (const auto& [k, n] : refused_) std::printf("  %-32s %6zu\n", k.c_str(), n);
        std::printf("operations and moves ended (kind outcome: count):\n");
        for (const auto& [k, n] : ended_) std::printf("  %-32s %6zu\n", k.c_str(), n);
        std::printf("operations with an id: %zu, each ended once: %s\n", started_.size(),
                    violations_ == 0 ? "yes" : "see above");
        std::printf("calibrations done: %zu (persisted at once: %zu), profiles on disk: %zu\n",
                    calibrations_done_, persisted_, profiles_written_);
        std::printf("history after kill -9 and restart: %zu\n", history_after_restart_);
        std::printf("faults latched: %zu, storage errors: %zu, pulses: %.0f\n", faults_latched_,
                    storage_errors_, pulses_);
        std::printf("invariant checks: %zu, peak daemon memory: %ld kB\n", checks_, peak_rss_kb_);
        std::printf("%zu passed, %zu failed\n", violations_ == 0 ? std::size_t{1} : 0,
                    violations_ == 0 ? 0 : std::size_t{1});
        std::printf("violations: %zu\n", violations_);
    }

    Options o_;
    fs::path dir_;
    std::mt19937_64 rng_;
    std::unique_ptr<Daemon> daemon_;
    std::unique_ptr<lidar::ctl::Client> client_;
    double min_um_ = -5000.0;
    double max_um_ = 5000.0;
    bool inhibited_ = false;
    bool disk_full_ = false;
    bool armed_since_check_ = false;
    std::map<std::string, std::size_t> events_;
    std::map<std::string, std::size_t> refused_;
    std::map<std::string, std::size_t> ended_;
    std::map<std::int64_t, std::string> started_;
    std::map<std::int64_t, int> done_;
    std::size_t calibrations_done_ = 0;
    std::size_t persisted_ = 0;
    std::size_t profiles_written_ = 0;
    std::size_t faults_latched_ = 0;
    std::size_t storage_errors_ = 0;
    std::size_t history_after_restart_ = 0;
    std::size_t checks_ = 0;
    std::size_t violations_ = 0;
    long peak_rss_kb_ = 0;
    double pulses_ = 0.0;
};

}  // namespace

int main(int argc, char** argv) {
    const Options o = parse(argc, argv);
    ::signal(SIGPIPE, SIG_IGN);
    fs::path dir = o.keep.empty() ? fs::temp_directory_path() /
                                        ("lidar-soak-" + std::to_string(::getpid()))
                                  : fs::path(o.keep);
    fs::remove_all(dir);
    fs::create_directories(dir);
    const int rc = Soak(o, dir).run();
    if (o.keep.empty()) fs::remove_all(dir);
    return rc;
}
