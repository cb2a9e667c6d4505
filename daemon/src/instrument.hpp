#pragma once
// Instrument: the devices of one lidar receiver (focus stage, laser trigger, digitizer)
// built from the configuration, the instrument state machine, and the long operations
// (moves, homing, acquisitions, focus calibration). Everything here runs on the daemon's
// event loop (one io_context thread): drivers complete through Post onto that loop, model
// fits and scan plans run on a small worker pool and post their results back, and files
// (state, recorded profiles) are written in order on a thread of their own, so that a slow
// disk (an SD card's fsync can take seconds) neither stalls the API nor trips the watchdog.
//
// State: idle -> armed -> firing; acquiring and calibrating while those operations run;
// fault latches (trigger disarmed, stage halted, operation ended) until fault.clear.
// Every transition is logged and emitted as a state.changed event.
//
// Errors: methods return proto-level results (a value or the JSON-RPC error to reply),
// never throw on the event loop. The constructor throws std::invalid_argument for a
// configuration the drivers refuse.
#include <atomic>
#include <boost/asio/io_context.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/thread_pool.hpp>
#include <boost/json/object.hpp>
#include <chrono>
#include <cstdint>
#include <deque>
#include <functional>
#include <lidar/config/config.hpp>
#include <lidar/drivers/digitizer.hpp>
#include <lidar/drivers/stage.hpp>
#include <lidar/drivers/trigger.hpp>
#include <lidar/model/focus.hpp>
#include <lidar/model/lateral.hpp>
#include <lidar/model/monitor.hpp>
#include <lidar/proto/message.hpp>
#include <lidar/proto/registry.hpp>
#include <lidar/proto/result.hpp>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "devices.hpp"
#include "disk_writer.hpp"
#include "persistence.hpp"

namespace lidar::daemon {

enum class InstrumentState : std::uint8_t { idle, armed, firing, acquiring, calibrating, fault };
std::string_view to_string(InstrumentState s) noexcept;

// The long operations. Each has an id, progress, a cancel and exactly one completion
// (operation.done; moves and homing: stage.move_done), and shows in status.operation.
enum class OperationKind : std::uint8_t {
    move,
    home,
    acquire,
    calibrate,
    monitor,
    set_target,
    align
};
// "move", "home", "acquire", "calibrate", "monitor", "set_target", "align" (the API's "kind").
std::string_view to_string(OperationKind k) noexcept;

// The API's calibration result object (API.md, focus.calibrate).
boost::json::object to_json(const CalibrationRecord& record, boost::json::storage_ptr sp = {});

// Who started an operation: its events go to that session whether or not it subscribed.
using SessionId = std::uint64_t;
inline constexpr SessionId kNoSession = 0;

class Instrument {
  public:
    // Sends a notification: to `origin` (if not kNoSession) and to the sessions that
    // subscribed to `method`.
    using Emit =
        std::function<void(std::string_view method, boost::json::object params, SessionId origin)>;

    Instrument(const config::Config& config, boost::asio::io_context& io, Emit emit,
               StateStore& store);
    ~Instrument();
    Instrument(const Instrument&) = delete;
    Instrument& operator=(const Instrument&) = delete;

    // Takes the state loaded from the store (main loads it, so that a state file that
    // cannot be read stops the start with one line) and opens every device; done() once
    // all answered (errors are latched as a fault, the daemon still serves its API).
    void start(StateStore::Loaded loaded, std::function<void()> done);
    // Trigger off, stage halted, state saved. Safe to call twice.
    void shutdown() noexcept;
    // Called by the loop-stall watchdog from its own thread: stops the train and the stage
    // at once (both thread-safe), and marks a fault to latch when the loop runs again.
    void emergency_stop_from_watchdog(std::chrono::milliseconds stalled) noexcept;
    // Event-loop heartbeat for the watchdog; also latches a pending watchdog fault.
    void heartbeat();

    [[nodiscard]] InstrumentState state() const noexcept { return state_; }
    // The status.get result, allocated from `sp` (the API server passes a scratch arena
    // that is reset after each reply).
    [[nodiscard]] boost::json::object status(boost::json::storage_ptr sp = {}) const;
    [[nodiscard]] bool simulated() const noexcept { return dev_->simulated(); }

