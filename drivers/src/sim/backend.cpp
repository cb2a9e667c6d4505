// The simulated instrument (backend.hpp): building its devices and its control API.
#include "backend.hpp"

#include <boost/json/array.hpp>
#include <lidar/proto/error_codes.hpp>
#include <lidar/proto/registry.hpp>

namespace lidar::drivers::sim {

namespace json = boost::json;
using proto::RpcError;

namespace {

RpcError invalid(std::string message) {
    return RpcError{proto::kInvalidParams, std::move(message), {}};
}

}  // namespace

std::unique_ptr<AxisController> SimBackend::make_axis(Axis axis, const SimAxisSettings& mechanism,
                                                      SimAxisControllerSettings link) {
    auto mech = std::make_shared<SimStageMechanism>(mechanism, clock_);
    link.name = std::string(to_string(axis));
    mechanisms_.emplace_back(axis, mech);
    return std::make_unique<SimAxisController>(std::move(mech), std::move(link));
}

std::unique_ptr<LaserTrigger> SimBackend::make_trigger(SimTriggerSettings settings,
                                                       const Post& post) {
    auto t = std::make_unique<SimTrigger>(std::move(settings), post, clock_);
    trigger_ = t.get();
    return t;
}

std::unique_ptr<Digitizer> SimBackend::make_digitizer(SimDigitizerSettings settings,
                                                      const Post& post) {
    settings.truth = s_.truth;
    // The carriage's physical position, as the fiber sees it.
    std::shared_ptr<SimStageMechanism> z, x, y, tip, tilt;
    for (auto& [axis, m] : mechanisms_) {
        if (axis == Axis::z) z = m;
        if (axis == Axis::x) x = m;
        if (axis == Axis::y) y = m;
        if (axis == Axis::tip) tip = m;
        if (axis == Axis::tilt) tilt = m;
    }
    if (z) {
        settings.position = [z, x, y, tip, tilt] {
            const auto at = [](const std::shared_ptr<SimStageMechanism>& m) {
                return m ? m->physical_position_um() : 0.0;
            };
            return FiberPosition{z->physical_position_um(), at(x), at(y), at(tip), at(tilt)};
        };
    }
    if (trigger_ != nullptr) settings.pulse_counter = trigger_->pulse_counter();
    auto d = std::make_unique<SimDigitizer>(std::move(settings), post, clock_);
    digitizer_ = d.get();
    return d;
}

void SimBackend::register_methods(proto::MethodRegistry& registry, HostFaults host) {
    host_ = std::move(host);
    // Each action reads its own further parameters (proto/API.md's table); control() checks
    // that the ones it needs are there.
    namespace param = proto::param;
    registry.add(
        {.name = "sim.control",
         .summary = "inject a fault into, or observe, the simulated hardware",
         .params = {param::choice("action",
                                  {"status", "set_inhibit", "stage_fault", "digitizer_fault",
                                   "set_disk_delay", "set_disk_full", "stall_loop"},
                                  param::required),
                    param::boolean("value"), param::string("fault"),
                    param::number_in("slip_um", -1e4, 1e4), param::string("axis"),
                    param::number_in("delay_s", 0.0, 60.0),
                    param::number_in("duration_ms", 0.0, 60000.0)}},
        proto::at_once([this](const json::object& params, const proto::CallContext& /*ctx*/) {
            return control(params);
        }));
}

void SimBackend::describe(json::object& status) const {
    // The simulator's hidden truth, shown so that a dry run can be judged.
    json::object truth(5, status.storage());
    truth["s0_um"] = s_.truth.s0_um;
    truth["fiber_dx_um"] = s_.truth.fiber_dx_m * 1e6;
    truth["fiber_dy_um"] = s_.truth.fiber_dy_m * 1e6;
    truth["tilt_x_rad"] = s_.truth.tilt_x_rad;
    truth["tilt_y_rad"] = s_.truth.tilt_y_rad;
    status["sim_truth"] = std::move(truth);
}

proto::Result<json::object> SimBackend::control(const json::object& params) {
    const auto* action = params.if_contains("action");
    if (!action || !action->is_string()) return invalid("parameter 'action' (a string) is required");
    const std::string a(action->as_string());
    if (a == "status") return status();
    if (a == "set_inhibit") {
        if (trigger_ == nullptr) return invalid("no simulated trigger");
        const auto* v = params.if_contains("value");
        if (!v || !v->is_bool()) return invalid("parameter 'value' (a boolean) is required");
        trigger_->set_inhibit(v->as_bool());
        return json::object{};
    }
    if (a == "stage_fault") return stage_fault(params);
    if (a == "digitizer_fault") return digitizer_fault(params);
    if (a == "set_disk_delay" || a == "set_disk_full" || a == "stall_loop")
        return host_fault(a, params);
    return invalid("unknown sim action '" + a +
                   "' (status, set_inhibit, stage_fault, digitizer_fault, set_disk_delay, "
                   "set_disk_full, stall_loop)");
}

proto::Result<json::object> SimBackend::status() const {
    json::object r;
    if (trigger_ != nullptr) {
        r["pulses_emitted"] = trigger_->pulses_emitted();
        r["pulses_while_inhibited"] = trigger_->pulses_while_inhibited();
        r["pulses_above_max_rate"] = trigger_->pulses_above_max_rate();
        r["shortest_pulse_interval_s"] = trigger_->shortest_pulse_interval_s();
        r["max_rate_hz"] = trigger_->settings().max_rate_hz;
        r["inhibit_input"] = trigger_->inhibit_input();
        r["output_active"] = trigger_->output_active();
    }
    json::array mech;
    for (const auto& [axis, m] : mechanisms_) {
        json::object o;
        o["axis"] = to_string(axis);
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

proto::Result<json::object> SimBackend::stage_fault(const json::object& params) {
    const auto* v = params.if_contains("fault");
    if (!v || !v->is_string() || mechanisms_.empty())
        return invalid(
            "parameter 'fault' (stall, alarm, power-loss, lost-steps, broken, repair) is "
            "required");
    const std::string f(v->as_string());
    // The first axis (z) unless `axis` names another.
    std::shared_ptr<SimStageMechanism> mech = mechanisms_.front().second;
    if (const auto* a = params.if_contains("axis"); a && a->is_string()) {
        mech = nullptr;
        for (const auto& [axis, m] : mechanisms_) {
            if (to_string(axis) == a->as_string()) mech = m;
        }
        if (!mech)
            return invalid("parameter 'axis': no simulated axis '" + std::string(a->as_string()) +
                           "'");
    }
    if (f == "stall") {
        mech->inject(MechanismFault::stall);
    } else if (f == "alarm") {
        mech->inject(MechanismFault::alarm, 0x42);
    } else if (f == "power-loss") {
        mech->inject(MechanismFault::power_loss);
    } else if (f == "broken") {
        mech->inject(MechanismFault::broken, 0x43);
    } else if (f == "repair") {
        mech->inject(MechanismFault::repair);
    } else if (f == "lost-steps") {
        const auto* um = params.if_contains("slip_um");  // of the next move, default 50 um
        mech->inject(MechanismFault::lost_steps,
                     um && um->is_number() ? um->to_number<double>() : 50.0);
    } else {
        return invalid("unknown stage fault '" + f + "'");
    }
    return json::object{};
}

proto::Result<json::object> SimBackend::digitizer_fault(const json::object& params) {
    // A crash (the link drops), acquisitions that never finish (a stuck recorder), corrupt
    // data for the next acquisitions.
    const auto* v = params.if_contains("fault");
    if (!v || !v->is_string() || digitizer_ == nullptr)
        return invalid("parameter 'fault' (disconnect, timeouts, corrupt, none) is required");
    const std::string f(v->as_string());
    if (f == "disconnect") {
        digitizer_->inject_disconnect();
    } else if (f == "timeouts") {
        digitizer_->inject_timeouts(true);
    } else if (f == "corrupt") {
        digitizer_->inject_corrupt_data(1);
    } else if (f == "none") {
        digitizer_->clear_faults();  // the link is back, acquisitions finish
    } else {
        return invalid("unknown digitizer fault '" + f + "'");
    }
    return json::object{};
}

proto::Result<json::object> SimBackend::host_fault(const std::string& action,
                                                   const json::object& params) {
    if (action == "set_disk_delay") {
        // A slow disk: every state or profile write waits this long first (on the disk
        // thread), so that tests can prove that writes do not hold up the loop.
        const auto* v = params.if_contains("delay_s");
        if (!v || !v->is_number() || v->to_number<double>() < 0.0 || v->to_number<double>() > 60.0)
            return invalid("parameter 'delay_s' (0 to 60 seconds) is required");
        if (host_.set_disk_delay) host_.set_disk_delay(v->to_number<double>());
    } else if (action == "set_disk_full") {
        // A full disk: every write fails with ENOSPC until this is set false again.
        const auto* v = params.if_contains("value");
        if (!v || !v->is_bool()) return invalid("parameter 'value' (a boolean) is required");
        if (host_.set_disk_full) host_.set_disk_full(v->as_bool());
    } else {
        // Blocks the event loop on purpose, so that tests can prove that the watchdog
        // thread stops the laser and the stage when the loop stalls.
        const auto* v = params.if_contains("duration_ms");
        if (!v || !v->is_number()) return invalid("parameter 'duration_ms' (a number) is required");
        if (host_.stall_loop)
            host_.stall_loop(
                std::chrono::milliseconds(static_cast<std::int64_t>(v->to_number<double>())));
    }
    return json::object{};
}

}  // namespace lidar::drivers::sim
