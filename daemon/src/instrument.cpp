// The instrument: its devices, the state machine, faults, status and the bookkeeping of
// operations (instrument.hpp). The operations themselves: instrument_stage.cpp (moves,
// homing, laser), instrument_acquire.cpp, instrument_calibrate.cpp, instrument_monitor.cpp.
#include <boost/asio/post.hpp>
#include <cmath>
#include <thread>

#include "instrument_internal.hpp"
#include "time_text.hpp"

namespace lidar::daemon {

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
    o["position_um"] = r.stage_position_um;
    o["operation"] = r.operation;
    const auto finite = [](double x) { return std::isfinite(x) ? json::value(x) : json::value(); };
    if (std::isfinite(r.lateral_offset_um)) {
        json::object l(o.storage());
        l["offset_um"] = r.lateral_offset_um;
        l["sigma_um"] = finite(r.lateral_sigma_um);
        l["upper_um"] = finite(r.lateral_upper_um);
        l["note"] =
            "from z scans: the size of the offset only, not its direction, and not a fiber "
            "decentre from a beam tilt";
        o["lateral"] = std::move(l);
    } else {
        o["lateral"] = nullptr;
    }
    if (r.alignment) {
        const AlignmentRecord& a = *r.alignment;
        json::object j(o.storage());
        j["actuator"] = a.actuator;
        j["verdict"] = a.verdict;
        j["reason"] = a.reason;
        j["limit_um"] = finite(a.limit_um);
        j["residual_um"] = finite(a.residual_um);
        j["residual_sigma_um"] = finite(a.residual_sigma_um);
        json::array rounds(o.storage());
        for (const AlignRound& x : a.rounds) {
            json::object ro(o.storage());
            ro["actuator_x_um"] = x.actuator_x;
            ro["actuator_y_um"] = x.actuator_y;
            ro["lateral_x_um"] = x.offset_x_um;
            ro["lateral_y_um"] = x.offset_y_um;
            ro["sigma_um"] = finite(x.sigma_um);
            ro["residual_um"] = x.residual_um;
            ro["s0_um"] = x.s0_um;
            ro["moved_x_um"] = finite(x.moved_x);
            ro["moved_y_um"] = finite(x.moved_y);
            rounds.push_back(std::move(ro));
        }
        j["rounds"] = std::move(rounds);
        j["capture_ranges_m"] = json::value_from(a.capture_ranges_m, o.storage());
        j["capture_before"] = json::value_from(a.capture_before, o.storage());
        j["capture_after"] = json::value_from(a.capture_after, o.storage());
        o["alignment"] = std::move(j);
    }
    return o;
}

std::string_view to_string(OperationKind k) noexcept {
    switch (k) {
        case OperationKind::move:
            return "move";
        case OperationKind::home:
            return "home";
        case OperationKind::acquire:
            return "acquire";
        case OperationKind::calibrate:
            return "calibrate";
        case OperationKind::monitor:
            return "monitor";
        case OperationKind::set_target:
            return "set_target";
        case OperationKind::align:
            return "align";
    }
    return "unknown";
}


Instrument::Instrument(const config::Config& config, asio::io_context& io, Emit emit,
                       StateStore& store)
    : cfg_(config),
      io_(io),
      emit_(std::move(emit)),
      store_(store),
      disk_(io),
      monitor_(config.monitor.options) {
    const drivers::Post post = [&io](drivers::Handler h) { asio::post(io, std::move(h)); };
    dev_ = std::make_unique<Devices>(build_devices(cfg_, post));

    dev_->trigger->set_listener([this](const drivers::TriggerEvent& e) {
        using K = drivers::TriggerEvent::Kind;
        if (e.kind == K::inhibit_asserted || e.kind == K::inhibit_cleared) {
            const bool inhibited = e.kind == K::inhibit_asserted;
            spdlog::warn("laser inhibit {}",
                         inhibited ? "asserted: pulse train stopped" : "cleared");
            json::object p;
            p["inhibited"] = inhibited;
            this->emit("laser.inhibit", std::move(p));
            if (inhibited && op_ && op_->kind != OperationKind::set_target && !op_->saving) {
                op_->cancelled = true;
                dev_->digitizer->cancel();
                finish_operation(
                    rpc(proto::kSafetyInterlock, "laser inhibit asserted during the " + op_->name()));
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
                                            "position lost during the " + op_->name() + " (" +
                                                s.untrusted_reason + ")"),
                        where);
        }
    });
}

