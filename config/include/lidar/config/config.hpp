#pragma once
// The service's configuration: one TOML file (toml++), typed and validated before anything
// starts. Unknown keys, wrong types and values out of range are ConfigErrors that name the
// file, line, column, key and the allowed range. An embedded default (all simulated
// drivers, the paper's Fig. 6 receiver, the reference signal scene) serves --simulate.
//
// Overrides ("section.key=value", as given to --set) are applied to the parsed document
// before it is typed, so they are checked exactly like keys in the file; their errors name
// "--set" as the file, line 1, and the override's position (1 for the first --set) as the
// column. The value is read as a TOML value (number, boolean, "string", [array]); anything
// that is not one is taken as an unquoted string. Tables of an array of tables are named by
// their index: "stage.axis.0.backlash_um=20"; the index one past the last appends a table.
//
// Keys in error messages are dotted paths from the top of the document, with tables of an
// array of tables by index ("stage.axis.1.modbus.baud") and elements of a value array in
// brackets ("calibration.positions_um[2]"). The schema: config/README.md and the comment at
// the top of config/default.toml.
//
// Threading: pure functions, any thread. Everything here throws ConfigError (and only
// that) on bad input.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <lidar/config/error.hpp>
#include <lidar/drivers/registry.hpp>
#include <lidar/drivers/stage.hpp>
#include <lidar/model/monitor.hpp>
#include <lidar/model/plan.hpp>
#include <lidar/model/signal.hpp>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace lidar::config {

// A device's driver as the configuration chose it: its registry name and its settings,
// read and checked by the driver's own entry (lidar/drivers/registry.hpp), which builds the
// device from them.
template <class Configured>
struct DriverChoice {
    std::string name;                            // "modbus", "tic-usb", ...
    std::string backend;                         // the back-end it belongs to, or empty
    std::shared_ptr<const Configured> settings;  // never null after parse()
};

// [[stage.axis]]: one per axis (z required; x, y optional).
struct AxisConfig {
    drivers::AxisMotionSettings motion;  // axis, soft limits, backlash, approach, ...
    DriverChoice<drivers::AxisDriverConfig> driver;  // driver = "..." and its table
};

struct StageConfig {
    std::vector<AxisConfig> axes;  // z first
};

// [trigger]
struct TriggerConfig {
    DriverChoice<drivers::TriggerDriverConfig> driver;
};

// [digitizer]
struct DigitizerConfig {
    DriverChoice<drivers::DigitizerDriverConfig> driver;
};

// A back-end's top-level section (registry.hpp), read whether or not a driver uses it.
struct BackendChoice {
    std::string name;
    std::shared_ptr<const drivers::BackendConfig> settings;
};

// [acquisition]
struct AcquisitionConfig {
    std::uint32_t shots = 40000;  // per profile, 1..10^7
    double rate_hz = 4000.0;      // laser repetition rate, (0, max_rate of the trigger]
    double timeout_margin = 2.0;  // acquisition timeout = margin * shots / rate + 5 s
    bool record = true;           // write every profile as a Licel raw data file
};

// [site]: where the instrument stands and points, for the header of every recorded file
// (formats/licel_file.hpp) and the SCC export.
struct SiteConfig {
    std::string name = "lidar";  // 1..8 printable ASCII characters, no space, '/' or '"'
    double altitude_m = 0.0;     // above sea level
    double latitude_deg = 0.0;   // north positive
    double longitude_deg = 0.0;  // east positive
    double zenith_deg = 0.0;     // pointing: 0 vertical
    double azimuth_deg = 0.0;    // [0, 360), from north through east
};

// [calibration]
struct CalibrationConfig {
    // The digitizer channel the calibration, the monitor and the alignment fit (a name of
    // [[digitizer.licel.channel]], or "photon-counting" / "analog" for the simulated
    // digitizer's channels). Empty: the first photon-counting channel, else the first one.
    std::string channel;
    std::vector<double> positions_um;          // empty: planned from budget_shots
    std::uint32_t shots_per_position = 40000;  // with explicit positions
    model::PlanOptions plan;                   // budget_shots, s0_guess_um, sign, q range, ...
    model::TargetMode target =
        model::TargetMode::max_capture;  // "infinity", "max-capture", "dynamic-range", "given-q"
    double target_q_um = 0.0;            // for given-q
    double settle_s = 0.2;               // wait after each move before acquiring
    // For dynamic-range (model::TargetRequest): the altitude window and the largest
    // max S / min S allowed over it.
    double window_min_m = 100.0;
    double window_max_m = 5000.0;
    double max_dynamic_range = 1e3;
};

// [alignment]: focus.align (docs/CALIBRATION.md, "Lateral alignment").
struct AlignmentConfig {
    // Aligned when the lateral offset (decentre-equivalent) is at most max(limit_um, 2 sigma).
    double limit_um = 20.0;
    std::uint32_t max_rounds = 3;          // lateral scans (each but the last may move)
    std::uint64_t budget_shots = 200'000;  // per lateral scan (five positions)
    std::uint64_t min_shots = 100;         // per position
    double max_offset_um = 1500.0;         // search radius of the lateral fit
    // Candidates of the scan's cross (decentre-equivalent um) and of its fiber offset q (um).
    std::vector<double> steps_um{100.0, 200.0, 300.0, 450.0};
    std::vector<double> q_um{0.0, 1000.0, 2000.0};
};

// [monitor]
struct MonitorConfig {
    bool enabled = true;
    // A lateral alarm starts focus.align by itself (never while an operation runs, a fault
    // is latched or the laser is inhibited or disarmed).
    bool realign = false;
    model::MonitorOptions options;  // drift threshold, typical sigma, cycle, false alarms
    double dither_um = 250.0;       // dither cycle: profiles at s_op - d, s_op, s_op + d
    std::uint32_t shots_per_position = 40000;  // per dither profile
};

