// build/bin/lidar-focusd: the instrument service. See `lidar-focusd --help`.
//
// One Boost.Asio event loop owns the API sessions, timers and the instrument state
// machine; drivers do their blocking work on their own threads and post results back;
// model fits run on a worker pool. A separate watchdog thread stops the laser train and
// the stage if the event loop stalls. Under systemd: READY=1 once the API serves, STATUS=
// with the state, WATCHDOG=1 from the event loop at half WatchdogSec; SIGTERM stops
// cleanly (trigger off, stage halted, state saved).
//
// Exit status: 0 after a clean stop, 1 on a start-up failure (a device or socket that
// cannot be opened), 2 for a bad command line or configuration.
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/sinks/systemd_sink.h>
#include <spdlog/spdlog.h>
#include <systemd/sd-daemon.h>

#include <atomic>
#include <boost/asio/io_context.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/steady_timer.hpp>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <lidar/config/config.hpp>
#include <lidar/core/version.hpp>
#include <lidar/proto/registry.hpp>
#include <thread>

#include "api_server.hpp"
#include "instrument.hpp"
#include "methods.hpp"
#include "mqtt_bridge.hpp"
#include "web_server.hpp"
#include "persistence.hpp"


namespace {

namespace asio = boost::asio;
using namespace std::chrono_literals;

// The layout is help2man's (man/CMakeLists.txt makes lidar-focusd(8) from it): "Usage:"
// and "  or:" lines, an "Options:" heading, two spaces between an option and its text.
constexpr const char* kUsage = R"(Usage: lidar-focusd (--config FILE | --simulate) [options]
  or:  lidar-focusd --check-config FILE [--set KEY=VALUE]...
  or:  lidar-focusd --print-default-config

The control service of a fiber-coupled lidar receiver: drives the focus stage, fires the
laser trigger, reads the digitizer, calibrates the fiber focus against the embedded
capture-efficiency model, and serves the JSON-RPC API (lidarctl is its client).

Options:
  --config FILE          run with this configuration (TOML)
  --simulate             run with the embedded default: every device simulated
  --set KEY=VALUE        override one configuration key (repeatable), e.g.
                         --set sim.truth.s0_um=1500 --set stage.axis.0.backlash_um=20
  --socket PATH          the API's Unix socket (overrides api.unix_socket)
  --state-dir DIR        calibration history and stage reference (overrides service.state_dir)
  --check-config FILE    validate FILE (and the overrides), print the verdict, exit 0 or 2
  --print-default-config
                         print the embedded default configuration and exit
  --version              print the version and git commit and exit
  --help                 print this help and exit
)";

[[noreturn]] void usage_error(const std::string& what) {
    std::fprintf(stderr, "lidar-focusd: %s\n%s", what.c_str(), kUsage);
    std::exit(2);
}

struct Options {
    std::optional<std::string> config;
    bool simulate = false;
    std::optional<std::string> check;
    std::vector<std::string> overrides;
    std::optional<std::string> socket;
    std::optional<std::string> state_dir;
};

Options parse(int argc, char** argv) {
    Options o;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        auto value = [&]() -> std::string {
            if (i + 1 >= argc) usage_error(a + " needs a value");
            return argv[++i];
        };
        if (a == "--help" || a == "-h") {
            std::fputs(kUsage, stdout);
            std::exit(0);
        } else if (a == "--version") {
            std::printf("%s\n", lidar::version_line("lidar-focusd").c_str());
            std::exit(0);
        } else if (a == "--print-default-config") {
            std::fwrite(lidar::config::default_config_text().data(), 1,
                        lidar::config::default_config_text().size(), stdout);
            std::exit(0);
        } else if (a == "--config") {
            o.config = value();
        } else if (a == "--simulate") {
            o.simulate = true;
        } else if (a == "--check-config") {
            o.check = value();
        } else if (a == "--set") {
            o.overrides.push_back(value());
        } else if (a == "--socket") {
            o.socket = value();
        } else if (a == "--state-dir") {
            o.state_dir = value();
        } else {
            usage_error("unknown option '" + a + "'");
        }
    }
    if (o.check) return o;
    if (o.config.has_value() == o.simulate)
        usage_error("give exactly one of --config FILE and --simulate");
    return o;
}

