// The instrument: devices, state machine and long operations (see instrument.hpp).
#include "instrument.hpp"

#include <spdlog/spdlog.h>

#include <boost/asio/post.hpp>
#include <boost/json.hpp>
#include <cmath>
#include <filesystem>
#include <lidar/drivers/gpio/trigger.hpp>
#include <lidar/drivers/licel/digitizer.hpp>
#include <lidar/drivers/modbus/stage.hpp>
#include <lidar/drivers/sim/digitizer.hpp>
#include <lidar/drivers/sim/stage.hpp>
#include <lidar/drivers/sim/trigger.hpp>
#include <lidar/drivers/usb/tic.hpp>
#include <lidar/model/efficiency.hpp>
#include <lidar/model/focus.hpp>
#include <lidar/model/plan.hpp>
#include <lidar/proto/error_codes.hpp>
#include <limits>
#include <numeric>
#include <thread>

#include "licel_file.hpp"
#include "time_text.hpp"

namespace lidar::daemon {

namespace asio = boost::asio;
namespace json = boost::json;
using drivers::Axis;
using drivers::Status;
using proto::RpcError;

std::string_view to_string(InstrumentState s) noexcept {
    switch (s) {
        case InstrumentState::idle:
            return "idle";
        case InstrumentState::armed:
            return "armed";
        case InstrumentState::firing:
            return "firing";
        case InstrumentState::acquiring:
            return "acquiring";
        case InstrumentState::calibrating:
            return "calibrating";
        case InstrumentState::fault:
            return "fault";
    }
    return "unknown";
}

namespace {

RpcError rpc(int code, std::string message) {
    return RpcError{code, std::move(message), {}};
}

RpcError device_rpc(const drivers::Error& e) {
    return proto::device_error(e.code, e.describe());
}

std::optional<Axis> parse_axis(const std::string& name) {
    if (name == "z") return Axis::z;
    if (name == "x") return Axis::x;
    if (name == "y") return Axis::y;
    return std::nullopt;
}

json::value optional_number(const std::optional<double>& v) {
    return v ? json::value(*v) : json::value(nullptr);
}

json::object error_json(const drivers::Error& e) {
    return proto::error_object(e.code, e.describe());
}

// Memory a recorded profile holds while its file waits for the disk.
std::size_t profile_bytes(const drivers::AcquiredProfile& p) {
    return sizeof p + (p.photon_counts.size() + p.analog_mv.size()) * sizeof(double) +
           p.source.size();
}

// Operations whose data mean nothing without a trusted stage position.
bool operation_needs_position(std::string_view kind) {
    return kind == "calibrate" || kind == "monitor" || kind == "set_target";
}

}  // namespace

const CalibrationRecord* last_good(const std::vector<CalibrationRecord>& history) {
    for (auto it = history.rbegin(); it != history.rend(); ++it)
        if (it->ok) return &*it;
    return nullptr;
}

json::object to_json(const CalibrationRecord& r, json::storage_ptr sp) {
    json::object o(std::move(sp));
    o["time"] = r.time_iso;
    o["s0_um"] = r.s0_um;
    o["sigma_um"] = r.sigma_um;
    o["verdict"] = r.verdict;
    o["ok"] = r.ok;
    o["chi2_per_dof"] = r.chi2_per_dof;
    o["target"] = r.target;
    o["target_q_um"] = r.target_q_um;
    o["target_position_um"] = r.target_position_um;
    o["positions_um"] = json::value_from(r.positions_um, o.storage());
    o["shots_per_position"] = r.shots_per_position;
    o["duration_s"] = r.duration_s;
    o["stage_position_um"] = r.stage_position_um;
    return o;
}

namespace {

std::string_view target_name(model::TargetMode m) {
    switch (m) {
        case model::TargetMode::infinity:
            return "infinity";
        case model::TargetMode::max_capture:
            return "max-capture";
        case model::TargetMode::dynamic_range:
            return "dynamic-range";
        case model::TargetMode::given_q:
            return "given-q";
    }
    return "infinity";
}

}  // namespace

// --- devices ----------------------------------------------------------------------------

// The explicit driver registry: each configured driver name maps to one constructor here;
// simulated drivers are drivers like the others, chosen by configuration.
struct Instrument::Devices {
    std::unique_ptr<drivers::FocusStage> stage;
    std::unique_ptr<drivers::LaserTrigger> trigger;
    std::unique_ptr<drivers::Digitizer> digitizer;
    // Simulated hardware, when configured (observation and fault injection).
    std::vector<std::pair<Axis, std::shared_ptr<drivers::sim::SimStageMechanism>>> mechanisms;
    drivers::sim::SimTrigger* sim_trigger = nullptr;
    drivers::sim::SimDigitizer* sim_digitizer = nullptr;
};

struct Instrument::Operation {
    std::uint64_t id = 0;
    std::string kind;  // "move", "home", "acquire", "calibrate", "set_target"
    SessionId origin = kNoSession;
    double fraction = 0.0;
    std::string step;
    double remaining_s = 0.0;
    bool cancelled = false;
    std::chrono::steady_clock::time_point started = std::chrono::steady_clock::now();
    // Calibration.
    std::vector<double> positions_um;
    std::vector<std::uint64_t> shots;
    std::size_t index = 0;
    std::vector<model::Profile> profiles;
    model::TargetMode target = model::TargetMode::infinity;
    std::optional<double> target_q_um;
    bool started_train = false;
    // Its measurements are complete and its record is being written: what would end it
    // now (an inhibit, a disarm, a cancel, a fault) has nothing left to stop, and ending it
    // would report as failed a record that is on disk. It ends when the write does.
    bool saving = false;
};

Instrument::Instrument(const config::Config& config, asio::io_context& io, Emit emit,
                       StateStore& store)
    : cfg_(config),
      io_(io),
      emit_(std::move(emit)),
      store_(store),
      disk_(io),
      dev_(std::make_unique<Devices>()),
      monitor_(config.monitor.options) {
    const drivers::Post post = [&io](drivers::Handler h) { asio::post(io, std::move(h)); };

    // Stage.
    std::vector<drivers::AxisSetup> axes;
    for (const config::AxisConfig& a : cfg_.stage.axes) {
        drivers::AxisSetup setup;
        setup.motion = a.motion;
        switch (a.driver) {
            case config::StageDriver::sim: {
                auto mech = std::make_shared<drivers::sim::SimStageMechanism>(a.sim);
                auto link = a.sim_link;
                link.name = std::string(drivers::to_string(a.motion.axis));
                setup.controller = std::make_unique<drivers::sim::SimAxisController>(mech, link);
                dev_->mechanisms.emplace_back(a.motion.axis, mech);
                simulated_ = true;
                break;
            }
            case config::StageDriver::modbus:
                setup.controller = drivers::modbus::make_axis(a.modbus);
                break;
            case config::StageDriver::tic_usb:
                setup.controller = drivers::make_tic_axis(a.tic);
                break;
        }
        axes.push_back(std::move(setup));
    }
    dev_->stage = std::make_unique<drivers::FocusStage>(std::move(axes), post);

    // Trigger.
    switch (cfg_.trigger.driver) {
        case config::TriggerDriver::sim: {
            auto t = std::make_unique<drivers::sim::SimTrigger>(cfg_.trigger.sim, post);
            dev_->sim_trigger = t.get();
            dev_->trigger = std::move(t);
            simulated_ = true;
            break;
        }
        case config::TriggerDriver::gpiod:
            dev_->trigger = std::make_unique<drivers::GpioTrigger>(cfg_.trigger.gpio, post);
            break;
    }

    // Digitizer.
    switch (cfg_.digitizer.driver) {
        case config::DigitizerDriver::sim: {
            drivers::sim::SimDigitizerSettings s = cfg_.digitizer.sim;
            s.truth = cfg_.truth;
            // The carriage's physical position, as the fiber sees it.
            std::shared_ptr<drivers::sim::SimStageMechanism> z, x, y;
            for (auto& [axis, m] : dev_->mechanisms) {
                if (axis == Axis::z) z = m;
                if (axis == Axis::x) x = m;
                if (axis == Axis::y) y = m;
            }
            if (z) {
                s.position = [z, x, y] {
                    return drivers::sim::FiberPosition{z->physical_position_um(),
                                                       x ? x->physical_position_um() : 0.0,
                                                       y ? y->physical_position_um() : 0.0};
                };
            }
            if (dev_->sim_trigger) s.pulse_counter = dev_->sim_trigger->pulse_counter();
            auto d = std::make_unique<drivers::sim::SimDigitizer>(s, post);
            dev_->sim_digitizer = d.get();
            dev_->digitizer = std::move(d);
            simulated_ = true;
            break;
        }
        case config::DigitizerDriver::licel:
            dev_->digitizer =
                std::make_unique<drivers::licel::LicelDigitizer>(cfg_.digitizer.licel, post);
            break;
    }

    dev_->trigger->set_listener([this](const drivers::TriggerEvent& e) {
        using K = drivers::TriggerEvent::Kind;
        if (e.kind == K::inhibit_asserted || e.kind == K::inhibit_cleared) {
            const bool inhibited = e.kind == K::inhibit_asserted;
            spdlog::warn("laser inhibit {}",
                         inhibited ? "asserted: pulse train stopped" : "cleared");
            json::object p;
            p["inhibited"] = inhibited;
            this->emit("laser.inhibit", std::move(p));
            if (inhibited && op_ && op_->kind != "set_target" && !op_->saving) {
                op_->cancelled = true;
                dev_->digitizer->cancel();
                finish_operation(
                    rpc(proto::kSafetyInterlock, "laser inhibit asserted during the " + op_->kind));
            }
        } else if (e.kind == K::fault && e.error) {
            latch_fault(*e.error, "laser trigger");
        }
        set_state_from_conditions("laser trigger event");
    });
    dev_->stage->set_listener([this](const drivers::AxisSnapshot& s) {
        const std::string where = fmt::format("stage axis {}", drivers::to_string(s.axis));
        if (s.state == drivers::DeviceState::error && s.fault &&
            s.fault->code != drivers::errc::disconnected) {
            latch_fault(*s.fault, where);
        } else if (!s.trusted && op_ && operation_needs_position(op_->kind)) {
            // A power loss or a reset of the controller while a calibration scans: every
            // profile from here on would be at an unknown position. The laser must not go
            // on firing for it.
            latch_fault(drivers::make_error(drivers::errc::position_untrusted,
                                            "position lost during the " + op_->kind + " (" +
                                                s.untrusted_reason + ")"),
                        where);
        }
    });
}

Instrument::~Instrument() {
    shutdown();
    workers_.join();
}

void Instrument::write_on_disk(std::string what, std::string key, std::size_t bytes,
                               std::function<void()> write,
                               std::function<void(DiskWriter::Outcome)> then) {
    DiskWriter::Job job;
    job.what = std::move(what);
    job.key = std::move(key);
    job.bytes = bytes;
    job.write = std::move(write);
    job.then = std::move(then);
    disk_.submit(std::move(job));
}

void Instrument::start(StateStore::Loaded loaded, std::function<void()> done) {
    for (const auto& p : loaded.problems) spdlog::error("state: {}", p);
    if (loaded.stale_temporaries > 0)
        spdlog::info("state: removed {} temporary file(s) of interrupted writes",
                     loaded.stale_temporaries);
    disk_.set_listener([this](DiskWriter::EventKind kind, const std::string& what,
                              const std::string& error) {
        json::object p;
        p["what"] = what;
        if (kind == DiskWriter::EventKind::failed) {
            p["error"] = error;
            p["unsaved_writes"] = disk_.waiting_for_retry();
            emit("storage.error", std::move(p));
        } else {
            emit("storage.written", std::move(p));
        }
    });
    history_ = std::move(loaded.history);
    for (const auto& ref : loaded.stage)
        spdlog::info(
            "stage axis {}: last saved position {:.3f} um ({}) restored as untrusted: home "
            "or sync to use it",
            ref.axis, ref.position_um, ref.homed ? "homed" : "synced");
    if (const auto* good = last_good(history_)) {
        model::MonitorOptions o = cfg_.monitor.options;
        o.calibrated_s0_um = good->s0_um;
        monitor_ = model::MisalignmentMonitor(o);
    }
    if (Status st = dev_->trigger->open(); !st) latch_fault(st.error(), "laser trigger");
    schedule_monitor_cycle();
    auto left = std::make_shared<int>(2);
    auto finish = [this, left, done] {
        if (--*left == 0) {
            set_state_from_conditions("devices opened");
            done();
        }
    };
    dev_->stage->open([this, finish](drivers::Status st) {
        if (!st) spdlog::error("stage: {}", st.error().describe());
        finish();
    });
    dev_->digitizer->open([this, finish](drivers::Status st) {
        if (!st) latch_fault(st.error(), "digitizer");
        finish();
    });
}

void Instrument::shutdown() noexcept {
    if (shut_down_) return;
    shut_down_ = true;
    if (monitor_timer_) monitor_timer_->cancel();
    dev_->trigger->disarm();
    dev_->stage->halt_all();
    // Writes already queued land first (in order), those waiting for a retry get one
    // more try, then the final stage reference.
    for (const auto& lost : disk_.join())
        spdlog::critical("{}: not on disk at exit ({})", lost, disk_.last_error());
    try {
        std::vector<StageReference> refs;
        for (Axis a : dev_->stage->axes()) {
            const auto s = dev_->stage->snapshot(a);
            if (s.position_um && s.trusted)
                refs.push_back(
                    {std::string(drivers::to_string(a)), *s.position_um, true, now_iso()});
        }
        if (!refs.empty()) store_.save_stage(refs);
    } catch (const std::exception& e) {
        spdlog::error("saving the stage reference failed: {}", e.what());
    }
    spdlog::info("instrument stopped: trigger disarmed, stage halted, state saved");
}

void Instrument::emergency_stop_from_watchdog(std::chrono::milliseconds stalled) noexcept {
    // Any thread: both calls are thread-safe and non-blocking. Disarmed, not only stopped, so
    // that nothing queued on the loop can restart the train before the fault latches.
    dev_->trigger->disarm();
    dev_->stage->halt_all();
    watchdog_stall_ms_ = stalled.count();
}

void Instrument::heartbeat() {
    if (const auto ms = watchdog_stall_ms_.exchange(0); ms > 0) {
        latch_fault(drivers::make_error(drivers::errc::faulted,
                                        fmt::format("event loop stalled for {} ms: trigger and "
                                                    "stage stopped by the watchdog",
                                                    ms)),
                    "watchdog");
    }
}

// --- state ------------------------------------------------------------------------------

// Notifications are posted, never sent from inside a request: the reply that gives a client
// its operation id always goes out before that operation's first event. One loop thread
// keeps them in order.
void Instrument::emit(std::string_view method, json::object params, SessionId origin) {
    if (!emit_) return;
    asio::post(io_, [this, m = std::string(method), p = std::move(params), origin]() mutable {
        emit_(m, std::move(p), origin);
    });
}

void Instrument::set_state_from_conditions(const std::string& reason) {
    const auto t = dev_->trigger->status();
    InstrumentState next = InstrumentState::idle;
    if (fault_)
        next = InstrumentState::fault;
    else if (op_ && (op_->kind == "calibrate" || op_->kind == "set_target"))
        next = InstrumentState::calibrating;
    else if (op_ && (op_->kind == "acquire" || op_->kind == "monitor"))
        next = InstrumentState::acquiring;
    else if (t.firing)
        next = InstrumentState::firing;
    else if (t.armed)
        next = InstrumentState::armed;
    if (next == state_) return;
    const InstrumentState previous = state_;
    state_ = next;
    spdlog::info("state {} -> {} ({})", to_string(previous), to_string(next), reason);
    json::object p;
    p["state"] = to_string(next);
    p["previous"] = to_string(previous);
    p["reason"] = reason;
    emit("state.changed", std::move(p));
}

void Instrument::latch_fault(const drivers::Error& error, const std::string& where) {
    dev_->trigger->disarm();
    dev_->stage->halt_all();
    if (dev_->digitizer) dev_->digitizer->cancel();
    const bool first = !fault_;
    if (first) {
        fault_ = drivers::make_error(error.code, where + ": " + error.describe());
        spdlog::error("fault latched: {}", fault_->message);
        emit("fault", error_json(*fault_));
    }
    if (op_ && !op_->saving) {
        op_->cancelled = true;
        finish_operation(rpc(proto::kFaultLatched, "fault: " + fault_->message));
    }
    set_state_from_conditions("fault");
}

void Instrument::clear_fault(std::function<void(proto::Result<json::object>)> reply) {
    const auto state_now = [this] {
        json::object r;
        r["state"] = to_string(state_);
        return r;
    };
    if (!fault_) {
        reply(state_now());
        return;
    }
    if (clearing_fault_) {
        reply(rpc(proto::kBusy, "a fault.clear is in progress"));
        return;
    }
    if (dev_->trigger->status().state == drivers::DeviceState::error) {
        if (Status st = dev_->trigger->recover(); !st)
            return reply(proto::device_error(
                st.error().code, "the laser trigger's fault persists: " + st.error().describe()));
    }
    // The devices in error recover on their own threads; the fault stays latched until every
    // one has, and the first that does not gives the reply's reason.
    struct Pending {
        std::size_t left = 0;
        std::optional<drivers::Error> failed;
        std::string where;
    };
    auto pending = std::make_shared<Pending>();
    auto finish = [this, pending, reply, state_now] {
        if (--pending->left > 0) return;
        clearing_fault_ = false;
        if (pending->failed) {
            spdlog::warn("fault.clear: {} still in error: {}", pending->where,
                         pending->failed->describe());
            reply(proto::device_error(
                pending->failed->code,
                "the fault persists: " + pending->where + ": " + pending->failed->describe()));
            return;
        }
        if (fault_) {
            spdlog::info("fault cleared: {}", fault_->message);
            fault_.reset();
            set_state_from_conditions("fault cleared");
        }
        reply(state_now());
    };
    auto record = [pending](std::string where, const drivers::Status& st) {
        if (!st && !pending->failed) {
            pending->failed = st.error();
            pending->where = std::move(where);
        }
    };
    std::vector<Axis> axes;
    for (Axis a : dev_->stage->axes())
        if (dev_->stage->snapshot(a).state == drivers::DeviceState::error) axes.push_back(a);
    const bool digitizer = dev_->digitizer->status().state == drivers::DeviceState::error;
    pending->left = axes.size() + (digitizer ? 1 : 0) + 1;  // + 1: released below
    clearing_fault_ = true;
    for (Axis a : axes)
        dev_->stage->recover(a, [record, finish, a](drivers::Status st) {
            record(fmt::format("stage axis {}", drivers::to_string(a)), st);
            finish();
        });
    if (digitizer)
        dev_->digitizer->open([record, finish](drivers::Status st) {
            record("digitizer", st);
            finish();
        });
    finish();
}

json::object Instrument::status(json::storage_ptr sp) const {
    // Every object is made in `sp` and sized for its members: no rehash, and no copy when
    // it is moved into its parent.
    json::object s(17, sp);
    s["state"] = to_string(state_);
    if (fault_)
        s["fault"] = proto::error_object(fault_->code, fault_->describe(), sp);
    else
        s["fault"] = nullptr;
    s["simulated"] = simulated_;
    s["time_scale"] = dev_->sim_trigger ? json::value(dev_->sim_trigger->settings().time_scale)
                                        : json::value(nullptr);
    json::array axes(sp);
    for (Axis a : dev_->stage->axes()) {
        const auto snap = dev_->stage->snapshot(a);
        json::object o(9, sp);
        o["axis"] = drivers::to_string(a);
        o["position_um"] = optional_number(snap.position_um);
        o["trusted"] = snap.trusted;
        o["moving"] = snap.moving;
        o["homing"] = snap.homing;
        o["state"] = drivers::to_string(snap.state);
        if (snap.fault)
            o["fault"] = snap.fault->describe();
        else
            o["fault"] = nullptr;
        o["untrusted_reason"] = snap.untrusted_reason;
        o["controller"] = snap.controller;
        axes.push_back(std::move(o));
    }
    json::object stage(1, sp);
    stage["axes"] = std::move(axes);
    s["stage"] = std::move(stage);
    const auto t = dev_->trigger->status();
    json::object laser(5, sp);
    laser["armed"] = t.armed;
    laser["firing"] = t.firing;
    laser["inhibited"] = t.inhibited;
    laser["rate_hz"] = t.rate_hz;
    laser["pulses"] = t.pulses;
    s["laser"] = std::move(laser);
    const auto d = dev_->digitizer->status();
    json::object dig(3, sp);
    dig["state"] = drivers::to_string(d.state);
    dig["acquiring"] = d.acquiring;
    dig["profiles"] = d.profiles;
    s["digitizer"] = std::move(dig);
    if (op_) {
        json::object o(5, sp);
        o["id"] = op_->id;
        o["kind"] = op_->kind;
        o["fraction"] = op_->fraction;
        o["step"] = op_->step;
        o["remaining_s"] = op_->remaining_s;
        s["operation"] = std::move(o);
    } else {
        s["operation"] = nullptr;
    }
    if (history_.empty())
        s["calibration"] = nullptr;
    else
        s["calibration"] = to_json(history_.back(), sp);
    json::object mon(2, sp);
    mon["enabled"] = cfg_.monitor.enabled;
    mon["alarm"] = monitor_.focus_drift_alarm() || monitor_.lateral_alarm();
    s["monitor"] = std::move(mon);
    if (simulated_) {
        // The simulator's hidden truth, shown so that a dry run can be judged.
        json::object truth(5, sp);
        truth["s0_um"] = cfg_.truth.s0_um;
        truth["fiber_dx_m"] = cfg_.truth.fiber_dx_m;
        truth["fiber_dy_m"] = cfg_.truth.fiber_dy_m;
        truth["tilt_x_rad"] = cfg_.truth.tilt_x_rad;
        truth["tilt_y_rad"] = cfg_.truth.tilt_y_rad;
        s["sim_truth"] = std::move(truth);
    }
    s["pending_writes"] = disk_.pending();
    s["unsaved_writes"] = disk_.waiting_for_retry();
    if (const std::string e = disk_.last_error(); !e.empty())
        s["storage_error"] = json::string(e, sp);
    else
        s["storage_error"] = nullptr;
    s["uptime_s"] =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count();
    return s;
}

// --- operations -------------------------------------------------------------------------

std::uint64_t Instrument::begin_operation(std::string kind, SessionId origin) {
    op_ = std::make_unique<Operation>();
    op_->id = next_operation_++;
    op_->kind = std::move(kind);
    op_->origin = origin;
    spdlog::info("operation {} ({}) started", op_->id, op_->kind);
    set_state_from_conditions(op_->kind + " started");
    return op_->id;
}

void Instrument::progress(double fraction, std::string step, double remaining_s) {
    if (!op_) return;
    op_->fraction = fraction;
    op_->step = std::move(step);
    op_->remaining_s = remaining_s;
    json::object p;
    p["operation"] = op_->id;
    p["kind"] = op_->kind;
    p["fraction"] = fraction;
    p["step"] = op_->step;
    p["remaining_s"] = remaining_s;
    emit("operation.progress", std::move(p), op_->origin);
}

void Instrument::finish_operation(proto::Result<json::object> result) {
    if (!op_) return;
    auto op = std::move(op_);
    if (op->started_train) dev_->trigger->stop();
    json::object p;
    p["operation"] = op->id;
    p["kind"] = op->kind;
    p["ok"] = result.ok();
    if (result.ok()) {
        p["result"] = std::move(result.value());
        spdlog::info("operation {} ({}) done", op->id, op->kind);
    } else {
        json::object e;
        e["code"] = result.error().code;
        e["message"] = result.error().message;
        if (result.error().data) e["data"] = *result.error().data;
        p["error"] = std::move(e);
        spdlog::warn("operation {} ({}) failed: {}", op->id, op->kind, result.error().message);
    }
    emit("operation.done", std::move(p), op->origin);
    set_state_from_conditions(op->kind + " ended");
}

namespace {
bool any_axis_moving(const drivers::FocusStage& stage) {
    for (Axis a : stage.axes()) {
        const auto snap = stage.snapshot(a);
        if (snap.moving || snap.homing) return true;
    }
    return false;
}
}  // namespace

// Why a new operation (home, acquisition, calibration, target move) cannot start now, if
// it cannot: a latched fault, a running operation or a moving axis.
std::optional<RpcError> Instrument::refuse_new_operation() const {
    if (fault_)
        return rpc(proto::kFaultLatched,
                   "fault latched: " + fault_->message + "; fault.clear first");
    if (op_)
        return rpc(proto::kBusy,
                   "a " + op_->kind + " runs (operation " + std::to_string(op_->id) + ")");
    if (any_axis_moving(*dev_->stage))
        return rpc(proto::kBusy,
                   "the stage is moving: stage.halt, or wait for its stage.move_done");
    return std::nullopt;
}

std::optional<RpcError> Instrument::check_target(Axis axis, std::string_view parameter,
                                                 double target_um) const {
    const auto& m = dev_->stage->settings(axis);
    if (std::isfinite(target_um) && target_um >= m.min_um && target_um <= m.max_um)
        return std::nullopt;
    return rpc(proto::kInvalidParams,
               fmt::format("parameter '{}': axis {} target {} um outside the soft limits [{}, {}] um",
                           parameter, drivers::to_string(axis), target_um,
                           m.min_um, m.max_um));
}

std::optional<RpcError> Instrument::check_scan(const std::vector<double>& positions_um) const {
    const auto& m = dev_->stage->settings(Axis::z);
    const double side = m.approach == drivers::ApproachSide::positive ? 1.0 : -1.0;
    for (std::size_t i = 0; i < positions_um.size(); ++i) {
        const std::string name = fmt::format("positions_um[{}]", i);
        if (auto bad = check_target(Axis::z, name, positions_um[i])) return bad;
        // The final approach comes from the configured side; its pre-position (when the
        // scan arrives from the other side) must be inside the limits too.
        if (auto bad = check_target(Axis::z, name + " backlash approach",
                                    positions_um[i] - side * m.backlash_um))
            return bad;
    }
    return std::nullopt;
}

proto::Result<json::object> Instrument::stage_move(const std::string& axis_name, double value_um,
                                                   bool relative, SessionId origin) {
    const auto axis = parse_axis(axis_name);
    if (!axis || !dev_->stage->has_axis(*axis))
        return rpc(proto::kInvalidParams,
                   "parameter 'axis': no axis '" + axis_name + "' on this stage");
    if (fault_)
        return rpc(proto::kFaultLatched,
                   "fault latched: " + fault_->message + "; fault.clear first");
    if (op_)
        return rpc(proto::kBusy,
                   "a " + op_->kind + " runs (operation " + std::to_string(op_->id) + ")");
    const auto snap = dev_->stage->snapshot(*axis);
    if (snap.moving || snap.homing)
        return rpc(proto::kBusy,
                   "axis " + axis_name + " is moving: stage.halt, or wait for its stage.move_done");
    // A target the stage would refuse is refused here, before it is an operation.
    if (relative && !snap.position_um)
        return rpc(proto::kDeviceError,
                   "axis " + axis_name + ": position unknown, a relative move has no origin");
    const double target_um = relative ? *snap.position_um + value_um : value_um;
    if (auto bad = check_target(*axis, relative ? "distance_um" : "position_um", target_um))
        return *bad;
    const std::uint64_t id = next_operation_++;
    auto done = [this, id, origin, axis_name](const drivers::MoveDone& d) {
        json::object p;
        p["operation"] = id;
        p["axis"] = axis_name;
        p["kind"] = d.kind == drivers::MotionKind::home ? "home" : "move";
        p["target_um"] = d.target_um;
        p["position_um"] = optional_number(d.position_um);
        p["ok"] = d.result.ok();
        p["error"] =
            d.result.ok() ? json::value(nullptr) : json::value(error_json(d.result.error()));
        p["null_move"] = d.null_move;
        emit("stage.move_done", std::move(p), origin);
    };
    if (relative)
        dev_->stage->move_relative(*axis, value_um, done);
    else
        dev_->stage->move(*axis, value_um, done);
    json::object r;
    r["operation"] = id;
    return r;
}

proto::Result<json::object> Instrument::stage_home(const std::string& axis_name, SessionId origin) {
    const auto axis = parse_axis(axis_name);
    if (!axis || !dev_->stage->has_axis(*axis))
        return rpc(proto::kInvalidParams,
                   "parameter 'axis': no axis '" + axis_name + "' on this stage");
    if (auto refused = refuse_new_operation()) return *refused;
    const std::uint64_t id = next_operation_++;
    dev_->stage->home(*axis, [this, id, origin, axis_name](const drivers::MoveDone& d) {
        json::object p;
        p["operation"] = id;
        p["axis"] = axis_name;
        p["kind"] = "home";
        p["target_um"] = d.target_um;
        p["position_um"] = optional_number(d.position_um);
        p["ok"] = d.result.ok();
        p["error"] =
            d.result.ok() ? json::value(nullptr) : json::value(error_json(d.result.error()));
        p["null_move"] = false;
        emit("stage.move_done", std::move(p), origin);
        if (d.result.ok() && d.position_um) {
            write_on_disk("saving the stage reference", "stage.json", 0,
                          [this, ref = StageReference{axis_name, *d.position_um, true, now_iso()}] {
                              store_.save_stage({ref});
                          });
        }
    });
    json::object r;
    r["operation"] = id;
    return r;
}

proto::Result<json::object> Instrument::stage_halt(const std::optional<std::string>& axis_name) {
    if (axis_name) {
        const auto axis = parse_axis(*axis_name);
        if (!axis || !dev_->stage->has_axis(*axis))
            return rpc(proto::kInvalidParams,
                       "parameter 'axis': no axis '" + *axis_name + "' on this stage");
        dev_->stage->halt(*axis);
    } else {
        dev_->stage->halt_all();
    }
    if (op_ && (op_->kind == "calibrate" || op_->kind == "set_target")) {
        op_->cancelled = true;
        dev_->digitizer->cancel();
    }
    return json::object{};
}

void Instrument::stage_sync(const std::string& axis_name, std::optional<double> position_um,
                            std::function<void(proto::Result<json::object>)> reply) {
    const auto axis = parse_axis(axis_name);
    if (!axis || !dev_->stage->has_axis(*axis)) {
        reply(rpc(proto::kInvalidParams,
                  "parameter 'axis': no axis '" + axis_name + "' on this stage"));
        return;
    }
    if (fault_) {
        reply(
            rpc(proto::kFaultLatched, "fault latched: " + fault_->message + "; fault.clear first"));
        return;
    }
    if (op_) {
        reply(rpc(proto::kBusy, "a " + op_->kind + " runs (operation " + std::to_string(op_->id) +
                                    "): the position frame cannot change under it"));
        return;
    }
    if (position_um) {
        if (auto bad = check_target(*axis, "position_um", *position_um)) {
            reply(*bad);
            return;
        }
    }
    dev_->stage->sync(*axis, position_um, [this, axis, axis_name, reply](drivers::Status st) {
        if (!st) {
            reply(st.error().code == drivers::errc::busy ? rpc(proto::kBusy, st.error().describe())
                                                         : device_rpc(st.error()));
            return;
        }
        const auto snap = dev_->stage->snapshot(*axis);
        json::object r;
        r["axis"] = axis_name;
        r["position_um"] = optional_number(snap.position_um);
        r["trusted"] = snap.trusted;
        reply(std::move(r));
    });
}

namespace {
json::object laser_json(const drivers::TriggerStatus& t) {
    json::object laser;
    laser["armed"] = t.armed;
    laser["firing"] = t.firing;
    laser["inhibited"] = t.inhibited;
    laser["rate_hz"] = t.rate_hz;
    laser["pulses"] = t.pulses;
    return laser;
}

RpcError trigger_rpc(const drivers::Error& e) {
    if (e.code == drivers::errc::inhibited || e.code == drivers::errc::not_armed)
        return RpcError{proto::kSafetyInterlock, e.describe(), {}};
    if (e.code == drivers::errc::invalid_argument)
        return RpcError{proto::kInvalidParams, "parameter 'rate_hz': " + e.describe(), {}};
    return proto::device_error(e.code, e.describe());
}
}  // namespace

proto::Result<json::object> Instrument::laser_arm() {
    if (fault_)
        return rpc(proto::kFaultLatched,
                   "fault latched: " + fault_->message + "; fault.clear first");
    if (dev_->trigger->status().inhibited)
        return rpc(proto::kSafetyInterlock, "laser inhibit asserted: cannot arm");
    if (Status st = dev_->trigger->arm(); !st) return trigger_rpc(st.error());
    set_state_from_conditions("laser armed");
    return laser_json(dev_->trigger->status());
}

proto::Result<json::object> Instrument::laser_disarm() {
    dev_->trigger->disarm();
    if (op_ && !op_->saving) {  // disarming always works; an operation that fires ends now
        op_->cancelled = true;
        dev_->digitizer->cancel();
        finish_operation(rpc(proto::kSafetyInterlock, "laser disarmed during the " + op_->kind));
    }
    set_state_from_conditions("laser disarmed");
    return laser_json(dev_->trigger->status());
}

proto::Result<json::object> Instrument::laser_start(std::optional<double> rate_hz) {
    if (op_) return rpc(proto::kBusy, "a " + op_->kind + " runs: it controls the pulse train");
    if (fault_)
        return rpc(proto::kFaultLatched,
                   "fault latched: " + fault_->message + "; fault.clear first");
    if (Status st = dev_->trigger->start(rate_hz.value_or(cfg_.acquisition.rate_hz)); !st)
        return trigger_rpc(st.error());
    set_state_from_conditions("pulse train started");
    return laser_json(dev_->trigger->status());
}

proto::Result<json::object> Instrument::laser_stop() {
    if (op_) return rpc(proto::kBusy, "a " + op_->kind + " runs: focus.cancel it, or laser.disarm");
    dev_->trigger->stop();
    set_state_from_conditions("pulse train stopped");
    return laser_json(dev_->trigger->status());
}

// Starts the train if it does not run (the trigger refuses when not armed or inhibited),
// acquires `shots`, and records the profile when asked.
void Instrument::run_acquisition(
    std::uint32_t shots, bool record,
    std::function<void(drivers::Result<drivers::AcquiredProfile>)> done) {
    const auto t = dev_->trigger->status();
    if (!t.firing) {
        if (Status st = dev_->trigger->start(cfg_.acquisition.rate_hz); !st) {
            done(st.error());
            return;
        }
        if (op_) op_->started_train = true;
    }
    const double time_scale = dev_->sim_trigger ? dev_->sim_trigger->settings().time_scale : 1.0;
    const double rate = dev_->trigger->status().rate_hz > 0.0 ? dev_->trigger->status().rate_hz
                                                              : cfg_.acquisition.rate_hz;
    const double seconds = shots / (rate * time_scale);
    drivers::AcquisitionRequest req;
    req.shots = shots;
    req.timeout = std::chrono::milliseconds(
        static_cast<std::int64_t>(1000.0 * (cfg_.acquisition.timeout_margin * seconds + 5.0)));
    dev_->digitizer->acquire(req, [this, record,
                                   done](drivers::Result<drivers::AcquiredProfile> p) {
        if (p && record && cfg_.acquisition.record) {
            LicelFileMetadata meta;
            meta.repetition_rate_hz = cfg_.acquisition.rate_hz;
            // The file holds raw ADC sums: the writer needs the recorder's range and bits.
            if (cfg_.digitizer.driver == config::DigitizerDriver::licel) {
                meta.analog_input_range_mv = cfg_.digitizer.licel.input_range_mv;
                if (cfg_.digitizer.licel.adc_bits != 0)
                    meta.adc_bits = cfg_.digitizer.licel.adc_bits;
            } else if (const auto* a = std::get_if<model::AnalogDetector>(&cfg_.scene.detector())) {
                meta.analog_input_range_mv = a->input_range_mV;
                meta.adc_bits = a->adc_bits;
            }
            meta.stage_position_um = dev_->stage->snapshot(Axis::z).position_um.value_or(0.0);
            // The operation completes once its file is on disk, or with the reason it is not
            // ("file" null, "file_error"): the profile is then kept and written later.
            auto written = std::make_shared<std::string>();
            // Copied before p is moved below (the order of the arguments' evaluation is
            // unspecified).
            auto profile = std::make_shared<const drivers::AcquiredProfile>(p.value());
            if (op_ && op_->kind == "acquire") {
                op_->saving = true;  // measured: only the file is left
                if (op_->started_train) {
                    dev_->trigger->stop();
                    op_->started_train = false;
                }
            }
            auto write = [this, written, profile, meta] {
                std::filesystem::create_directories(store_.dir() / "profiles");
                *written = write_licel_file(store_.dir() / "profiles", *profile, meta).string();
            };
            write_on_disk("recording the profile of " + iso_time(profile->start), "",
                          profile_bytes(*profile), std::move(write),
                          [this, written, done, p = std::move(p)](DiskWriter::Outcome failed) mutable {
                              last_profile_file_ = failed ? "" : *written;
                              last_profile_error_ = failed.value_or("");
                              done(std::move(p));
                          });
            return;
        }
        last_profile_file_.clear();
        last_profile_error_.clear();
        done(std::move(p));
    });
}

proto::Result<json::object> Instrument::acquire(std::optional<std::uint32_t> shots,
                                                std::optional<bool> record, SessionId origin) {
    if (auto refused = refuse_new_operation()) return *refused;
    const auto t = dev_->trigger->status();
    if (!t.armed) return rpc(proto::kSafetyInterlock, "laser not armed: laser.arm first");
    if (t.inhibited) return rpc(proto::kSafetyInterlock, "laser inhibit asserted");
    const std::uint32_t n = shots.value_or(cfg_.acquisition.shots);
    if (record.value_or(true) && cfg_.acquisition.record) {
        if (auto refused = refuse_recording()) return *refused;
    }
    const std::uint64_t id = begin_operation("acquire", origin);
    progress(0.0, "acquiring", n / cfg_.acquisition.rate_hz);
    run_acquisition(
        n, record.value_or(true), [this, id](drivers::Result<drivers::AcquiredProfile> p) {
            if (!op_ || op_->id != id) return;
            if (!p) {
                if (p.error().code == drivers::errc::disconnected ||
                    p.error().code == drivers::errc::protocol) {
                    latch_fault(p.error(), "digitizer");
                    return;
                }
                finish_operation(p.error().code == drivers::errc::inhibited ||
                                         p.error().code == drivers::errc::not_armed
                                     ? trigger_rpc(p.error())
                                     : device_rpc(p.error()));
                return;
            }
            const auto& prof = p.value();
            json::object r;
            r["shots"] = prof.shots;
            r["bins"] = std::max(prof.photon_counts.size(), prof.analog_mv.size());
            r["bin_width_m"] = prof.bin_width_m;
            r["position_um"] = optional_number(dev_->stage->snapshot(Axis::z).position_um);
            r["photon_counts_total"] =
                std::accumulate(prof.photon_counts.begin(), prof.photon_counts.end(), 0.0);
            r["file"] =
                last_profile_file_.empty() ? json::value(nullptr) : json::value(last_profile_file_);
            r["file_error"] = last_profile_error_.empty() ? json::value(nullptr)
                                                          : json::value(last_profile_error_);
            r["start"] = iso_time(prof.start);
            r["end"] = iso_time(prof.end);
            finish_operation(std::move(r));
        });
    json::object r;
    r["operation"] = id;
    return r;
}

// --- focus calibration ------------------------------------------------------------------

proto::Result<json::object> Instrument::calibrate(const CalibrateRequest& request,
                                                  SessionId origin) {
    if (auto refused = refuse_new_operation()) return *refused;
    const auto t = dev_->trigger->status();
    if (!t.armed) return rpc(proto::kSafetyInterlock, "laser not armed: laser.arm first");
    if (t.inhibited) return rpc(proto::kSafetyInterlock, "laser inhibit asserted");
    const auto z = dev_->stage->snapshot(Axis::z);
    if (!z.trusted)
        return rpc(proto::kDeviceError, "stage axis z position untrusted (" + z.untrusted_reason +
                                            "): stage.home or stage.sync first");
    if (cfg_.acquisition.record) {
        if (auto refused = refuse_recording()) return *refused;
    }
    const auto positions = request.positions_um
                               ? request.positions_um
                               : (cfg_.calibration.positions_um.empty()
                                      ? std::nullopt
                                      : std::optional(cfg_.calibration.positions_um));
    // The whole scan is checked before the first move or pulse.
    if (positions) {
        if (auto bad = check_scan(*positions)) return *bad;
    }
    const std::uint64_t id = begin_operation("calibrate", origin);
    op_->target = request.target.value_or(cfg_.calibration.target);
    op_->target_q_um = request.target_q_um ? request.target_q_um
                                           : std::optional<double>(cfg_.calibration.target_q_um);
    if (positions) {
        op_->positions_um = *positions;
        op_->shots.assign(positions->size(),
                          request.shots_per_position.value_or(cfg_.calibration.shots_per_position));
        progress(0.0, "moving", 0.0);
        calibration_step();
    } else {
        // The scan plan (exchange search on the estimator's bound) takes about a second:
        // off the loop.
        progress(0.0, "planning", 0.0);
        model::PlanOptions plan = cfg_.calibration.plan;
        // Candidate positions s = s0_guess + sign * q stay inside the soft limits, with room
        // for the backlash approach.
        const auto& motion = dev_->stage->settings(Axis::z);
        const double lo_um = motion.min_um + motion.backlash_um + motion.deadband_um;
        const double hi_um = motion.max_um - motion.deadband_um;
        const double sign = plan.sign >= 0 ? 1.0 : -1.0;
        const double q_a = sign * (lo_um - plan.s0_guess_um) * 1e-6;
        const double q_b = sign * (hi_um - plan.s0_guess_um) * 1e-6;
        plan.q_min_m = std::max(plan.q_min_m, std::min(q_a, q_b));
        plan.q_max_m = std::min(plan.q_max_m, std::max(q_a, q_b));
        if (!(plan.q_max_m > plan.q_min_m + plan.q_step_m)) {
            op_.reset();
            set_state_from_conditions("calibration refused");
            return rpc(
                proto::kInvalidParams,
                fmt::format("the scan range around s0_guess {} um does not fit the z soft limits "
                            "[{}, {}] um",
                            plan.s0_guess_um, motion.min_um, motion.max_um));
        }
        auto scene = cfg_.scene;
        asio::post(workers_, [this, id, plan, scene] {
            std::optional<model::FocusPlan> result;
            std::string error;
            try {
                result = model::plan_focus_scan(scene, plan);
            } catch (const std::exception& e) {
                error = e.what();
            }
            asio::post(io_, [this, id, result = std::move(result), error] {
                if (!op_ || op_->id != id) return;
                if (!result) {
                    finish_operation(rpc(proto::kInternalError, "scan plan failed: " + error));
                    return;
                }
                if (auto bad = check_scan(result->positions_um)) {
                    finish_operation(rpc(proto::kInternalError,
                                         "scan plan outside the stage's range: " + bad->message));
                    return;
                }
                op_->positions_um = result->positions_um;
                op_->shots = result->shots;
                spdlog::info("calibration plan: {} positions, expected sigma {:.2f} um",
                             result->positions_um.size(), result->expected_sigma_um);
                calibration_step();
            });
        });
    }
    json::object r;
    r["operation"] = id;
    return r;
}

void Instrument::calibration_step() {
    if (!op_) return;
    if (op_->cancelled) {
        finish_operation(rpc(proto::kCancelled, "calibration cancelled"));
        return;
    }
    const std::size_t n = op_->positions_um.size();
    if (op_->index >= n) {
        if (op_->kind == "monitor")
            monitor_fit();
        else
            calibration_fit();
        return;
    }
    const double time_scale = dev_->sim_trigger ? dev_->sim_trigger->settings().time_scale : 1.0;
    double remaining = 0.0;
    for (std::size_t k = op_->index; k < n; ++k)
        remaining += static_cast<double>(op_->shots[k]) / (cfg_.acquisition.rate_hz * time_scale);
    progress(static_cast<double>(op_->index) / static_cast<double>(n + 1),
             fmt::format("moving to position {} of {}", op_->index + 1, n), remaining);
    const std::uint64_t id = op_->id;
    dev_->stage->move(
        Axis::z, op_->positions_um[op_->index],
        [this, id, remaining, n](const drivers::MoveDone& d) {
            if (!op_ || op_->id != id) return;
            if (op_->cancelled) {
                finish_operation(rpc(proto::kCancelled, "calibration cancelled"));
                return;
            }
            if (!d.result.ok()) {
                // The plan was checked against the limits before it started: a move that
                // fails now (position lost, stall, limit switch, not in position) is the
                // stage's fault, and the laser stops with it.
                if (d.result.error().code == drivers::errc::cancelled)
                    finish_operation(rpc(proto::kCancelled, op_->kind + " cancelled"));
                else
                    latch_fault(d.result.error(), "stage axis z");
                return;
            }
            auto timer = std::make_shared<asio::steady_timer>(
                io_, std::chrono::milliseconds(
                         static_cast<std::int64_t>(1000.0 * cfg_.calibration.settle_s)));
            timer->async_wait([this, id, timer, remaining, n,
                               position = d.position_um.value_or(d.target_um)](auto) {
                if (!op_ || op_->id != id) return;
                if (op_->cancelled) {  // no acquisition (and no pulse) after a cancel
                    finish_operation(rpc(proto::kCancelled, op_->kind + " cancelled"));
                    return;
                }
                progress((static_cast<double>(op_->index) + 0.5) / static_cast<double>(n + 1),
                         fmt::format("acquiring at position {} of {}", op_->index + 1, n),
                         remaining);
                const auto shots = static_cast<std::uint32_t>(op_->shots[op_->index]);
                run_acquisition(
                    shots, true, [this, id, position](drivers::Result<drivers::AcquiredProfile> p) {
                        if (!op_ || op_->id != id) return;
                        if (!p) {
                            if (p.error().code == drivers::errc::disconnected ||
                                p.error().code == drivers::errc::protocol) {
                                latch_fault(p.error(), "digitizer");
                                return;
                            }
                            finish_operation(op_->cancelled
                                                 ? rpc(proto::kCancelled, "calibration cancelled")
                                                 : device_rpc(p.error()));
                            return;
                        }
                        const auto& a = p.value();
                        model::Profile prof;
                        const bool pc = !a.photon_counts.empty();
                        prof.kind =
                            pc ? model::DetectorKind::photon_counting : model::DetectorKind::analog;
                        prof.shots = a.shots;
                        prof.bin_width_m = a.bin_width_m;
                        prof.first_bin_range_m = a.first_bin_range_m;
                        prof.stage_position_um = position;
                        prof.values = pc ? a.photon_counts : a.analog_mv;
                        op_->profiles.push_back(std::move(prof));
                        ++op_->index;
                        calibration_step();
                    });
            });
        });
}

// Fits the running operation's profiles on the worker pool. `done` runs on the loop, with
// the fit or the reason it was refused, only while that operation is still current; a
// cancelled one ends here instead.
void Instrument::fit_on_worker(
    const model::FocusOptions& options,
    std::function<void(std::optional<model::FocusFit>, const std::string&)> done) {
    const std::uint64_t id = op_->id;
    asio::post(workers_, [this, id, profiles = op_->profiles, sign = cfg_.calibration.plan.sign,
                          scene = cfg_.scene, options, done = std::move(done)]() mutable {
        std::optional<model::FocusFit> fit;
        std::string error;
        try {
            fit = model::fit_focus(model::FocusInstrument::of(scene, sign), profiles, options);
        } catch (const std::exception& e) {
            error = e.what();
        }
        asio::post(io_, [this, id, fit = std::move(fit), error = std::move(error),
                         done = std::move(done)]() mutable {
            if (!op_ || op_->id != id) return;
            if (op_->cancelled) {
                finish_operation(rpc(proto::kCancelled, op_->kind == "monitor"
                                                            ? "monitor cycle cancelled"
                                                            : "calibration cancelled"));
                return;
            }
            done(std::move(fit), error);
        });
    });
}

void Instrument::calibration_fit() {
    progress(static_cast<double>(op_->positions_um.size()) /
                 static_cast<double>(op_->positions_um.size() + 1),
             "fitting", 0.0);
    fit_on_worker({}, [this](std::optional<model::FocusFit> fit, const std::string& error) {
        if (!fit) {
            finish_operation(
                rpc(proto::kInvalidParams, "the focus fit refused the data: " + error));
            return;
        }
        spdlog::info("focus fit: s0 = {:.2f} um, sigma {:.2f} um, verdict {}", fit->s0_um,
                     fit->sigma_um, model::to_string(fit->verdict));
        json::object f;
        f["verdict"] = model::to_string(fit->verdict);
        f["ok"] = fit->verdict == model::FocusVerdict::ok;
        f["chi2_per_dof"] = fit->chi2_dof;
        f["reason"] = fit->reason;
        f["lateral_score_z"] = fit->lateral_score_z;
        last_fit_ = *fit;
        if (fit->verdict != model::FocusVerdict::ok) {
            // A fit the estimator rejects moves nothing: the result says why.
            json::object r = f;
            r["s0_um"] = fit->s0_um;
            r["sigma_um"] = fit->sigma_um;
            r["positions_um"] = json::value_from(op_->positions_um);
            r["shots_per_position"] = op_->shots.empty() ? 0 : op_->shots.front();
            r["duration_s"] =
                std::chrono::duration<double>(std::chrono::steady_clock::now() - op_->started)
                    .count();
            r["time"] = now_iso();
            r["target"] = target_name(op_->target);
            r["stage_position_um"] = optional_number(dev_->stage->snapshot(Axis::z).position_um);
            // Rejected fits are part of the history too (with no target).
            CalibrationRecord rec;
            rec.time_iso = now_iso();
            rec.s0_um = fit->s0_um;
            rec.sigma_um = fit->sigma_um;
            rec.verdict = std::string(model::to_string(fit->verdict));
            rec.ok = false;
            rec.chi2_per_dof = fit->chi2_dof;
            rec.target = std::string(target_name(op_->target));
            rec.target_q_um = std::numeric_limits<double>::quiet_NaN();
            rec.target_position_um = std::numeric_limits<double>::quiet_NaN();
            rec.positions_um = op_->positions_um;
            rec.shots_per_position = op_->shots.empty() ? 0 : op_->shots.front();
            rec.duration_s = r.at("duration_s").to_number<double>();
            rec.stage_position_um = dev_->stage->snapshot(Axis::z).position_um.value_or(
                std::numeric_limits<double>::quiet_NaN());
            history_.push_back(rec);
            save_calibration_then_finish(rec, std::move(r));
            return;
        }
        calibration_target(fit->s0_um, fit->sigma_um, f);
    });
}

void Instrument::move_target_for(double s0_um, model::TargetMode mode, std::optional<double> q_um,
                                 std::function<void(proto::Result<json::object>)> done) {
    model::TargetRequest req;
    req.mode = mode;
    req.q_m = q_um.value_or(0.0) * 1e-6;
    req.window_min_m = cfg_.calibration.window_min_m;
    req.window_max_m = cfg_.calibration.window_max_m;
    req.max_dynamic_range = cfg_.calibration.max_dynamic_range;
    model::OperatingPoint point;
    try {
        point = model::operating_point(cfg_.scene.optics(), s0_um, cfg_.calibration.plan.sign, req);
    } catch (const std::exception& e) {
        done(rpc(proto::kInvalidParams, std::string("target: ") + e.what()));
        return;
    }
    dev_->stage->move(Axis::z, point.stage_position_um, [point, done](const drivers::MoveDone& d) {
        if (!d.result.ok()) {
            done(d.result.error().code == drivers::errc::cancelled
                     ? rpc(proto::kCancelled, "target move halted: " + d.result.error().message)
                     : device_rpc(d.result.error()));
            return;
        }
        json::object r;
        r["target"] = target_name(point.mode);
        r["target_q_um"] = point.q_m * 1e6;
        r["target_position_um"] = point.stage_position_um;
        r["position_um"] = optional_number(d.position_um);
        done(std::move(r));
    });
}

// "Done" means durable: the operation ends once the record is on disk (file and directory
// fsync'ed), with "persisted": true; or, when the write failed (a full disk), with
// "persisted": false and the error, the record kept and written as soon as the disk takes
// it (storage.written then says so).
void Instrument::save_calibration_then_finish(const CalibrationRecord& rec, json::object result) {
    const std::uint64_t id = op_->id;
    op_->saving = true;
    if (op_->started_train) {
        dev_->trigger->stop();
        op_->started_train = false;
    }
    // Retried as it is: the record goes into the store's history once (on the first
    // attempt that gets as far), then every attempt writes whatever that history holds
    // unsaved. No key: a later calibration must not supersede this write, which may not
    // have added its record yet.
    auto added = std::make_shared<bool>(false);
    write_on_disk(
        "saving the calibration of " + rec.time_iso, "", 4096,
        [this, rec, added] {
            if (!*added) {
                store_.add_calibration(rec);
                *added = true;
            }
            store_.flush();
        },
        [this, id, result = std::move(result)](DiskWriter::Outcome failed) mutable {
            result["persisted"] = !failed;
            result["persist_error"] = failed ? json::value(*failed) : json::value(nullptr);
            if (!op_ || op_->id != id) return;
            finish_operation(std::move(result));
        });
}

std::optional<RpcError> Instrument::refuse_recording() const {
    if (disk_.can_accept(std::size_t{1} << 20U)) return std::nullopt;
    return rpc(proto::kDeviceError,
               fmt::format("storage: {} write(s) wait for the disk ({}): a recorded acquisition "
                           "would not fit in memory; free space, or acquire with record false",
                           disk_.waiting_for_retry() + disk_.pending(), disk_.last_error()));
}

void Instrument::calibration_target(double s0_um, double sigma_um, const json::object& fit) {
    progress(1.0 - 0.5 / static_cast<double>(op_->positions_um.size() + 1), "moving to the target",
             0.0);
    const std::uint64_t id = op_->id;
    move_target_for(
        s0_um, op_->target, op_->target_q_um,
        [this, id, s0_um, sigma_um, fit](proto::Result<json::object> moved) {
            if (!op_ || op_->id != id) return;
            if (!moved) {
                finish_operation(moved.error());
                return;
            }
            CalibrationRecord rec;
            rec.time_iso = now_iso();
            rec.s0_um = s0_um;
            rec.sigma_um = sigma_um;
            rec.verdict = json::value_to<std::string>(fit.at("verdict"));
            rec.ok = fit.at("ok").as_bool();
            rec.chi2_per_dof = fit.at("chi2_per_dof").to_number<double>();
            rec.target = json::value_to<std::string>(moved->at("target"));
            rec.target_q_um = moved->at("target_q_um").to_number<double>();
            rec.target_position_um = moved->at("target_position_um").to_number<double>();
            rec.positions_um = op_->positions_um;
            rec.shots_per_position = op_->shots.empty() ? 0 : op_->shots.front();
            rec.duration_s =
                std::chrono::duration<double>(std::chrono::steady_clock::now() - op_->started)
                    .count();
            rec.stage_position_um = moved->at("position_um").is_null()
                                        ? rec.target_position_um
                                        : moved->at("position_um").to_number<double>();
            history_.push_back(rec);
            // The monitor follows the new calibration; its first cycle is this fit.
            model::MonitorOptions o = cfg_.monitor.options;
            o.calibrated_s0_um = s0_um;
            monitor_ = model::MisalignmentMonitor(o);
            json::object r = to_json(rec);
            r["reason"] = fit.at("reason");
            r["lateral_score_z"] = fit.at("lateral_score_z");
            save_calibration_then_finish(rec, std::move(r));
        });
}

proto::Result<json::object> Instrument::cancel(std::optional<std::int64_t> operation) {
    json::object r;
    if (!op_ && operation) {
        r["cancelled"] = false;  // no such running operation: nothing is touched
        return r;
    }
    if (!op_) {
        // A move or homing is not a tracked operation: cancelling it halts the stage.
        bool moving = false;
        for (Axis a : dev_->stage->axes()) {
            const auto snap = dev_->stage->snapshot(a);
            moving = moving || snap.moving || snap.homing;
        }
        if (moving) dev_->stage->halt_all();
        r["cancelled"] = moving;
        return r;
    }
    if ((operation && static_cast<std::uint64_t>(*operation) != op_->id) || op_->saving) {
        r["cancelled"] = false;  // not that operation, or too late: its record is being saved
        return r;
    }
    op_->cancelled = true;
    dev_->digitizer->cancel();
    dev_->stage->halt_all();
    r["cancelled"] = true;
    return r;
}

proto::Result<json::object> Instrument::set_target(model::TargetMode mode,
                                                   std::optional<double> q_um, SessionId origin) {
    if (auto refused = refuse_new_operation()) return *refused;
    if (!last_good(history_))
        return rpc(proto::kDeviceError, "no accepted calibration yet: focus.calibrate first");
    const std::uint64_t id = begin_operation("set_target", origin);
    progress(0.0, "moving to the target", 0.0);
    move_target_for(last_good(history_)->s0_um, mode, q_um,
                    [this, id](proto::Result<json::object> r) {
                        if (!op_ || op_->id != id) return;
                        finish_operation(std::move(r));
                    });
    json::object r;
    r["operation"] = id;
    return r;
}

json::object Instrument::history(std::size_t limit) const {
    json::array a;
    for (auto it = history_.rbegin(); it != history_.rend() && a.size() < limit; ++it)
        a.push_back(to_json(*it));
    json::object r;
    r["calibrations"] = std::move(a);
    return r;
}

json::object Instrument::monitor() const {
    json::object r;
    r["enabled"] = cfg_.monitor.enabled;
    r["alarm"] = monitor_.focus_drift_alarm() || monitor_.lateral_alarm();
    r["focus_drift_alarm"] = monitor_.focus_drift_alarm();
    r["lateral_alarm"] = monitor_.lateral_alarm();
    r["calibrated_s0_um"] =
        last_good(history_) ? json::value(last_good(history_)->s0_um) : json::value(nullptr);
    r["false_alarm_probability_per_hour"] = monitor_.false_alarm_probability_per_hour();
    r["cycles"] = monitor_cycles_;
    r["cycle_s"] = cfg_.monitor.options.cycle_s;
    r["last"] = monitor_last_;
    r["detection_delay_s_at_threshold"] =
        monitor_.detection_delay_s(cfg_.monitor.options.drift_threshold_um);
    json::array ev;
    for (const auto& e : monitor_events_) ev.push_back(e);
    r["events"] = std::move(ev);
    return r;
}

void Instrument::efficiency(std::vector<double> z_m, std::optional<double> q_um,
                            std::function<void(proto::Result<json::object>)> reply) const {
    // Bounded: a digitizer's record is at most 16384 bins, and the reply of that many
    // altitudes is about 0.4 MB. Computed on the worker pool, not on the loop.
    if (z_m.empty() || z_m.size() > max_efficiency_altitudes) {
        reply(rpc(proto::kInvalidParams,
                  fmt::format("parameter 'z_m' must hold 1 to {} altitudes, got {}",
                              max_efficiency_altitudes, z_m.size())));
        return;
    }
    for (std::size_t i = 0; i < z_m.size(); ++i) {
        if (!(z_m[i] > 0.0) || !std::isfinite(z_m[i])) {
            reply(rpc(proto::kInvalidParams,
                      fmt::format("parameter 'z_m[{}]': altitudes must be finite and > 0 m", i)));
            return;
        }
    }
    if (q_um && !std::isfinite(*q_um)) {
        reply(rpc(proto::kInvalidParams, "parameter 'q_um' must be finite"));
        return;
    }
    // Default: where the fiber is now, from the stage position and the last accepted
    // calibration's s0 (q = sign (s - s0)); 0 (infinity focus) without either.
    double q = 0.0;
    if (q_um) {
        q = *q_um;
    } else if (const CalibrationRecord* good = last_good(history_)) {
        if (const auto s = dev_->stage->snapshot(Axis::z).position_um)
            q = cfg_.calibration.plan.sign * (*s - good->s0_um);
    }
    auto optics = cfg_.scene.optics();
    asio::post(workers_, [this, optics, q, z_m = std::move(z_m),
                                                         reply = std::move(reply)]() mutable {
        proto::Result<json::object> out = rpc(proto::kInternalError, "not computed");
        try {
            model::ExactModel exact(optics.with_q(q * 1e-6));
            json::array eta;
            eta.reserve(z_m.size());
            for (double z : z_m) eta.push_back(exact.at(z).eta);
            json::object r;
            r["z_m"] = json::value_from(z_m);
            r["eta"] = std::move(eta);
            r["q_um"] = q;
            out = std::move(r);
        } catch (const std::exception& e) {
            out = rpc(proto::kInvalidParams, e.what());
        }
        asio::post(io_, [reply = std::move(reply), out = std::move(out)]() mutable {
            reply(std::move(out));
        });
    });
}

void Instrument::schedule_monitor_cycle() {
    if (!cfg_.monitor.enabled || shut_down_) return;
    if (!monitor_timer_) monitor_timer_ = std::make_unique<asio::steady_timer>(io_);
    monitor_timer_->expires_after(std::chrono::milliseconds(
        static_cast<std::int64_t>(1000.0 * cfg_.monitor.options.cycle_s)));
    monitor_timer_->async_wait([this](boost::system::error_code ec) {
        if (ec || shut_down_) return;
        start_monitor_cycle();
        schedule_monitor_cycle();
    });
}

// A cycle runs only when the instrument is free for it: calibrated, armed, not inhibited,
// no operation or fault, the focus axis trusted and at rest. Otherwise it is skipped (and
// monitor.get says why).
void Instrument::start_monitor_cycle() {
    const auto t = dev_->trigger->status();
    const auto z = dev_->stage->snapshot(Axis::z);
    std::string skip;
    const CalibrationRecord* good = last_good(history_);
    if (!good)
        skip = "no accepted calibration yet";
    else if (fault_)
        skip = "fault latched";
    else if (op_)
        skip = "an operation runs";
    else if (!t.armed)
        skip = "laser not armed";
    else if (t.inhibited)
        skip = "laser inhibited";
    else if (!z.trusted || z.moving || z.homing)
        skip = "focus axis untrusted or moving";
    if (!skip.empty()) {
        monitor_last_ = "cycle skipped: " + skip;
        return;
    }
    const double s_op = z.position_um.value_or(good->target_position_um);
    const double d = cfg_.monitor.dither_um;
    begin_operation("monitor", kNoSession);
    op_->positions_um = {s_op - d, s_op + d, s_op};  // ends back at the operating point
    op_->shots.assign(3, cfg_.monitor.shots_per_position);
    calibration_step();
}

void Instrument::monitor_fit() {
    // The dither cycle sits far from s0 (at the operating point): search around the
    // calibrated s0, as wide as the calibration's own default margin.
    model::FocusOptions options;
    options.search_min_um = last_good(history_)->s0_um - options.search_margin_um;
    options.search_max_um = last_good(history_)->s0_um + options.search_margin_um;
    fit_on_worker(options, [this](std::optional<model::FocusFit> fit, const std::string& error) {
        ++monitor_cycles_;
        if (!fit) {
            monitor_last_ = "cycle fit refused the data: " + error;
            finish_operation(rpc(proto::kInvalidParams, monitor_last_));
            return;
        }
        const double t =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count();
        const auto events = monitor_.update(*fit, t);
        monitor_last_ =
            fmt::format("cycle {}: s0 {:.2f} um +- {:.2f} um ({}), drift {:+.2f} um",
                        monitor_cycles_, fit->s0_um, fit->sigma_um, model::to_string(fit->verdict),
                        fit->s0_um - last_good(history_)->s0_um);
        spdlog::info("monitor {}", monitor_last_);
        for (const auto& e : events) {
            using K = model::MonitorEvent::Kind;
            const bool raised = e.kind == K::focus_drift_raised || e.kind == K::lateral_raised;
            json::object p;
            p["kind"] = model::to_string(e.kind);
            p["raised"] = raised;
            p["message"] = e.message;
            p["drift_um"] = e.drift_um;
            p["statistic"] = e.statistic;
            p["threshold"] = e.threshold;
            if (raised)
                spdlog::warn("monitor alarm {}: {}", model::to_string(e.kind), e.message);
            else
                spdlog::info("monitor alarm {}: {}", model::to_string(e.kind), e.message);
            monitor_events_.push_back(p);
            if (monitor_events_.size() > 100) monitor_events_.erase(monitor_events_.begin());
            emit("monitor.alarm", std::move(p));
        }
        json::object r;
        r["s0_um"] = fit->s0_um;
        r["sigma_um"] = fit->sigma_um;
        r["verdict"] = model::to_string(fit->verdict);
        finish_operation(std::move(r));
    });
}

proto::Result<json::object> Instrument::sim_control(const json::object& params) {
    if (!simulated_)
        return rpc(proto::kMethodNotFound, "sim.* methods exist only on simulated hardware");
    const auto* action = params.if_contains("action");
    if (!action || !action->is_string())
        return rpc(proto::kInvalidParams, "parameter 'action' (a string) is required");
    const std::string a(action->as_string());
    if (a == "status") {
        json::object r;
        if (dev_->sim_trigger) {
            r["pulses_emitted"] = dev_->sim_trigger->pulses_emitted();
            r["pulses_while_inhibited"] = dev_->sim_trigger->pulses_while_inhibited();
            r["pulses_above_max_rate"] = dev_->sim_trigger->pulses_above_max_rate();
            r["shortest_pulse_interval_s"] = dev_->sim_trigger->shortest_pulse_interval_s();
            r["max_rate_hz"] = dev_->sim_trigger->settings().max_rate_hz;
            r["inhibit_input"] = dev_->sim_trigger->inhibit_input();
            r["output_active"] = dev_->sim_trigger->output_active();
        }
        json::array mech;
        for (auto& [axis, m] : dev_->mechanisms) {
            json::object o;
            o["axis"] = drivers::to_string(axis);
            o["physical_um"] = m->physical_position_um();
            o["motor_um"] = m->motor_position_um();
            o["moves_started"] = m->moves_started();
            o["limit_hits"] = m->limit_hits();
            o["busy"] = m->state(false).busy;
            mech.push_back(std::move(o));
        }
        r["mechanisms"] = std::move(mech);
        return r;
    }
    if (a == "set_inhibit") {
        if (!dev_->sim_trigger) return rpc(proto::kInvalidParams, "no simulated trigger");
        const auto* v = params.if_contains("value");
        if (!v || !v->is_bool())
            return rpc(proto::kInvalidParams, "parameter 'value' (a boolean) is required");
        dev_->sim_trigger->set_inhibit(v->as_bool());
        return json::object{};
    }
    if (a == "stage_fault") {
        const auto* v = params.if_contains("fault");
        if (!v || !v->is_string() || dev_->mechanisms.empty())
            return rpc(proto::kInvalidParams,
                       "parameter 'fault' (stall, alarm, power-loss, lost-steps, broken, repair) "
                       "is required");
        const std::string f(v->as_string());
        auto& mech = dev_->mechanisms.front().second;
        if (f == "stall")
            mech->inject(drivers::sim::MechanismFault::stall);
        else if (f == "alarm")
            mech->inject(drivers::sim::MechanismFault::alarm, 0x42);
        else if (f == "power-loss")
            mech->inject(drivers::sim::MechanismFault::power_loss);
        else if (f == "broken")
            mech->inject(drivers::sim::MechanismFault::broken, 0x43);
        else if (f == "repair")
            mech->inject(drivers::sim::MechanismFault::repair);
        else if (f == "lost-steps") {
            const auto* um = params.if_contains("um");  // slip of the next move, default 50 um
            mech->inject(drivers::sim::MechanismFault::lost_steps,
                         um && um->is_number() ? um->to_number<double>() : 50.0);
        } else
            return rpc(proto::kInvalidParams, "unknown stage fault '" + f + "'");
        return json::object{};
    }
    if (a == "digitizer_fault") {
        // The simulated digitizer's faults: a crash (the link drops), acquisitions that
        // never finish (a stuck recorder), corrupt data for the next acquisitions.
        const auto* v = params.if_contains("fault");
        if (!v || !v->is_string() || !dev_->sim_digitizer)
            return rpc(proto::kInvalidParams,
                       "parameter 'fault' (disconnect, timeouts, corrupt, none) is required");
        const std::string f(v->as_string());
        if (f == "disconnect")
            dev_->sim_digitizer->inject_disconnect();
        else if (f == "timeouts")
            dev_->sim_digitizer->inject_timeouts(true);
        else if (f == "corrupt")
            dev_->sim_digitizer->inject_corrupt_data(1);
        else if (f == "none")
            dev_->sim_digitizer->clear_faults();  // the link is back, acquisitions finish
        else
            return rpc(proto::kInvalidParams, "unknown digitizer fault '" + f + "'");
        return json::object{};
    }
    if (a == "set_disk_delay") {
        // A slow disk: every state or profile write waits this long first (on the disk
        // thread), so that tests can prove that writes do not hold up the loop.
        const auto* v = params.if_contains("s");
        if (!v || !v->is_number() || v->to_number<double>() < 0.0 || v->to_number<double>() > 60.0)
            return rpc(proto::kInvalidParams, "parameter 's' (0 to 60 seconds) is required");
        disk_.inject(v->to_number<double>(), disk_.injected_full());
        return json::object{};
    }
    if (a == "set_disk_full") {
        // A full disk: every write fails with ENOSPC until this is set false again.
        const auto* v = params.if_contains("value");
        if (!v || !v->is_bool())
            return rpc(proto::kInvalidParams, "parameter 'value' (a boolean) is required");
        disk_.inject(disk_.injected_delay_s(), v->as_bool());
        return json::object{};
    }
    if (a == "stall_loop") {
        // Blocks the event loop on purpose, so that tests can prove that the watchdog
        // thread stops the laser and the stage when the loop stalls.
        const auto* v = params.if_contains("ms");
        if (!v || !v->is_number())
            return rpc(proto::kInvalidParams, "parameter 'ms' (a number) is required");
        std::this_thread::sleep_for(
            std::chrono::milliseconds(static_cast<std::int64_t>(v->to_number<double>())));
        return json::object{};
    }
    return rpc(proto::kInvalidParams,
               "unknown sim action '" + a +
                   "' (status, set_inhibit, stage_fault, digitizer_fault, set_disk_delay, "
                   "set_disk_full, stall_loop)");
}

}  // namespace lidar::daemon
