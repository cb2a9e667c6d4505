// size-exception: the command table with the printers of its results; the printers move to
// a file of their own with the option renames still pending in docs/GLOSSARY.md.
// lidarctl's commands (app.hpp): the command table (commands.hpp), the parameters each
// command sends, how long operations are awaited and how results are printed.
#include "app.hpp"

#include <unistd.h>

#include <algorithm>
#include <array>
#include <boost/json.hpp>
#include <cmath>
#include <fstream>
#include <lidar/proto/message.hpp>
#include <lidar/proto/methods.hpp>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <lidar/core/version.hpp>

#include "commands.hpp"
#include "connection.hpp"
#include "errors.hpp"
#include "fleet.hpp"
#include "options.hpp"
#include "progress.hpp"

namespace lidar::ctl {
namespace {

namespace json = boost::json;

constexpr double kDefaultTimeoutS = 10.0;

// ----------------------------------------------------------------------------------------
// Formatting of JSON values for people.

std::string fixed(double value, int decimals) {
    std::array<char, 64> buf{};
    std::snprintf(buf.data(), buf.size(), "%.*f", decimals, value);
    return buf.data();
}

const json::value& member(const json::value& v, std::string_view key) {
    static const json::value null_value;
    if (!v.is_object()) return null_value;
    const json::value* m = v.get_object().if_contains(key);
    return m != nullptr ? *m : null_value;
}

/// A number with `decimals` digits, "-" for null or absent, the JSON text otherwise.
std::string num(const json::value& v, int decimals) {
    if (v.is_number()) return fixed(v.to_number<double>(), decimals);
    if (v.is_null()) return "-";
    return proto::to_json(v);
}

std::string text(const json::value& v) {
    if (v.is_string()) return std::string(v.get_string());
    if (v.is_null()) return "-";
    return proto::to_json(v);
}

bool truthy(const json::value& v) {
    return v.is_bool() && v.get_bool();
}

std::string yes_no(const json::value& v) {
    return truthy(v) ? "yes" : "no";
}

/// An error object {"message","category","code"} as "message (category code)".
std::string error_text(const json::value& e) {
    if (!e.is_object()) return text(e);
    std::string s = text(member(e, "message"));
    if (member(e, "category").is_string()) {
        s += " (" + text(member(e, "category")) + " " + text(member(e, "code")) + ")";
    }
    return s;
}

void print_line(std::FILE* out, const std::string& line) {
    std::fprintf(out, "%s\n", line.c_str());
}

std::string laser_text(const json::value& laser) {
    std::string s = truthy(member(laser, "armed")) ? "armed" : "disarmed";
    if (truthy(member(laser, "firing"))) {
        s += ", firing at " + num(member(laser, "rate_hz"), 1) + " Hz";
    } else {
        s += ", not firing (rate " + num(member(laser, "rate_hz"), 1) + " Hz)";
    }
    s += ", " + num(member(laser, "pulses"), 0) + " pulses";
    if (truthy(member(laser, "inhibited"))) s += ", INHIBITED";
    return s;
}

void print_calibration(std::FILE* out, const json::value& c) {
    print_line(out, "s0:         " + num(member(c, "s0_um"), 3) + " um (infinity focus)");
    print_line(out, "sigma:      " + num(member(c, "sigma_um"), 3) + " um");
    print_line(out, "verdict:    " + text(member(c, "verdict")) +
                        (truthy(member(c, "ok")) ? "" : " (not accepted)"));
    print_line(out, "chi2/dof:   " + num(member(c, "chi2_per_dof"), 3));
    std::string target = "target:     " + text(member(c, "target"));
    if (!member(c, "target_q_um").is_null())
        target += ", q = " + num(member(c, "target_q_um"), 3) + " um";
    target += " -> stage at " + num(member(c, "target_position_um"), 3) + " um";
    print_line(out, target);
    const json::value& positions = member(c, "positions_um");
    const std::size_t n = positions.is_array() ? positions.get_array().size() : 0;
    print_line(out, "scan:       " + std::to_string(n) + " positions x " +
                        num(member(c, "shots_per_position"), 0) + " shots, " +
                        num(member(c, "duration_s"), 1) + " s, at " + text(member(c, "time")));
    const json::value& lateral = member(c, "lateral");
    if (lateral.is_object()) {
        print_line(out, "lateral:    |offset| " + num(member(lateral, "offset_um"), 1) + " +- " +
                            num(member(lateral, "sigma_um"), 1) + " um (95 % below " +
                            num(member(lateral, "upper_um"), 1) + " um; " +
                            text(member(lateral, "note")) + ")");
    }
}

// The alignment part of a focus.align result (API.md).
void print_alignment(std::FILE* out, const json::value& r) {
    const json::value& a = member(r, "alignment");
    print_line(out, "alignment:  " + text(member(a, "verdict")) + " (" + text(member(a, "reason")) +
                        "), actuator " + text(member(a, "actuator")));
    print_line(out, "residual:   " + num(member(a, "residual_um"), 1) + " +- " +
                        num(member(a, "residual_sigma_um"), 1) + " um (limit " +
                        num(member(a, "limit_um"), 1) + " um)");
    const json::value& rounds = member(a, "rounds");
    if (rounds.is_array()) {
        std::size_t i = 0;
        for (const json::value& x : rounds.get_array()) {
            std::string line = "scan " + std::to_string(++i) + ":     offset (" +
                               num(member(x, "lateral_x_um"), 1) + ", " +
                               num(member(x, "lateral_y_um"), 1) + ") um, |e| " +
                               num(member(x, "residual_um"), 1) + " +- " +
                               num(member(x, "sigma_um"), 1) + " um at (" +
                               num(member(x, "actuator_x_um"), 1) + ", " +
                               num(member(x, "actuator_y_um"), 1) + ")";
            if (!member(x, "moved_x_um").is_null()) {
                line += " -> moved to (" + num(member(x, "moved_x_um"), 1) + ", " +
                        num(member(x, "moved_y_um"), 1) + ")";
            }
            print_line(out, line);
        }
    }
    const json::value& ranges = member(a, "capture_ranges_m");
    const json::value& before = member(a, "capture_before");
    const json::value& after = member(a, "capture_after");
    if (ranges.is_array() && before.is_array() && after.is_array() &&
        before.get_array().size() == ranges.get_array().size() &&
        after.get_array().size() == ranges.get_array().size()) {
        for (std::size_t i = 0; i < ranges.get_array().size(); ++i) {
            print_line(out, "capture at " + num(ranges.get_array()[i], 0) + " m: " +
                                num(before.get_array()[i], 3) + " -> " +
                                num(after.get_array()[i], 3));
        }
    }
}

void print_status(std::FILE* out, const json::value& s) {
    print_line(out, "state:        " + text(member(s, "state")));
    const json::value& fault = member(s, "fault");
    print_line(out, "fault:        " + (fault.is_null() ? std::string("none") : error_text(fault)));
    std::string simulated = yes_no(member(s, "simulated"));
    if (member(s, "time_scale").is_number()) {
        simulated += " (time scale " + num(member(s, "time_scale"), 1) + "x)";
    }
    print_line(out, "simulated:    " + simulated);
    const json::value& axes = member(member(s, "stage"), "axes");
    if (axes.is_array()) {
        for (const json::value& a : axes.get_array()) {
            std::string line = "stage " + text(member(a, "axis")) + ":      " +
                               num(member(a, "position_um"), 3) + " um, " +
                               (truthy(member(a, "trusted")) ? "trusted" : "untrusted");
            if (!truthy(member(a, "trusted")) && member(a, "untrusted_reason").is_string() &&
                !member(a, "untrusted_reason").get_string().empty()) {
                line += " (" + text(member(a, "untrusted_reason")) + ")";
            }
            if (truthy(member(a, "moving"))) line += ", moving";
            if (truthy(member(a, "homing"))) line += ", homing";
            line += ", " + text(member(a, "state"));
            if (!member(a, "fault").is_null()) line += ", fault: " + text(member(a, "fault"));
            print_line(out, line);
        }
    }
    print_line(out, "laser:        " + laser_text(member(s, "laser")));
    const json::value& d = member(s, "digitizer");
    print_line(out, "digitizer:    " + text(member(d, "state")) + ", " +
                        num(member(d, "profiles"), 0) + " profiles" +
                        (truthy(member(d, "acquiring")) ? ", acquiring" : ""));
    const json::value& op = member(s, "operation");
    if (op.is_null()) {
        print_line(out, "operation:    none");
    } else {
        std::string line = "operation:    " + text(member(op, "id")) + " " +
                           text(member(op, "kind")) + ", " +
                           fixed(100.0 * (member(op, "fraction").is_number()
                                              ? member(op, "fraction").to_number<double>()
                                              : 0.0),
                                 0) +
                           "%";
        if (!member(op, "step").is_null()) line += ", " + text(member(op, "step"));
        if (member(op, "remaining_s").is_number()) {
            line += ", " + num(member(op, "remaining_s"), 0) + " s left";
        }
        print_line(out, line);
    }
    const json::value& c = member(s, "calibration");
    if (c.is_null()) {
        print_line(out, "calibration:  none");
    } else {
        print_line(out, "calibration:  s0 " + num(member(c, "s0_um"), 3) + " um, sigma " +
                            num(member(c, "sigma_um"), 3) + " um, " + text(member(c, "verdict")) +
                            ", target " + text(member(c, "target")) + " at " +
                            num(member(c, "target_position_um"), 3) + " um (" +
                            text(member(c, "time")) + ")");
    }
    const json::value& m = member(s, "monitor");
    print_line(out, std::string("monitor:      ") +
                        (truthy(member(m, "enabled")) ? "enabled" : "disabled") +
                        (truthy(member(m, "alarm")) ? ", ALARM" : ", no alarm"));
    // Files queued for the disk: shown while there are any (a slow disk).
    const json::value& pending = member(s, "pending_writes");
    if (pending.is_number() && pending.to_number<double>() > 0)
        print_line(out, "disk:         " + num(pending, 0) + " file writes pending");
}

}  // namespace

// ----------------------------------------------------------------------------------------
// Commands.

struct Context {
    const Command& command;
    const CommandLine& line;
    std::vector<std::string_view> args;  // the command's positional arguments
    std::FILE* out;
    std::FILE* err;
    Endpoint endpoint;
    std::string token_file;
    Clock::duration timeout;
    bool json_output;
    bool no_wait;