// [api]
struct ApiConfig {
    std::string unix_socket = "/run/lidar-focusd/api.sock";
    unsigned socket_mode = 0660;  // octal in the file: "0660"
    std::string socket_group;     // empty: the service's primary group
    bool tcp_enabled = false;
    std::string tcp_address = "127.0.0.1";
    int tcp_port = 7373;
    std::string operator_token_file;  // TCP clients presenting this token may control
    std::size_t max_message_bytes = 65536;
    // Sessions per listener: the Unix socket (the local operator) and TCP count apart, so
    // that TCP clients, however many, never take the operator's place.
    std::size_t max_clients = 64;               // Unix-socket sessions
    std::size_t max_tcp_clients = 16;           // TCP sessions
    std::size_t max_tcp_clients_per_address = 4;
    std::size_t max_queued_messages = 1024;     // per client; a slower subscriber is dropped
    std::size_t max_queued_bytes = 8U << 20U;   // per client, likewise
    // A line begun must end within this time (a client sending 1 byte/s is closed).
    double line_timeout_s = 10.0;
    // A TCP session that has not authenticated, has not subscribed and sent no request for
    // this long is closed.
    double tcp_idle_timeout_s = 300.0;
};

// [web]: the operator's web page and the API over WebSocket (docs/WEB.md). Off by default;
// loopback unless configured. The operator token is api.operator_token_file's; a WebSocket
// message is bounded by api.max_message_bytes and a session's queue as a TCP session's.
struct WebConfig {
    bool enabled = false;
    std::string address = "127.0.0.1";
    int port = 8080;
    // Origins (scheme://host[:port]) a browser may open the WebSocket from, besides the
    // page's own (the request's Host); a browser's request from any other is refused (403).
    // Their hosts are also the names, besides addresses and localhost, that requests may
    // give as Host (DNS rebinding).
    std::vector<std::string> allowed_origins;
    std::size_t max_connections = 64;              // HTTP and WebSocket together
    std::size_t max_connections_per_address = 32;
    std::size_t max_header_bytes = 8192;           // request line and headers
    double request_timeout_s = 10.0;               // a request begun must be complete by then
};

// [mqtt]: fleet telemetry to an MQTT broker, as a Homie 4 device (docs/MQTT.md). Off by
// default. The publisher never blocks the instrument: while the broker is away or slow, at
// most queue_size events and summaries wait, the oldest dropped first (and counted).
struct MqttConfig {
    bool enabled = false;
    std::string host = "127.0.0.1";
    int port = 1883;
    // The Homie device ID: lowercase letters, digits and hyphens, not starting with a hyphen.
    // Required when enabled; unique in the fleet.
    std::string instrument_id;
    std::string topic_prefix = "homie";  // the Homie base topic
    std::string username;                // empty: no authentication
    std::string password_file;           // its first line; not readable by others
    std::string tls_ca_file;             // set: TLS, the broker verified against this CA
    std::string tls_cert_file;           // with tls_key_file: a client certificate
    std::string tls_key_file;
    int keepalive_s = 30;  // the broker declares the instrument lost within 1.5 x this
    double status_interval_s = 10.0;  // retained state refreshed at least this often
    int qos = 1;
    std::size_t queue_size = 1000;  // events and summaries held while the broker is away
    // The ranges (m) at which each acquisition's summary gives the signal.
    std::vector<double> summary_ranges_m = {500.0, 1000.0, 2000.0, 5000.0};
    bool publish_profiles = false;  // also each acquisition's whole profile (1024 points)
    // Remote commands on <prefix>/<id>/rpc/request/set: off by default. Operator methods need
    // the token of command_token_file in the request; read-only methods do not.
    bool commands = false;
    std::string command_token_file;
};

// [logging]
struct LoggingConfig {
    std::string level = "info";  // trace, debug, info, warn, error
    bool journald = false;       // also log to the systemd journal
};

struct Config {
    std::string source;  // file path, or "<embedded default>"
    // [receiver], [fiber], [beam], [laser], [sampling], [detector], [sky], [atmosphere]:
    // the model's signal scene for the configured instrument (alignment at q = 0).
    model::SignalScene scene = model::SignalScene::reference();
    StageConfig stage;
    TriggerConfig trigger;
    DigitizerConfig digitizer;
    AcquisitionConfig acquisition;
    SiteConfig site;
    CalibrationConfig calibration;
    MonitorConfig monitor;
    AlignmentConfig alignment;
    ApiConfig api;
    WebConfig web;
    MqttConfig mqtt;
    std::filesystem::path state_dir = "/var/lib/lidar-focusd";  // [service] state_dir
    LoggingConfig logging;
    // The back-ends' own top-level sections, in registry order.
    std::vector<BackendChoice> backends;
    // The effective configuration as TOML (defaults filled in), for config.get.
    std::string effective_toml;
};

// Parses TOML text. `source` names it in errors. Throws ConfigError.
Config parse(std::string_view toml_text, const std::string& source,
             const std::vector<std::string>& overrides = {});
// The largest configuration file load() reads (a commented one is a few kB).
inline constexpr std::size_t max_config_bytes = 1U << 20U;
// Reads and parses a file. Throws ConfigError (also for a missing or unreadable file, one
// that is not a regular file, e.g. a FIFO or /dev/zero, or one over max_config_bytes).
Config load(const std::filesystem::path& file, const std::vector<std::string>& overrides = {});
// The embedded default configuration's text (commented TOML).
std::string_view default_config_text() noexcept;
// parse(default_config_text(), "<embedded default>", overrides).
Config default_config(const std::vector<std::string>& overrides = {});

}  // namespace lidar::config