Instrument::~Instrument() {
    shutdown();
    workers_.join();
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
    dev_->stage->open([finish](drivers::Status st) {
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
    if (profile_data_.timer) profile_data_.timer->cancel();
    if (status_data_.timer) status_data_.timer->cancel();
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
    // Every event but the data pushes themselves changes what status.get shows.
    if (method != "status.data" && method != "profile.data" && method != "focus.scan")
        status_changed();
    asio::post(io_, [this, m = std::string(method), p = std::move(params), origin]() mutable {
        emit_(m, std::move(p), origin);
    });
}

void Instrument::set_state_from_conditions(const std::string& reason) {
    const auto t = dev_->trigger->status();
    InstrumentState next = InstrumentState::idle;
    if (fault_)
        next = InstrumentState::fault;
    else if (op_ && (op_->kind == OperationKind::calibrate || op_->kind == OperationKind::set_target ||
                     op_->kind == OperationKind::align))
        next = InstrumentState::calibrating;
    else if (op_ && (op_->kind == OperationKind::acquire || op_->kind == OperationKind::monitor))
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
        // The message, not describe(): the fault's own describe() adds the category once.
        fault_ = drivers::make_error(error.code, where + ": " + error.message);
        spdlog::error("fault latched: {}", fault_->describe());
        emit("fault", error_json(*fault_));
    }
    if (op_ && !op_->saving) {
        op_->cancelled = true;
        finish_operation(rpc(proto::kFaultLatched, "fault: " + fault_->describe()));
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
    // Every device in error recovers (on its own thread); the fault stays latched until
    // every one has, and the first that does not gives the reply's reason.
    struct Pending {
        std::size_t left = 1;  // released below, once every recovery is under way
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
            spdlog::info("fault cleared: {}", fault_->describe());
            fault_.reset();
            set_state_from_conditions("fault cleared");
        }
        reply(state_now());
    };
    clearing_fault_ = true;
    for (auto& [where, device] : dev_->all()) {
        if (device->state() != drivers::DeviceState::error) continue;
        ++pending->left;
        device->recover([pending, finish, where = where](const drivers::Status& st) {
            if (!st && !pending->failed) {
                pending->failed = st.error();
                pending->where = where;
            }
            finish();
        });
    }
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
    s["simulated"] = dev_->simulated();
    s["time_scale"] = dev_->simulated() ? json::value(dev_->time_scale()) : json::value(nullptr);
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
        o["kind"] = to_string(op_->kind);
        o["fraction"] = op_->fraction;
        o["step"] = op_->step;
        o["remaining_s"] = op_->remaining_s;
        s["operation"] = std::move(o);
    } else if (!motions_.empty()) {
        // A move or homing (the first, when several axes move).
        const Motion& m = motions_.front();
        json::object o(5, sp);
        o["id"] = m.id;
        o["kind"] = to_string(m.kind);
        o["fraction"] = 0.0;
        o["step"] = m.kind == OperationKind::home
                        ? fmt::format("homing axis {}", drivers::to_string(m.axis))
                        : fmt::format("moving axis {} to {} um", drivers::to_string(m.axis),
                                      m.target_um);
        o["remaining_s"] = 0.0;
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
    for (const auto& [name, backend] : dev_->backends) backend->describe(s);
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

std::uint64_t Instrument::begin_operation(OperationKind kind, SessionId origin) {
    op_ = std::make_unique<Operation>();
    op_->id = next_operation_++;
    op_->kind = kind;
    op_->origin = origin;
    spdlog::info("operation {} ({}) started", op_->id, op_->name());
    set_state_from_conditions(op_->name() + " started");
    return op_->id;
}

void Instrument::progress(double fraction, std::string step, double remaining_s) {
    if (!op_) return;
    fraction = op_->progress_base + op_->progress_span * fraction;
    op_->fraction = fraction;
    op_->step = std::move(step);
    op_->remaining_s = remaining_s;
    json::object p;
    p["operation"] = op_->id;
    p["kind"] = to_string(op_->kind);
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
    p["kind"] = to_string(op->kind);
    p["ok"] = result.ok();
    if (result.ok()) {
        p["result"] = std::move(result.value());
        spdlog::info("operation {} ({}) done", op->id, op->name());
    } else {
        json::object e;
        e["code"] = result.error().code;
        e["message"] = result.error().message;
        if (result.error().data) e["data"] = *result.error().data;
        p["error"] = std::move(e);
        spdlog::warn("operation {} ({}) failed: {}", op->id, op->name(), result.error().message);
    }
    emit("operation.done", std::move(p), op->origin);
    set_state_from_conditions(op->name() + " ended");
}


// Why a new operation (home, acquisition, calibration, target move) cannot start now, if
// it cannot: a latched fault, a running operation or a moving axis.
std::optional<RpcError> Instrument::refuse_new_operation() const {
    if (fault_)
        return rpc(proto::kFaultLatched,
                   "fault latched: " + fault_->describe() + "; fault.clear first");
    if (op_)
        return rpc(proto::kBusy,
                   "a " + op_->name() + " runs (operation " + std::to_string(op_->id) + ")");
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

void Instrument::register_backend_methods(proto::MethodRegistry& registry) {
    for (auto& [name, backend] : dev_->backends) {
        drivers::HostFaults host;
        host.set_disk_delay = [this](double s) { disk_.inject(s, disk_.injected_full()); };
        host.set_disk_full = [this](bool full) { disk_.inject(disk_.injected_delay_s(), full); };
        host.stall_loop = [](std::chrono::milliseconds ms) { std::this_thread::sleep_for(ms); };
        backend->register_methods(registry, std::move(host));
    }
}

}  // namespace lidar::daemon