    [[nodiscard]] std::unique_ptr<Client> connect() const {
        std::string token;
        if (!token_file.empty()) {
            std::ifstream in(token_file);
            if (!in || !std::getline(in, token)) {
                throw ConnectError("cannot read the token file " + token_file);
            }
            while (!token.empty() && (token.back() == '\r' || token.back() == ' '))
                token.pop_back();
        }
        auto client = std::make_unique<Client>(endpoint, timeout);
        if (!token.empty()) {
            (void)client->call_ok("session.authenticate", json::object{{"token", token}});
        }
        return client;
    }
    [[nodiscard]] std::optional<std::string_view> option(std::string_view name) const {
        return line.value(name);
    }
    void print_json(const json::value& v) const {
        std::fprintf(out, "%s\n", proto::to_json(v).c_str());
    }
    /// The params of the command's method: every binding given, in the table's order.
    /// Throws UsageError naming the option or argument whose text is not a valid value.
    [[nodiscard]] json::object params() const {
        json::object p;
        for (const Binding& b : command.bindings) {
            if (!b.source.empty()) put(p, b);
        }
        return p;
    }
    /// Sets the parameter that `source` (an option or argument of the command) binds, when
    /// it is given.
    void put(json::object& p, std::string_view source) const {
        for (const Binding& b : command.bindings) {
            if (b.source == source) return put(p, b);
        }
        throw std::logic_error(std::string(command.name) + ": nothing bound to " +
                               std::string(source));
    }