    // API methods (event loop). Long operations return {"operation": id}.
    proto::Result<boost::json::object> stage_move(const std::string& axis, double value_um,
                                                  bool relative, SessionId origin);
    proto::Result<boost::json::object> stage_home(const std::string& axis, SessionId origin);
    proto::Result<boost::json::object> stage_halt(const std::optional<std::string>& axis);
    void stage_sync(const std::string& axis, std::optional<double> position_um,
                    std::function<void(proto::Result<boost::json::object>)> reply);
    proto::Result<boost::json::object> laser_arm();
    proto::Result<boost::json::object> laser_disarm();
    proto::Result<boost::json::object> laser_start(std::optional<double> rate_hz);
    proto::Result<boost::json::object> laser_stop();
    // dark: a dark measurement, no pulse fired (refused while the pulse train runs).
    proto::Result<boost::json::object> acquire(std::optional<std::uint32_t> shots,
                                               std::optional<bool> record, bool dark,
                                               SessionId origin);
    struct CalibrateRequest {
        std::optional<std::vector<double>> positions_um;
        std::optional<std::uint32_t> shots_per_position;
        std::optional<model::TargetMode> target;
        std::optional<double> target_q_um;
    };
    proto::Result<boost::json::object> calibrate(const CalibrateRequest& request, SessionId origin);
    struct AlignRequest {
        std::optional<std::uint32_t> max_rounds;
        std::optional<double> limit_um;
    };
    proto::Result<boost::json::object> align(const AlignRequest& request, SessionId origin);
    proto::Result<boost::json::object> cancel(std::optional<std::int64_t> operation);
    proto::Result<boost::json::object> set_target(model::TargetMode mode,
                                                  std::optional<double> q_um, SessionId origin);
    [[nodiscard]] boost::json::object history(std::size_t limit) const;
    [[nodiscard]] boost::json::object monitor() const;
    // What the web page plots (instrument_view.cpp). profile.latest: the last profile
    // acquired by any operation, every channel, averaged in groups of bins to at most
    // max_points points; {"available": false} before the first.
    [[nodiscard]] boost::json::object latest_profile(std::size_t max_points) const;
    // The latest profile in a few numbers, for fleet telemetry (docs/MQTT.md): its time,
    // shots, position, and per channel the background (as profile.latest's) and the mean
    // signal of the 5 bins around each of `ranges_m` (null beyond the record).
    [[nodiscard]] boost::json::object profile_summary(const std::vector<double>& ranges_m) const;
    // focus.last_scan: the profiles of the last focus fit of a calibration (or of
    // focus.align's), each beside the fitted model over the fit window.
    [[nodiscard]] boost::json::object last_scan(std::size_t max_points) const;
    // Most points profile.latest and focus.last_scan return (a digitizer record's length).
    static constexpr std::size_t max_view_points = 16384;
    // model.efficiency: eta at each altitude, computed on the worker pool; `reply` runs on
    // the loop. At most max_efficiency_altitudes altitudes (-32602 beyond).
    static constexpr std::size_t max_efficiency_altitudes = 16384;
    void efficiency(std::vector<double> z_m, std::optional<double> q_um,
                    std::function<void(proto::Result<boost::json::object>)> reply) const;
    // Recovers the devices in error; the fault is cleared, and {"state"} replied, once all
    // have. -32000 naming the device when one has not (the fault stays latched), -32001
    // while another fault.clear runs. `reply` runs on the loop, at once or later.
    void clear_fault(std::function<void(proto::Result<boost::json::object>)> reply);
    // Adds the methods of the devices' back-ends (a simulator's fault injection and
    // observation, sim.control), lending them the daemon's own faults (disk, loop).
    void register_backend_methods(proto::MethodRegistry& registry);