void setup_logging(const lidar::config::LoggingConfig& cfg) {
    std::vector<spdlog::sink_ptr> sinks;
    // Under systemd (JOURNAL_STREAM set) or when asked, log to the journal with priorities;
    // otherwise to stderr.
    if (cfg.journald || std::getenv("JOURNAL_STREAM") != nullptr)
        sinks.push_back(std::make_shared<spdlog::sinks::systemd_sink_mt>("lidar-focusd"));
    else
        sinks.push_back(std::make_shared<spdlog::sinks::stderr_color_sink_mt>());
    auto logger = std::make_shared<spdlog::logger>("lidar-focusd", sinks.begin(), sinks.end());
    logger->set_level(spdlog::level::from_str(cfg.level));
    logger->flush_on(spdlog::level::info);
    spdlog::set_default_logger(logger);
}

void notify(const std::string& what) {
    sd_notify(0, what.c_str());
}

// --check-config: the file and what the start would read besides it (the token file).
int check_config(const Options& opt) {
    try {
        const lidar::config::Config cfg = lidar::config::load(*opt.check, opt.overrides);
        try {
            if ((cfg.api.tcp_enabled || cfg.web.enabled) && !cfg.api.operator_token_file.empty())
                (void)lidar::daemon::read_operator_token(cfg.api.operator_token_file);
            if (cfg.mqtt.enabled) lidar::daemon::MqttBridge::check_files(cfg.mqtt);
        } catch (const std::exception& e) {
            std::fprintf(stderr, "lidar-focusd: %s: %s\n", opt.check->c_str(), e.what());
            return 2;
        }
    } catch (const lidar::config::ConfigError& e) {
        std::fprintf(stderr, "lidar-focusd: %s\n", e.what());
        return 2;
    }
    std::printf("%s: valid\n", opt.check->c_str());
    return 0;
}

// The heartbeat of the event loop (every 50 ms) and the thread that watches it: a loop
// stalled for over a second stops the laser and the stage from the watchdog's thread.
// systemd's watchdog is fed from the same timer, so a stalled loop also stops feeding it.
class LoopWatch {
  public:
    LoopWatch(asio::io_context& io, lidar::daemon::Instrument& instrument,
              const lidar::daemon::ApiServer& api)
        : tick_(io), instrument_(instrument), api_(api) {
        std::uint64_t usec = 0;
        systemd_ = sd_watchdog_enabled(0, &usec) > 0;
        sd_period_ = std::chrono::microseconds(usec / 2);
    }
    ~LoopWatch() { stop(); }
    LoopWatch(const LoopWatch&) = delete;
    LoopWatch& operator=(const LoopWatch&) = delete;

    void start() {
        arm();
        thread_ = std::thread([this] { watch(); });
    }
    void cancel_tick() { tick_.cancel(); }
    void stop() {
        watching_ = false;
        if (thread_.joinable()) thread_.join();
    }

  private:
    void arm() {
        tick_.expires_after(50ms);
        tick_.async_wait([this](boost::system::error_code ec) {
            if (ec) return;
            const auto now = std::chrono::steady_clock::now();
            beat_ = now.time_since_epoch().count();
            instrument_.heartbeat();
            if (systemd_ && now - last_sd_ping_ >= sd_period_) {
                notify("WATCHDOG=1");
                last_sd_ping_ = now;
            }
            const std::string status = "STATUS=" + std::string(to_string(instrument_.state())) +
                                       ", " + std::to_string(api_.sessions()) + " client(s)";
            if (status != last_status_) {
                notify(status);
                last_status_ = status;
            }
            arm();
        });
    }
    void watch() {
        bool tripped = false;
        while (watching_) {
            std::this_thread::sleep_for(100ms);
            const auto last = std::chrono::steady_clock::time_point(
                std::chrono::steady_clock::duration(beat_.load()));
            const auto stalled = std::chrono::duration_cast<std::chrono::milliseconds>(
                std::chrono::steady_clock::now() - last);
            if (stalled > 1000ms && !tripped) {
                instrument_.emergency_stop_from_watchdog(stalled);
                tripped = true;
            } else if (stalled < 500ms) {
                tripped = false;
            }
        }
    }