  private:
    void put(json::object& p, const Binding& b) const;
};

void Context::put(json::object& p, const Binding& b) const {
    std::optional<std::string_view> given;
    if (b.is_option()) {
        if (b.kind == ValueKind::off) {
            if (line.given(b.source)) p[b.param] = false;
            return;
        }
        given = option(b.source);
    } else {
        std::size_t index = 0;  // among the command's positional arguments
        for (const Binding& other : command.bindings) {
            if (&other == &b) break;
            if (!other.source.empty() && !other.is_option()) ++index;
        }
        if (b.kind == ValueKind::texts) {
            if (index >= args.size()) return;
            json::array items;
            for (std::size_t i = index; i < args.size(); ++i) items.emplace_back(args[i]);
            p[b.param] = std::move(items);
            return;
        }
        if (index < args.size()) given = args[index];
    }
    if (!given) return;
    switch (b.kind) {
        case ValueKind::text:
            p[b.param] = *given;
            break;
        case ValueKind::number:
            p[b.param] = parse_number(b.source, *given);
            break;
        case ValueKind::count:
            p[b.param] = parse_positive_count(b.source, *given);
            break;
        case ValueKind::numbers:
            p[b.param] = json::value_from(parse_number_list(b.source, *given));
            break;
        case ValueKind::texts:
        case ValueKind::off:
            throw std::logic_error(std::string(command.name) + ": " + std::string(b.source) +
                                   " cannot take that kind of value");
    }
}

namespace {

/// What the daemon's long operation ended with: the completion notification's params.
json::value wait_for_end(Context& c, Client& client, const json::value& operation,
                         proto::Completion completion, const std::string& what,
                         std::string_view stop_hint) {
    const std::string_view done_method =
        completion == proto::Completion::move_done ? "stage.move_done" : "operation.done";
    Progress progress(c.err, what);
    constexpr auto kTick = std::chrono::milliseconds(100);
    proto::Notification n;
    while (true) {
        const Connection::Wait w = client.next_notification(n, Clock::now() + kTick);
        if (w == Connection::Wait::timeout) {
            progress.tick();
            continue;
        }
        if (w == Connection::Wait::interrupted) {
            progress.finish();
            throw Failure("interrupted: operation " + proto::to_json(operation) +
                          " goes on in lidar-focusd ('" + std::string(stop_hint) + "' stops it)");
        }
        if (w == Connection::Wait::closed) {
            progress.finish();
            throw Failure("lidar-focusd closed the connection before operation " +
                          proto::to_json(operation) + " ended");
        }
        const bool ours = member(n.params, "operation") == operation;
        if (n.method == "fault") {
            progress.finish();
            std::fprintf(c.err, "lidarctl: fault: %s\n", error_text(n.params).c_str());
            continue;
        }
        if (!ours) continue;
        if (n.method == "operation.progress") {
            progress.update(n.params);
        } else if (n.method == done_method) {
            progress.finish();
            return std::move(n.params);
        }
    }
}

/// Starts the command's long operation: subscribes, sends, and (unless --no-wait) waits for
/// its end. Returns the completion's params, or null with --no-wait (the id has been printed).
json::value run_operation(Context& c, json::object params, const std::string& what,
                          std::string_view stop_hint) {
    const std::string_view method = c.command.method;
    auto client = c.connect();
    if (!c.no_wait) {
        json::array events;
        if (c.command.completion == proto::Completion::move_done) {
            events = {"stage.move_done", "fault"};
        } else {
            events = {"operation.progress", "operation.done", "fault"};
        }
        (void)client->call_ok("events.subscribe", json::object{{"events", std::move(events)}});
    }
    const json::value reply = client->call_ok(method, std::move(params));
    const json::value& operation = member(reply, "operation");
    if (operation.is_null()) throw Failure(std::string(method) + ": the reply has no operation id");
    if (c.no_wait) {
        if (c.json_output) {
            c.print_json(reply);
        } else {
            print_line(c.out, "operation " + proto::to_json(operation) + " started");
        }
        return nullptr;
    }
    return wait_for_end(c, *client, operation, c.command.completion, what, stop_hint);
}

/// The result of an operation.done, or Failure with its error.
json::value done_result(std::string_view method, const json::value& done) {
    if (truthy(member(done, "ok"))) return member(done, "result");
    const json::value& e = member(done, "error");
    proto::RpcError error{
        static_cast<int>(member(e, "code").is_int64() ? member(e, "code").get_int64()
                                                      : proto::kInternalError),
        text(member(e, "message")), std::nullopt};
    throw Failure(describe_error(method, error));
}

int finish_move(Context& c, const json::value& done) {
    if (done.is_null()) return kExitOk;
    if (!truthy(member(done, "ok"))) {
        if (c.json_output) c.print_json(done);
        throw Failure(text(member(done, "kind")) + " of " + text(member(done, "axis")) +
                      " failed: " + error_text(member(done, "error")));
    }
    if (c.json_output) {
        c.print_json(done);
        return kExitOk;
    }
    std::string line =
        text(member(done, "axis")) + " at " + num(member(done, "position_um"), 3) + " um";
    if (text(member(done, "kind")) == "home") {
        line += " (homed)";
    } else {
        line += " (target " + num(member(done, "target_position_um"), 3) + " um)";
    }
    if (truthy(member(done, "null_move"))) line += ", already there";
    print_line(c.out, line);
    return kExitOk;
}

/// Calls the command's method with its params and returns the reply's result.
json::value call(const Context& c, json::object params) {
    return c.connect()->call_ok(c.command.method, std::move(params));
}

int cmd_status(Context& c) {
    const json::value r = call(c, c.params());
    if (c.json_output) {
        c.print_json(r);
    } else {
        print_status(c.out, r);
    }
    return kExitOk;
}

int cmd_version(Context& c) {
    const json::value r = call(c, c.params());
    if (c.json_output) {
        c.print_json(r);
        return kExitOk;
    }
    print_line(c.out, version_line("lidarctl") + " (API " + std::to_string(proto::kApiVersion) +
                          ")");
    // A daemon older than the commit field says nothing about it.
    const json::value& commit = member(r, "commit");
    print_line(c.out, "lidar-focusd " + text(member(r, "version")) + " (git " +
                          (commit.is_string() ? text(commit) : std::string("unknown")) +
                          ") (API " + text(member(r, "api")) + ")");
    if (!(member(r, "api") == json::value(proto::kApiVersion))) {
        std::fprintf(c.err, "lidarctl: warning: the daemon speaks API %s, lidarctl API %d\n",
                     text(member(r, "api")).c_str(), proto::kApiVersion);
    }
    return kExitOk;
}

std::string axis_name(const Context& c) {
    return std::string(c.option("--axis").value_or("z"));
}

int cmd_stage_move(Context& c) {
    json::object p = c.params();
    const double position_um = parse_number("POS_UM", c.args.at(0));
    return finish_move(
        c, run_operation(c, std::move(p),
                         "moving " + axis_name(c) + " to " + fixed(position_um, 3) + " um",
                         "lidarctl stage halt"));
}

int cmd_stage_move_relative(Context& c) {
    json::object p = c.params();
    const double distance_um = parse_number("DIST_UM", c.args.at(0));
    return finish_move(
        c, run_operation(c, std::move(p),
                         "moving " + axis_name(c) + " by " + fixed(distance_um, 3) + " um",
                         "lidarctl stage halt"));
}

int cmd_stage_home(Context& c) {
    return finish_move(
        c, run_operation(c, c.params(), "homing " + axis_name(c), "lidarctl stage halt"));
}

int cmd_stage_halt(Context& c) {
    const json::value r = call(c, c.params());
    if (c.json_output) {
        c.print_json(r);
    } else {
        print_line(c.out, c.option("--axis") ? "halted " + axis_name(c) : "halted all axes");
    }
    return kExitOk;
}

int cmd_stage_sync(Context& c) {
    const json::value r = call(c, c.params());
    if (c.json_output) {
        c.print_json(r);
    } else {
        print_line(c.out, text(member(r, "axis")) + " at " + num(member(r, "position_um"), 3) +
                              " um, trusted");
    }
    return kExitOk;
}

int laser_command(Context& c, json::object params) {
    const json::value r = call(c, std::move(params));
    if (c.json_output) {
        c.print_json(r);
    } else {
        print_line(c.out, "laser " + laser_text(r));
    }
    return kExitOk;
}

int cmd_laser(Context& c) {
    return laser_command(c, c.params());
}
int cmd_laser_start(Context& c) {
    if (auto r = c.option("--rate-hz")) {
        if (!(parse_number("--rate-hz", *r) > 0.0)) throw UsageError("--rate-hz: must be > 0");
    }
    return laser_command(c, c.params());
}

int cmd_acquire(Context& c) {
    const json::value done = run_operation(c, c.params(), "acquiring", "lidarctl focus cancel");
    if (done.is_null()) return kExitOk;
    const json::value r = done_result(c.command.method, done);
    if (c.json_output) {
        c.print_json(r);
        return kExitOk;
    }
    print_line(c.out, "acquired " + num(member(r, "shots"), 0) + " shots, " +
                          num(member(r, "bins"), 0) + " bins of " +
                          num(member(r, "bin_width_m"), 3) + " m at " +
                          num(member(r, "position_um"), 3) + " um, " +
                          num(member(r, "photon_counts_total"), 0) + " photon counts");
    print_line(c.out, "file: " + (member(r, "file").is_null() ? std::string("not recorded")
                                                              : text(member(r, "file"))));
    return kExitOk;
}

/// A target mode that lidar-focusd knows, and --target-q-um given exactly when it needs one.
void check_target(const Context& c, std::optional<std::string_view> target) {
    const auto modes = target_modes();
    if (target && std::find(modes.begin(), modes.end(), *target) == modes.end()) {
        throw UsageError("focus target '" + std::string(*target) +
                         "' is not one of infinity, max-capture, dynamic-range, given-q");
    }
    const bool q = c.option("--target-q-um").has_value();
    if (q && target && *target != "given-q") {
        throw UsageError("--target-q-um: only for the given-q target");
    }
    if (!q && target && *target == "given-q") {
        throw UsageError("--target-q-um: required by the given-q target");
    }
}

int cmd_focus_calibrate(Context& c) {
    json::object p;
    c.put(p, "--positions-um");
    c.put(p, "--shots");
    check_target(c, c.option("--target"));
    c.put(p, "--target");
    c.put(p, "--target-q-um");
    const json::value done = run_operation(c, std::move(p), "calibrating", "lidarctl focus cancel");
    if (done.is_null()) return kExitOk;
    const json::value r = done_result(c.command.method, done);
    if (c.json_output) {
        c.print_json(r);
    } else {
        print_calibration(c.out, r);
    }
    if (!truthy(member(r, "ok"))) {
        throw Failure("calibration not accepted: verdict " + text(member(r, "verdict")));
    }
    return kExitOk;
}

int cmd_focus_align(Context& c) {
    json::object p;
    c.put(p, "--max-rounds");
    c.put(p, "--limit-um");
    const json::value done = run_operation(c, std::move(p), "aligning", "lidarctl focus cancel");
    if (done.is_null()) return kExitOk;
    const json::value r = done_result(c.command.method, done);
    if (c.json_output) {
        c.print_json(r);
    } else {
        print_calibration(c.out, r);
        print_alignment(c.out, r);
    }
    const std::string verdict = text(member(member(r, "alignment"), "verdict"));
    if (verdict != "aligned" && verdict != "no_actuator")
        throw Failure("alignment not reached: verdict " + verdict);
    return kExitOk;
}

int cmd_focus_cancel(Context& c) {
    const json::value r = call(c, c.params());
    if (c.json_output) {
        c.print_json(r);
    } else {
        print_line(c.out, truthy(member(r, "cancelled")) ? "cancelled" : "nothing to cancel");
    }
    return kExitOk;
}

int cmd_focus_set_target(Context& c) {
    json::object p;
    check_target(c, c.args.at(0));
    c.put(p, "MODE");
    c.put(p, "--target-q-um");
    const json::value done =
        run_operation(c, std::move(p), "moving to the " + std::string(c.args[0]) + " target",
                      "lidarctl stage halt");
    if (done.is_null()) return kExitOk;
    const json::value r = done_result(c.command.method, done);
    if (c.json_output) {
        c.print_json(r);
        return kExitOk;
    }
    std::string line = "target " + text(member(r, "target"));
    if (!member(r, "target_q_um").is_null())
        line += ", q = " + num(member(r, "target_q_um"), 3) + " um";
    line += ": stage at " + num(member(r, "position_um"), 3) + " um";
    print_line(c.out, line);
    return kExitOk;
}

int cmd_focus_history(Context& c) {
    const json::value r = call(c, c.params());
    if (c.json_output) {
        c.print_json(r);
        return kExitOk;
    }
    const json::value& list = member(r, "calibrations");
    if (!list.is_array() || list.get_array().empty()) {
        print_line(c.out, "no calibrations");
        return kExitOk;
    }
    print_line(c.out,
               "time                       operation      s0_um   sigma_um  verdict          "
               "target         position_um  lateral_um");
    for (const json::value& cal : list.get_array()) {
        // The lateral column: an alignment's residual and verdict, or a z scan's |offset|.
        std::string lateral = "-";
        const json::value& a = member(cal, "alignment");
        const json::value& l = member(cal, "lateral");
        if (a.is_object()) {
            lateral = num(member(a, "residual_um"), 1) + "+-" + num(member(a, "residual_sigma_um"), 1) +
                      " " + text(member(a, "verdict")) + " (" +
                      std::to_string(member(a, "rounds").is_array() ? member(a, "rounds").get_array().size() : 0) +
                      " scans)";
        } else if (l.is_object()) {
            lateral = "|e| " + num(member(l, "offset_um"), 1) + "+-" + num(member(l, "sigma_um"), 1);
        }
        std::array<char, 320> buf{};
        std::snprintf(buf.data(), buf.size(), "%-26s %-10s %10s %10s  %-16s %-14s %11s  %s",
                      text(member(cal, "time")).c_str(),
                      member(cal, "operation").is_string() ? text(member(cal, "operation")).c_str()
                                                          : "calibrate",
                      num(member(cal, "s0_um"), 3).c_str(), num(member(cal, "sigma_um"), 3).c_str(),
                      text(member(cal, "verdict")).c_str(), text(member(cal, "target")).c_str(),
                      num(member(cal, "target_position_um"), 3).c_str(), lateral.c_str());
        print_line(c.out, buf.data());
    }
    return kExitOk;
}

int cmd_monitor(Context& c) {
    const json::value r = call(c, c.params());
    if (c.json_output) {
        c.print_json(r);
        return kExitOk;
    }
    print_line(c.out, std::string("monitor:   ") +
                          (truthy(member(r, "enabled")) ? "enabled" : "disabled") +
                          (truthy(member(r, "alarm")) ? ", ALARM" : ", no alarm"));
    print_line(c.out, "last s0:   " + num(member(r, "last_s0_um"), 3) + " um");
    if (member(r, "cusum").is_object()) {
        std::string line = "cusum:    ";
        for (const auto& kv : member(r, "cusum").get_object()) {
            line += " " + std::string(kv.key()) + " " + num(kv.value(), 3);
        }
        print_line(c.out, line);
    }
    const json::value& events = member(r, "events");
    if (events.is_array()) {
        for (const json::value& e : events.get_array()) {
            print_line(c.out, "event:     " + text(member(e, "time")) + " " +
                                  text(member(e, "kind")) + ": " + text(member(e, "message")));
        }
    }
    return kExitOk;
}

int cmd_model_efficiency(Context& c) {
    if (!c.option("--z-m")) throw UsageError("--z-m: required (ranges in metres, Z1,Z2,...)");
    const json::value r = call(c, c.params());
    if (c.json_output) {
        c.print_json(r);
        return kExitOk;
    }
    print_line(c.out, "# q = " + num(member(r, "q_um"), 3) + " um");
    print_line(c.out, "z_m eta");
    const json::value& zs = member(r, "z_m");
    const json::value& etas = member(r, "eta");
    if (zs.is_array() && etas.is_array()) {
        const std::size_t n = std::min(zs.get_array().size(), etas.get_array().size());
        for (std::size_t i = 0; i < n; ++i) {
            const std::string zt = zs.get_array()[i].is_number() ? proto::to_json(zs.get_array()[i])
                                                                 : text(zs.get_array()[i]);
            print_line(c.out, zt + " " + num(etas.get_array()[i], 6));
        }
    }
    return kExitOk;
}

int cmd_events(Context& c) {
    auto client = c.connect();
    const json::value r = client->call_ok(c.command.method, c.params());
    if (!c.json_output) {
        std::string names;
        if (member(r, "subscribed").is_array()) {
            for (const json::value& n : member(r, "subscribed").get_array()) {
                names += (names.empty() ? "" : ", ") + text(n);
            }
        }
        std::fprintf(c.err, "lidarctl: subscribed to %s; Ctrl-C stops\n", names.c_str());
    }
    std::fflush(c.err);
    proto::Notification n;
    while (true) {
        const Connection::Wait w = client->next_notification(n, std::nullopt);
        if (w == Connection::Wait::interrupted) return kExitOk;
        if (w == Connection::Wait::closed) throw Failure("lidar-focusd closed the connection");
        if (w != Connection::Wait::line) continue;
        if (c.json_output) {
            c.print_json(json::object{{"method", n.method}, {"params", n.params}});
        } else {
            print_line(c.out, n.method + " " + proto::to_json(n.params));
        }
        std::fflush(c.out);
    }
}

int cmd_fault_clear(Context& c) {
    const json::value r = call(c, c.params());
    if (c.json_output) {
        c.print_json(r);
    } else {
        print_line(c.out, "state " + text(member(r, "state")));
    }
    return kExitOk;
}

int cmd_config(Context& c) {
    const json::value r = call(c, c.params());
    if (c.json_output) {
        c.print_json(r);
        return kExitOk;
    }
    // A TOML comment first, so that the output stays a valid configuration file.
    print_line(c.out, "# source: " + text(member(r, "source")));
    std::string toml = text(member(r, "toml"));
    if (!toml.empty() && toml.back() == '\n') toml.pop_back();
    print_line(c.out, toml);
    return kExitOk;
}

int cmd_fleet(Context& c) {
    return run_fleet(c.line, c.out, c.err, c.timeout, c.json_output);
}

constexpr std::size_t kMany = 1000;

using proto::Completion;
using V = ValueKind;

constexpr Binding kAxis{"--axis", "axis", V::text};

constexpr auto kCommands = std::to_array<Command>({
    {.name = "status",
     .method = "status.get",
     .summary = "instrument state and devices",
     .run = cmd_status},
    {.name = "version",
     .method = "version.get",
     .summary = "lidarctl and daemon versions",
     .run = cmd_version},
    {.name = "stage move",
     .usage = "POS_UM [--axis A]",
     .min_args = 1,
     .max_args = 1,
     .method = "stage.move",
     .completion = Completion::move_done,
     .bindings = {kAxis, {"POS_UM", "position_um", V::number}},
     .summary = "move to a position (um)",
     .run = cmd_stage_move},
    {.name = "stage move-relative",
     .usage = "DIST_UM [--axis A]",
     .min_args = 1,
     .max_args = 1,
     .method = "stage.move_relative",
     .completion = Completion::move_done,
     .bindings = {kAxis, {"DIST_UM", "distance_um", V::number}},
     .summary = "move by a distance (um)",
     .run = cmd_stage_move_relative},
    {.name = "stage halt",
     .usage = "[--axis A]",
     .method = "stage.halt",
     .bindings = {kAxis},
     .summary = "stop an axis (all axes without --axis)",
     .run = cmd_stage_halt},
    {.name = "stage home",
     .usage = "[--axis A]",
     .method = "stage.home",
     .completion = Completion::move_done,
     .bindings = {kAxis},
     .summary = "home an axis",
     .run = cmd_stage_home},
    {.name = "stage sync",
     .usage = "[POS_UM] [--axis A]",
     .max_args = 1,
     .method = "stage.sync",
     .bindings = {kAxis, {"POS_UM", "position_um", V::number}},
     .summary = "trust the reported position (or declare POS_UM)",
     .run = cmd_stage_sync},
    {.name = "laser arm", .method = "laser.arm", .summary = "arm the trigger", .run = cmd_laser},
    {.name = "laser disarm",
     .method = "laser.disarm",
     .summary = "stop and disarm the trigger",
     .run = cmd_laser},
    {.name = "laser start",
     .usage = "[--rate-hz HZ]",
     .method = "laser.start",
     .bindings = {{{"--rate-hz", "rate_hz", V::number}}},
     .summary = "start the pulse train",
     .run = cmd_laser_start},
    {.name = "laser stop",
     .method = "laser.stop",
     .summary = "stop the pulse train",
     .run = cmd_laser},
    {.name = "acquire",
     .usage = "[--shots N] [--no-record]",
     .method = "acquire.profile",
     .completion = Completion::operation_done,
     .bindings = {{{"--shots", "shots", V::count}, {"--no-record", "record", V::off}}},
     .summary = "acquire one profile",
     .run = cmd_acquire},
    {.name = "focus calibrate",
     .usage = "[--positions-um A,B,C] [--shots N] [--target MODE] [--target-q-um Q]",
     .method = "focus.calibrate",
     .completion = Completion::operation_done,
     .bindings = {{{"--positions-um", "positions_um", V::numbers},
                   {"--shots", "shots_per_position", V::count},
                   {"--target", "target", V::text},
                   {"--target-q-um", "target_q_um", V::number}}},
     .summary = "calibrate the focus",
     .run = cmd_focus_calibrate},
    {.name = "focus align",
     .usage = "[--max-rounds N] [--limit-um U]",
     .method = "focus.align",
     .completion = Completion::operation_done,
     .bindings = {{{"--max-rounds", "max_rounds", V::count}, {"--limit-um", "limit_um", V::number}}},
     .summary = "centre the receiver laterally, then calibrate the focus",
     .run = cmd_focus_align},
    {.name = "focus cancel",
     .method = "focus.cancel",
     .summary = "cancel the running operation",
     .run = cmd_focus_cancel},
    {.name = "focus set-target",
     .usage = "MODE [--target-q-um Q]",
     .min_args = 1,
     .max_args = 1,
     .method = "focus.set_target",
     .completion = Completion::operation_done,
     .bindings = {{{"MODE", "target", V::text}, {"--target-q-um", "target_q_um", V::number}}},
     .summary = "move to another target using the last calibration",
     .run = cmd_focus_set_target},
    {.name = "focus history",
     .usage = "[--limit N]",
     .method = "focus.history",
     .bindings = {{{"--limit", "limit", V::count}}},
     .summary = "past calibrations",
     .run = cmd_focus_history},
    {.name = "monitor",
     .method = "monitor.get",
     .summary = "misalignment monitor",
     .run = cmd_monitor},
    {.name = "model efficiency",
     .usage = "--z-m Z1,Z2,... [--q-um Q]",
     .method = "model.efficiency",
     .bindings = {{{"--z-m", "z_m", V::numbers}, {"--q-um", "q_um", V::number}}},
     .summary = "capture efficiency eta(z)",
     .run = cmd_model_efficiency},
    {.name = "events",
     .usage = "[NAME...]",
     .max_args = kMany,
     .method = "events.subscribe",
     .bindings = {{{"NAME", "events", V::texts}}},
     .summary = "print notifications until interrupted",
     .run = cmd_events},
    {.name = "fault clear",
     .method = "fault.clear",
     .summary = "clear a latched fault",
     .run = cmd_fault_clear},
    {.name = "config",
     .method = "config.get",
     .summary = "the daemon's configuration (TOML)",
     .run = cmd_config},
    {.name = "fleet",
     .usage = "--mqtt HOST:PORT [--watch] [--prefix P] [--user NAME] [--password-file FILE] "
              "[--tls-ca FILE]",
     .bindings = {{{"--mqtt"}, {"--watch"}, {"--prefix"}, {"--user"}, {"--password-file"},
                   {"--tls-ca"}}},
     .summary = "every instrument on an MQTT broker, from what the daemons publish there "
                "(asks the broker, not lidar-focusd)",
     .run = cmd_fleet},
});

constexpr auto kTargetModes =
    std::to_array<std::string_view>({"infinity", "max-capture", "dynamic-range", "given-q"});

// One entry of the help's lists: LEFT, then TEXT from column kHelpColumn on (on the next
// line when LEFT is too long), wrapped at kHelpWidth. Two spaces at least between the two:
// help2man (man/CMakeLists.txt) pairs them only so.
constexpr std::size_t kHelpColumn = 32;
constexpr std::size_t kHelpWidth = 96;

void print_entry(std::FILE* out, const std::string& left, std::string_view text) {
    std::string line = "  " + left;
    if (line.size() + 2 > kHelpColumn) {
        std::fprintf(out, "%s\n", line.c_str());
        line.clear();
    }
    line.resize(kHelpColumn, ' ');
    std::size_t used = kHelpColumn;
    while (!text.empty()) {
        const std::size_t space = text.find(' ');
        const std::string_view word = text.substr(0, space);
        if (used > kHelpColumn && used + 1 + word.size() > kHelpWidth) {
            std::fprintf(out, "%s\n", line.c_str());
            line.assign(kHelpColumn, ' ');
            used = kHelpColumn;
        }
        if (used > kHelpColumn) {
            line += ' ';
            ++used;
        }
        line += word;
        used += word.size();
        text = space == std::string_view::npos ? std::string_view{} : text.substr(space + 1);
    }
    std::fprintf(out, "%s\n", line.c_str());
}

// The layout is help2man's: "Usage:", a "Commands:" heading (a subsection of the man page's
// description) and an "Options:" one (its OPTIONS section).
void print_help(std::FILE* out) {
    std::fprintf(out,
                 "Usage: lidarctl [OPTIONS] COMMAND [ARGS]\n\n"
                 "The command-line client of lidar-focusd, over its Unix socket (or TCP).\n"
                 "Long operations (stage move/move-relative/home, acquire, focus calibrate,\n"
                 "focus set-target) are awaited with progress on stderr unless --no-wait.\n"
                 "Exit status: 0 ok, 1 the daemon or the operation failed, 2 usage error or\n"
                 "no connection.\n\nCommands:\n");
    for (const Command& c : kCommands) {
        print_entry(out, std::string(c.name) + (c.usage.empty() ? "" : " ") + std::string(c.usage),
                    c.summary);
    }
    std::fprintf(out, "\nOptions:\n");
    for (const OptionSpec& o : option_table()) {
        print_entry(out,
                    std::string(o.name) +
                        (o.value_name.empty() ? "" : " " + std::string(o.value_name)),
                    o.help);
    }
}

const Command& find_command(const std::vector<std::string_view>& words, std::size_t& used) {
    if (words.empty()) throw UsageError("no command given (lidarctl --help lists them)");
    if (words.size() >= 2) {
        const std::string two = std::string(words[0]) + " " + std::string(words[1]);
        for (const Command& c : kCommands) {
            if (c.name == two) {
                used = 2;
                return c;
            }
        }
    }
    for (const Command& c : kCommands) {
        if (c.name == words[0]) {
            used = 1;
            return c;
        }
    }
    std::string subcommands;
    const std::string prefix = std::string(words[0]) + " ";
    for (const Command& c : kCommands) {
        if (c.name.starts_with(prefix)) {
            subcommands +=
                (subcommands.empty() ? "" : ", ") + std::string(c.name.substr(prefix.size()));
        }
    }
    if (!subcommands.empty()) {
        if (words.size() < 2) {
            throw UsageError(std::string(words[0]) + ": needs a subcommand (" + subcommands + ")");
        }
        throw UsageError(std::string(words[0]) + ": unknown subcommand '" + std::string(words[1]) +
                         "' (" + subcommands + ")");
    }
    throw UsageError("unknown command '" + std::string(words[0]) +
                     "' (lidarctl --help lists them)");
}

int run_checked(std::span<const std::string_view> args, const char* socket_from_environment,
                std::FILE* out, std::FILE* err) {
    const CommandLine line(args);
    if (line.given("--help")) {
        print_help(out);
        return kExitOk;
    }
    if (line.given("--version")) {
        print_line(out, version_line("lidarctl"));
        return kExitOk;
    }
    std::size_t used = 0;
    const Command& command = find_command(line.words(), used);
    for (const std::string_view name : line.given_names()) {
        if (is_global_option(name)) continue;
        if (std::none_of(command.bindings.begin(), command.bindings.end(),
                         [&](const Binding& b) { return b.is_option() && b.source == name; })) {
            throw UsageError(std::string(name) + ": not an option of '" +
                             std::string(command.name) + "'");
        }
    }
    std::vector<std::string_view> rest(line.words().begin() + static_cast<std::ptrdiff_t>(used),
                                       line.words().end());
    if (rest.size() < command.min_args || rest.size() > command.max_args) {
        throw UsageError(std::string(command.name) + ": usage: lidarctl " +
                         std::string(command.name) + " " + std::string(command.usage));
    }

    double timeout_s = kDefaultTimeoutS;
    if (auto t = line.value("--timeout-s")) {
        timeout_s = parse_number("--timeout-s", *t);
        if (!(timeout_s > 0.0) || timeout_s > 1e6)
            throw UsageError("--timeout-s: must be in (0, 1e6] s");
    }
    Endpoint endpoint;
    if (auto s = line.value("--socket")) {
        endpoint.unix_path = std::string(*s);
    } else if (socket_from_environment != nullptr && *socket_from_environment != '\0') {
        endpoint.unix_path = socket_from_environment;
    } else {
        endpoint.unix_path = std::string(proto::kDefaultSocketPath);
    }
    if (auto t = line.value("--tcp")) endpoint.tcp = std::string(*t);
    if (line.given("--token-file") && endpoint.tcp.empty()) {
        throw UsageError("--token-file: only with --tcp (Unix socket sessions have full control)");
    }
    Context context{
        command,
        line,
        std::move(rest),
        out,
        err,
        std::move(endpoint),
        std::string(line.value("--token-file").value_or("")),
        std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(timeout_s)),
        line.given("--json"),
        line.given("--no-wait")};
    return command.run(context);
}

}  // namespace

std::span<const Command> commands() {
    return kCommands;
}

std::span<const std::string_view> target_modes() {
    return kTargetModes;
}

int run(std::span<const std::string_view> args, const char* socket_from_environment, std::FILE* out,
        std::FILE* err) noexcept {
    int status = kExitFailure;
    try {
        status = run_checked(args, socket_from_environment, out, err);
    } catch (const UsageError& e) {
        std::fprintf(err, "lidarctl: error: %s\n", e.what());
        status = kExitUsage;
    } catch (const ConnectError& e) {
        std::fprintf(err, "lidarctl: error: %s\n", e.what());
        status = kExitUsage;
    } catch (const Failure& e) {
        std::fprintf(err, "lidarctl: error: %s\n", e.what());
        status = kExitFailure;
    } catch (const std::exception& e) {
        std::fprintf(err, "lidarctl: error: %s\n", e.what());
        status = kExitFailure;
    } catch (...) {
        std::fprintf(err, "lidarctl: error: unexpected failure\n");
        status = kExitFailure;
    }
    std::fflush(out);
    std::fflush(err);
    return status;
}

}  // namespace lidar::ctl