  private:
    struct Operation;
    void set_state_from_conditions(const std::string& reason);
    [[nodiscard]] std::optional<proto::RpcError> refuse_new_operation() const;
    // -32602 naming `parameter` unless target_um is finite and inside the axis's soft limits.
    [[nodiscard]] std::optional<proto::RpcError> check_target(drivers::Axis axis,
                                                              std::string_view parameter,
                                                              double target_um) const;
    // check_target for every scan position of a calibration, backlash approach included.
    [[nodiscard]] std::optional<proto::RpcError> check_scan(
        const std::vector<double>& positions_um) const;
    void latch_fault(const drivers::Error& error, const std::string& where);
    // Moves and homing: operations of one axis each, ended by their stage.move_done.
    struct Motion {
        std::uint64_t id = 0;
        OperationKind kind = OperationKind::move;
        drivers::Axis axis = drivers::Axis::z;
        double target_um = 0.0;
        SessionId origin = kNoSession;
    };
    std::uint64_t begin_motion(drivers::Axis axis, OperationKind kind, double target_um,
                               SessionId origin);
    void finish_motion(std::uint64_t id, const drivers::MoveDone& d);
    void emit(std::string_view method, boost::json::object params, SessionId origin = kNoSession);
    std::uint64_t begin_operation(OperationKind kind, SessionId origin);
    void progress(double fraction, std::string step, double remaining_s);
    void finish_operation(proto::Result<boost::json::object> result);
    [[nodiscard]] std::optional<proto::RpcError> start_focus_scan(
        const std::optional<std::vector<double>>& positions, std::uint32_t shots_per_position,
        std::optional<double> s0_guess_um = std::nullopt);
    void calibration_step();
    void calibration_fit();
    // A focus fit and, unless it saw saturated data, the z scan's estimate of the lateral
    // offset's size.
    struct FocusOutcome {
        std::optional<model::FocusFit> fit;
        std::optional<model::LateralMagnitude> lateral;
        std::string error;  // why the fit refused the data, when fit is empty
    };
    void fit_on_worker(const model::FocusOptions& options, std::function<void(FocusOutcome)> done);
    // Misalignment monitoring: every monitor.cycle_s a dither cycle (profiles at the
    // operating point and +- dither_um) is fitted and fed to the CUSUM detectors.
    void schedule_monitor_cycle();
    void start_monitor_cycle();
    void monitor_fit();
    void calibration_target(double s0_um, double sigma_um, const boost::json::object& fit);
    // focus.align: after each focus calibration (saved), the next lateral scan or the end.
    void align_next();
    void align_scan_step();
    void align_fit();
    void align_move(const model::LateralFit& fit);
    void align_finish(std::string verdict, std::string reason);
    bool align_move_failed(const drivers::MoveDone& d, drivers::Axis axis);
    // The nearest target inside the axis's plannable window (AxisMotionSettings).
    [[nodiscard]] double clip_to_targets(drivers::Axis axis, double target_um) const;
    struct MoveChain {
        std::uint64_t id;  // the operation the moves belong to
        std::vector<std::pair<drivers::Axis, double>> moves;
        std::size_t next;
        std::function<void()> then;
        const char* what;  // names the targets in an error
    };
    void align_moves(std::vector<std::pair<drivers::Axis, double>> moves, const char* what,
                     std::function<void()> then);
    void align_move_step(std::shared_ptr<MoveChain> chain);
    void run_acquisition(std::uint32_t shots, bool record,
                         std::function<void(drivers::Result<drivers::AcquiredProfile>)> done);
    void move_target_for(double s0_um, model::TargetMode mode, std::optional<double> q_um,
                         std::function<void(proto::Result<boost::json::object>)> done);
    // Queues a write on the disk writer (disk_writer.hpp): in order, retried until it lands;
    // `then` runs on the loop with its first outcome.
    void write_on_disk(std::string what, std::string key, std::size_t bytes,
                       std::function<void()> write,
                       std::function<void(DiskWriter::Outcome)> then = {});
    // Ends the running operation with `result` once `rec` is on disk (or its write failed:
    // "persisted": false, retried).
    void save_calibration_then_finish(const CalibrationRecord& rec, boost::json::object result);
    // -32000 while the writes waiting for the disk hold too much memory for another
    // recorded profile.
    [[nodiscard]] std::optional<proto::RpcError> refuse_recording() const;

