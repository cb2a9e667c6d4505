// The instrument's motion and laser methods, and cancelling operations (instrument.hpp).
#include "instrument_internal.hpp"
#include "time_text.hpp"

namespace lidar::daemon {

proto::Result<json::object> Instrument::stage_move(const std::string& axis_name, double value_um,
                                                   bool relative, SessionId origin) {
    const auto axis = parse_axis(axis_name);
    if (!axis || !dev_->stage->has_axis(*axis))
        return rpc(proto::kInvalidParams,
                   "parameter 'axis': no axis '" + axis_name + "' on this stage");
    if (fault_)
        return rpc(proto::kFaultLatched,
                   "fault latched: " + fault_->describe() + "; fault.clear first");
    if (op_)
        return rpc(proto::kBusy,
                   "a " + op_->name() + " runs (operation " + std::to_string(op_->id) + ")");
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
    const std::uint64_t id = begin_motion(*axis, OperationKind::move, target_um, origin);
    auto done = [this, id](const drivers::MoveDone& d) { finish_motion(id, d); };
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
    const std::uint64_t id = begin_motion(*axis, OperationKind::home, 0.0, origin);
    dev_->stage->home(*axis, [this, id, axis_name](const drivers::MoveDone& d) {
        finish_motion(id, d);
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

std::uint64_t Instrument::begin_motion(Axis axis, OperationKind kind, double target_um,
                                       SessionId origin) {
    const std::uint64_t id = next_operation_++;
    motions_.push_back(Motion{id, kind, axis, target_um, origin});
    status_changed();
    spdlog::info("operation {} ({} axis {}) started", id, to_string(kind),
                 drivers::to_string(axis));
    return id;
}

// The one completion of a move or homing: stage.move_done.
void Instrument::finish_motion(std::uint64_t id, const drivers::MoveDone& d) {
    SessionId origin = kNoSession;
    for (auto it = motions_.begin(); it != motions_.end(); ++it) {
        if (it->id != id) continue;
        origin = it->origin;
        motions_.erase(it);
        break;
    }
    json::object p;
    p["operation"] = id;
    p["axis"] = drivers::to_string(d.axis);
    p["kind"] = d.kind == drivers::MotionKind::home ? "home" : "move";
    p["target_position_um"] = d.target_um;
    p["position_um"] = optional_number(d.position_um);
    p["ok"] = d.result.ok();
    p["error"] = d.result.ok() ? json::value(nullptr) : json::value(error_json(d.result.error()));
    p["null_move"] = d.kind == drivers::MotionKind::home ? false : d.null_move;
    emit("stage.move_done", std::move(p), origin);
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
    if (op_ && (op_->kind == OperationKind::calibrate || op_->kind == OperationKind::set_target ||
                op_->kind == OperationKind::align)) {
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
            rpc(proto::kFaultLatched, "fault latched: " + fault_->describe() + "; fault.clear first"));
        return;
    }
    if (op_) {
        reply(rpc(proto::kBusy, "a " + op_->name() + " runs (operation " + std::to_string(op_->id) +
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


proto::Result<json::object> Instrument::laser_arm() {
    if (fault_)
        return rpc(proto::kFaultLatched,
                   "fault latched: " + fault_->describe() + "; fault.clear first");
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
        finish_operation(rpc(proto::kSafetyInterlock, "laser disarmed during the " + op_->name()));
    }
    set_state_from_conditions("laser disarmed");
    return laser_json(dev_->trigger->status());
}

proto::Result<json::object> Instrument::laser_start(std::optional<double> rate_hz) {
    if (op_) return rpc(proto::kBusy, "a " + op_->name() + " runs: it controls the pulse train");
    if (fault_)
        return rpc(proto::kFaultLatched,
                   "fault latched: " + fault_->describe() + "; fault.clear first");
    if (Status st = dev_->trigger->start(rate_hz.value_or(cfg_.acquisition.rate_hz)); !st)
        return trigger_rpc(st.error());
    set_state_from_conditions("pulse train started");
    return laser_json(dev_->trigger->status());
}

proto::Result<json::object> Instrument::laser_stop() {
    if (op_) return rpc(proto::kBusy, "a " + op_->name() + " runs: focus.cancel it, or laser.disarm");
    dev_->trigger->stop();
    set_state_from_conditions("pulse train stopped");
    return laser_json(dev_->trigger->status());
}

proto::Result<json::object> Instrument::cancel(std::optional<std::int64_t> operation) {
    json::object r;
    r["cancelled"] = false;
    if (op_ && (!operation || static_cast<std::uint64_t>(*operation) == op_->id)) {
        if (op_->saving) return r;  // too late: its record is being saved
        op_->cancelled = true;
        dev_->digitizer->cancel();
        dev_->stage->halt_all();
        r["cancelled"] = true;
        return r;
    }
    // Moves and homing: halting the axis ends the operation cancelled (stage.move_done).
    bool any = false;
    for (const Motion& m : motions_) {
        if (operation && static_cast<std::uint64_t>(*operation) != m.id) continue;
        dev_->stage->halt(m.axis);
        any = true;
    }
    r["cancelled"] = any;
    return r;
}

}  // namespace lidar::daemon