    asio::steady_timer tick_;
    lidar::daemon::Instrument& instrument_;
    const lidar::daemon::ApiServer& api_;
    std::atomic<std::int64_t> beat_{std::chrono::steady_clock::now().time_since_epoch().count()};
    bool systemd_ = false;
    std::chrono::microseconds sd_period_{0};
    std::chrono::steady_clock::time_point last_sd_ping_ = std::chrono::steady_clock::now();
    std::string last_status_;
    std::atomic<bool> watching_{true};
    std::thread thread_;
};

}  // namespace

int main(int argc, char** argv) {
    const Options opt = parse(argc, argv);
    lidar::config::Config cfg;
    if (opt.check) return check_config(opt);
    try {
        cfg = opt.simulate ? lidar::config::default_config(opt.overrides)
                           : lidar::config::load(*opt.config, opt.overrides);
    } catch (const lidar::config::ConfigError& e) {
        std::fprintf(stderr, "lidar-focusd: %s\n", e.what());
        return 2;
    }
    if (opt.socket) cfg.api.unix_socket = *opt.socket;
    if (opt.state_dir) cfg.state_dir = *opt.state_dir;
    setup_logging(cfg.logging);
    spdlog::info("{} starting with {}", lidar::version_line("lidar-focusd"), cfg.source);

    asio::io_context io;
    std::optional<lidar::daemon::StateStore> store;
    std::optional<lidar::daemon::StateDirLock> lock;
    lidar::daemon::StateStore::Loaded loaded;
    try {
        // Another instance is found before any device is touched: by its lock on the
        // state directory, or by its answer on the API socket.
        store.emplace(cfg.state_dir);
        lock.emplace(cfg.state_dir);
        lidar::daemon::ApiServer::check_socket_free(cfg.api.unix_socket);
        loaded = store->load();
    } catch (const std::exception& e) {
        // A state file that is a directory, a FIFO, a device or too large: one line, no core.
        spdlog::critical("state: {}", e.what());
        return 1;
    }
    // The methods the server answers: bound below, once the instrument exists.
    lidar::proto::MethodRegistry methods;
    lidar::daemon::ApiServer api(io, cfg, methods);
    lidar::daemon::WebServer web(io, cfg, api);
    std::unique_ptr<lidar::daemon::Instrument> instrument;
    std::unique_ptr<lidar::daemon::MqttBridge> mqtt;  // [mqtt] enabled: fleet telemetry
    try {
        instrument = std::make_unique<lidar::daemon::Instrument>(
            cfg, io,
            [&api, &mqtt](std::string_view method, boost::json::object params,
                          lidar::daemon::SessionId origin) {
                api.broadcast(method, params, origin);
                if (mqtt) mqtt->notify(method, params);
            },
            *store);
    } catch (const std::exception& e) {
        spdlog::critical("devices: {}", e.what());
        return 1;
    }
    lidar::daemon::register_methods(methods, api, *instrument, cfg);
    if (cfg.mqtt.enabled) mqtt = std::make_unique<lidar::daemon::MqttBridge>(io, cfg, *instrument, api);

    LoopWatch watch(io, *instrument, api);

    asio::signal_set signals(io, SIGTERM, SIGINT);
    signals.async_wait([&](boost::system::error_code ec, int sig) {
        if (ec) return;
        spdlog::info("signal {}: stopping", sig);
        notify("STOPPING=1");
        if (mqtt) mqtt->stop();  // $state "disconnected", before the devices stop
        web.stop();
        api.stop();
        instrument->shutdown();
        watch.cancel_tick();
        io.stop();
    });

    int status = 0;
    // The heartbeat runs from the start, so that slow device opens are not taken for a
    // stalled loop by the watchdog.
    watch.start();
    instrument->start(std::move(loaded), [&] {
        try {
            api.start();
            if (cfg.web.enabled) web.start();
            if (mqtt) mqtt->start();
        } catch (const std::exception& e) {
            spdlog::critical("{}", e.what());
            status = 1;
            instrument->shutdown();
            io.stop();
            return;
        }
        notify("READY=1\nSTATUS=" + std::string(to_string(instrument->state())));
        spdlog::info("ready: {} ({})", cfg.api.unix_socket,
                     instrument->simulated() ? "simulated hardware" : "hardware");
    });
    io.run();
    watch.stop();
    mqtt.reset();
    instrument.reset();  // joins the drivers' threads: stage halted, trigger released
    spdlog::info("stopped");
    return status;
}