    const config::Config& cfg_;
    boost::asio::io_context& io_;
    Emit emit_;
    StateStore& store_;
    mutable boost::asio::thread_pool workers_{1};  // model fits, plans, efficiency
    // The only user of store_ after start() (and before shutdown() joins it).
    DiskWriter disk_;
    std::unique_ptr<Devices> dev_;
    InstrumentState state_ = InstrumentState::idle;
    std::optional<drivers::Error> fault_;
    std::unique_ptr<Operation> op_;  // the running acquisition, calibration, ...
    std::vector<Motion> motions_;    // the running moves and homings
    std::uint64_t next_operation_ = 1;
    std::vector<CalibrationRecord> history_;
    model::MisalignmentMonitor monitor_;
    std::vector<boost::json::object> monitor_events_;
    std::chrono::steady_clock::time_point started_ = std::chrono::steady_clock::now();
    std::atomic<std::int64_t> watchdog_stall_ms_{0};
    std::string last_profile_file_;   // of the last recorded acquisition
    std::string last_profile_error_;  // why it is not on disk (yet), if it is not
    std::optional<model::FocusFit> last_fit_;
    // For the web page (instrument_view.cpp): the last profile acquired, the last
    // calibration's scan with its fit, and the recent monitor cycles.
    struct LastProfile {
        std::shared_ptr<const drivers::AcquiredProfile> profile;
        std::optional<double> position_um;
        bool dark = false;
        OperationKind kind = OperationKind::acquire;
    };
    std::optional<LastProfile> last_profile_;
    struct LastScan {
        std::vector<model::Profile> profiles;
        model::FocusFit fit;
        std::string time;
        std::string operation;  // "calibrate" or "align"
        std::string channel;
    };
    std::optional<LastScan> last_scan_;
    // model.efficiency's last answer (the loop's only).
    struct EfficiencyMemo {
        std::vector<double> z_m;
        double q_um = 0.0;
        boost::json::object result;
    };
    mutable std::optional<EfficiencyMemo> efficiency_memo_;
    // The computation under way and who else waits for its answer (the same question).
    struct EfficiencyPending {
        std::vector<double> z_m;
        double q_um = 0.0;
        std::vector<std::function<void(proto::Result<boost::json::object>)>> replies;
    };
    mutable std::optional<EfficiencyPending> efficiency_pending_;
    static constexpr std::size_t monitor_history_length = 500;
    std::deque<boost::json::object> monitor_history_;  // oldest first
    // The notifications sent by name only to the sessions that ask for them (the web pages),
    // at most once a second each, with what is newest when they go: profile.data (the last
    // profile's data, latest_profile) and status.data (status()).
    struct Throttle {
        std::unique_ptr<boost::asio::steady_timer> timer;
        std::chrono::steady_clock::time_point sent{};
        bool waiting = false;
    };
    static constexpr std::size_t profile_data_points = 1024;
    Throttle profile_data_;
    Throttle status_data_;
    // Sends at once if the last one went a second ago or more, else once that second is over.
    void throttled(Throttle& t, void (Instrument::*send)());
    void send_profile_data();
    void send_status_data();
    // Something status.get shows changed: status.data follows (and every second after it
    // while an operation runs or an axis moves).
    void status_changed() { throttled(status_data_, &Instrument::send_status_data); }
    // Keeps the last profile and announces it (profile.acquired, then profile.data).
    void remember_profile(const drivers::AcquiredProfile& p);
    // Keeps the scan of the running operation's focus fit.
    void remember_scan(const model::FocusFit& fit);
    // One monitor cycle into the history, announced as monitor.cycle.
    void remember_monitor_cycle(const model::FocusFit& fit, double drift_um);
    bool shut_down_ = false;
    bool clearing_fault_ = false;  // a fault.clear waits for device recoveries
    std::unique_ptr<boost::asio::steady_timer> monitor_timer_;
    std::uint64_t monitor_cycles_ = 0;
    std::string monitor_last_;  // what the last cycle did, for monitor.get
};

}  // namespace lidar::daemon
