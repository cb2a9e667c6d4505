// The methods of lidar-focusd, bound to the server and the instrument (see methods.hpp). One
// add() per method, in the order of API.md's "Methods": its declaration (access, completion,
// summary, parameters) and the call that does its work. The registry has checked the params
// against the declaration before a handler runs, so handlers read them through proto::Args
// and check only what depends on more than one parameter or on the instrument.
#include "methods.hpp"

#include <boost/json.hpp>
#include <cstdint>
#include <lidar/core/version.hpp>
#include <lidar/proto/methods.hpp>
#include <lidar/proto/params.hpp>
#include <limits>
#include <optional>
#include <string>
#include <vector>


namespace lidar::daemon {

namespace {

namespace json = boost::json;
namespace param = proto::param;
using proto::Access;
using proto::Args;
using proto::CallContext;
using proto::Completion;
using proto::MethodRegistry;

constexpr std::int64_t kMaxShots = 10'000'000;

// The focus target modes, as the model spells them (one table: model::kTargetModes).
std::vector<std::string> target_names() {
    std::vector<std::string> names;
    for (const model::TargetMode m : model::kTargetModes) names.emplace_back(model::to_string(m));
    return names;
}

// A name that target_names() lists, as the registry has checked.
model::TargetMode parse_target(const std::string& s) {
    return model::parse_target_mode(s).value_or(model::TargetMode::infinity);
}

// The stage axis a method acts on: "z" unless given.
std::string axis_of(const Args& a) {
    return a.string("axis").value_or("z");
}

void add_version_and_session(MethodRegistry& r, ApiServer& server) {
    r.add({.name = "version.get",
           .access = Access::read_only,
           .summary = "daemon version, git commit and API version"},
          proto::at_once([](const json::object&, const CallContext&) {
              json::object o;
              o["version"] = package_version();
              o["commit"] = git_commit();
              o["api"] = proto::kApiVersion;
              return o;
          }));
    r.add({.name = "session.authenticate",
           .access = Access::read_only,
           .summary = "give a TCP session the operator role with the operator token",
           .params = {param::string("token", param::required)}},
          [&server](const json::object& p, const CallContext& c, proto::Reply reply) {
              server.authenticate(c.session, Args(p).string("token").value(), std::move(reply));
          });
}

void add_status_and_stage(MethodRegistry& r, Instrument& in) {
    r.add({.name = "status.get",
           .access = Access::read_only,
           .summary = "instrument state, devices, running operation, last calibration"},
          proto::at_once(
              [&in](const json::object&, const CallContext& c) { return in.status(c.scratch); }));
    r.add({.name = "stage.move",
           .completion = Completion::move_done,
           .summary = "move an axis to an absolute position",
           .params = {param::string("axis"), param::number("position_um", param::required)}},
          proto::at_once([&in](const json::object& p, const CallContext& c) {
              const Args a(p);
              return in.stage_move(axis_of(a), a.number("position_um").value(), false, c.session);
          }));
    r.add({.name = "stage.move_relative",
           .completion = Completion::move_done,
           .summary = "move an axis by a distance",
           .params = {param::string("axis"), param::number("distance_um", param::required)}},
          proto::at_once([&in](const json::object& p, const CallContext& c) {
              const Args a(p);
              return in.stage_move(axis_of(a), a.number("distance_um").value(), true, c.session);
          }));
    r.add({.name = "stage.halt",
           .summary = "stop one axis, or all axes, at once",
           .params = {param::string("axis")}},
          proto::at_once([&in](const json::object& p, const CallContext&) {
              return in.stage_halt(Args(p).string("axis"));
          }));
    r.add({.name = "stage.home",
           .completion = Completion::move_done,
           .summary = "run an axis's homing sequence; its position becomes trusted",
           .params = {param::string("axis")}},
          proto::at_once([&in](const json::object& p, const CallContext& c) {
              return in.stage_home(axis_of(Args(p)), c.session);
          }));
    r.add({.name = "stage.sync",
           .summary = "declare an axis's position (or confirm the reported one) trusted",
           .params = {param::string("axis"), param::number("position_um")}},
          [&in](const json::object& p, const CallContext&, proto::Reply reply) {
              const Args a(p);
              in.stage_sync(axis_of(a), a.number("position_um"), std::move(reply));
          });
}

void add_laser_and_acquisition(MethodRegistry& r, Instrument& in) {
    r.add(
        {.name = "laser.arm", .summary = "arm the laser trigger"},
        proto::at_once([&in](const json::object&, const CallContext&) { return in.laser_arm(); }));
    r.add({.name = "laser.disarm", .summary = "stop any pulse train and disarm the trigger"},
          proto::at_once(
              [&in](const json::object&, const CallContext&) { return in.laser_disarm(); }));
    // rate_hz's range is the configured trigger's: the instrument checks it.
    r.add({.name = "laser.start",
           .summary = "start the pulse train of an armed trigger",
           .params = {param::number("rate_hz")}},
          proto::at_once([&in](const json::object& p, const CallContext&) {
              return in.laser_start(Args(p).number("rate_hz"));
          }));
    r.add(
        {.name = "laser.stop", .summary = "stop the pulse train; stay armed"},
        proto::at_once([&in](const json::object&, const CallContext&) { return in.laser_stop(); }));
    r.add({.name = "acquire.profile",
           .completion = Completion::operation_done,
           .summary = "fire and accumulate one range-binned profile at the current position",
           .params = {param::integer("shots", 1, kMaxShots), param::boolean("record"),
                      param::boolean("dark")}},
          proto::at_once([&in](const json::object& p, const CallContext& c) {
              const Args a(p);
              std::optional<std::uint32_t> shots;
              if (auto n = a.integer("shots")) shots = static_cast<std::uint32_t>(*n);
              return in.acquire(shots, a.boolean("record"), a.boolean("dark").value_or(false),
                                c.session);
          }));
}

void add_focus_and_model(MethodRegistry& r, Instrument& in) {
    r.add(
        {.name = "focus.calibrate",
         .completion = Completion::operation_done,
         .summary = "scan the focus, fit the infinity focus s0, move to the chosen target",
         .params = {param::numbers("positions_um"),
                    param::integer("shots_per_position", 1, kMaxShots),
                    param::choice("target", target_names()), param::number("target_q_um")}},
        proto::at_once([&in](const json::object& p,
                             const CallContext& c) -> proto::Result<json::object> {
            const Args a(p);
            Instrument::CalibrateRequest req;
            req.positions_um = a.numbers("positions_um");
            if (req.positions_um && req.positions_um->size() < 2)
                return proto::invalid_params("parameter 'positions_um' needs at least 2 positions");
            if (auto n = a.integer("shots_per_position"))
                req.shots_per_position = static_cast<std::uint32_t>(*n);
            if (auto t = a.string("target")) req.target = parse_target(*t);
            req.target_q_um = a.number("target_q_um");
            return in.calibrate(req, c.session);
        }));
    r.add({.name = "focus.align",
           .completion = Completion::operation_done,
           .summary = "centre the receiver laterally (lateral scans, centring moves, focus "
                      "calibrations) until the offset is within the limit",
           .params = {param::integer("max_rounds", 1, 20), param::number("limit_um")}},
          proto::at_once([&in](const json::object& p,
                               const CallContext& c) -> proto::Result<json::object> {
              const Args a(p);
              Instrument::AlignRequest req;
              if (auto n = a.integer("max_rounds")) req.max_rounds = static_cast<std::uint32_t>(*n);
              req.limit_um = a.number("limit_um");
              if (req.limit_um && !(*req.limit_um > 0.0 && *req.limit_um <= 1e4))
                  return proto::invalid_params("parameter 'limit_um' must be in (0, 1e4] um");
              return in.align(req, c.session);
          }));
    r.add({.name = "focus.cancel",
           .summary = "cancel the running operation",
           .params = {param::integer("operation", 1, std::numeric_limits<std::int64_t>::max())}},
          proto::at_once([&in](const json::object& p, const CallContext&) {
              return in.cancel(Args(p).integer("operation"));
          }));
    r.add({.name = "focus.set_target",
           .completion = Completion::operation_done,
           .summary = "move to another focus target using the last calibration",
           .params = {param::choice("target", target_names(), param::required),
                      param::number("target_q_um")}},
          proto::at_once([&in](const json::object& p, const CallContext& c) {
              const Args a(p);
              return in.set_target(parse_target(a.string("target").value()),
                                   a.number("target_q_um"), c.session);
          }));
    r.add({.name = "focus.history",
           .access = Access::read_only,
           .summary = "past calibrations, newest first",
           .params = {param::integer("limit", 1, 1000)}},
          proto::at_once([&in](const json::object& p, const CallContext&) {
              return in.history(static_cast<std::size_t>(Args(p).integer("limit").value_or(20)));
          }));
    r.add({.name = "monitor.get",
           .access = Access::read_only,
           .summary = "state of the misalignment monitor and its recent events"},
          proto::at_once([&in](const json::object&, const CallContext&) { return in.monitor(); }));
    r.add({.name = "profile.latest",
           .access = Access::read_only,
           .summary = "the last profile acquired, every channel, with its background",
           .params = {param::integer("max_points", 16,
                                     static_cast<std::int64_t>(Instrument::max_view_points))}},
          proto::at_once([&in](const json::object& p, const CallContext&) {
              return in.latest_profile(
                  static_cast<std::size_t>(Args(p).integer("max_points").value_or(4096)));
          }));
    r.add({.name = "focus.last_scan",
           .access = Access::read_only,
           .summary = "the last calibration's profiles beside the fitted model",
           .params = {param::integer("max_points", 16,
                                     static_cast<std::int64_t>(Instrument::max_view_points))}},
          proto::at_once([&in](const json::object& p, const CallContext&) {
              return in.last_scan(
                  static_cast<std::size_t>(Args(p).integer("max_points").value_or(4096)));
          }));
    // At most Instrument::max_efficiency_altitudes altitudes, each > 0: the instrument checks.
    r.add({.name = "model.efficiency",
           .access = Access::read_only,
           .summary = "capture efficiency eta(z) of the configured receiver at a fiber offset",
           .params = {param::numbers("z_m", param::required), param::number("q_um")}},
          [&in](const json::object& p, const CallContext&, proto::Reply reply) {
              const Args a(p);
              in.efficiency(a.numbers("z_m").value(), a.number("q_um"), std::move(reply));
          });
}

void add_events_fault_and_config(MethodRegistry& r, ApiServer& server, Instrument& in,
                                 const config::Config& cfg) {
    r.add({.name = "events.subscribe",
           .access = Access::read_only,
           .summary = "choose the notifications this session receives",
           .params = {param::strings("events")}},
          proto::at_once([&server](const json::object& p, const CallContext& c) {
              return server.subscribe(c.session, Args(p).strings("events"));
          }));
    r.add({.name = "fault.clear", .summary = "leave the fault state once its cause is gone"},
          [&in](const json::object&, const CallContext&, proto::Reply reply) {
              in.clear_fault(std::move(reply));
          });
    r.add({.name = "config.get",
           .access = Access::read_only,
           .summary = "the configuration the daemon runs with"},
          proto::at_once([&cfg](const json::object&, const CallContext&) {
              json::object o;
              o["source"] = cfg.source;
              o["toml"] = cfg.effective_toml;
              return o;
          }));
}

}  // namespace

void register_methods(MethodRegistry& registry, ApiServer& server, Instrument& instrument,
                      const config::Config& config) {
    add_version_and_session(registry, server);
    add_status_and_stage(registry, instrument);
    add_laser_and_acquisition(registry, instrument);
    add_focus_and_model(registry, instrument);
    add_events_fault_and_config(registry, server, instrument, config);
    // The back-ends' own methods (a simulator's sim.control), none on real hardware.
    instrument.register_backend_methods(registry);
}

}  // namespace lidar::daemon
