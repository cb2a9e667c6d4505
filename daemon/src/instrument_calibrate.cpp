// Focus calibration, focus targets and the model's efficiency (instrument.hpp).
#include <boost/asio/post.hpp>
#include <lidar/model/efficiency.hpp>
#include <lidar/model/focus.hpp>
#include <lidar/model/plan.hpp>

#include "time_text.hpp"
#include "instrument_internal.hpp"

namespace lidar::daemon {

// --- focus calibration ------------------------------------------------------------------

namespace {

// The z scan's lateral estimate into a record.
void set_lateral(CalibrationRecord& rec, const std::optional<model::LateralMagnitude>& l) {
    if (!l) return;
    rec.lateral_offset_um = l->offset_um;
    rec.lateral_sigma_um = l->sigma_um;
    rec.lateral_upper_um = l->upper_um;
}

}  // namespace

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
    const std::uint64_t id = begin_operation(OperationKind::calibrate, origin);
    op_->target = request.target.value_or(cfg_.calibration.target);
    op_->target_q_um = request.target_q_um ? request.target_q_um
                                           : std::optional<double>(cfg_.calibration.target_q_um);
    if (auto refused = start_focus_scan(
            positions, request.shots_per_position.value_or(cfg_.calibration.shots_per_position))) {
        op_.reset();
        set_state_from_conditions("calibration refused");
        return *refused;
    }
    json::object r;
    r["operation"] = id;
    return r;
}

// Starts the focus scan of the running operation (calibrate, align): the given positions,
// or a plan around s0_guess computed off the loop; then calibration_step(). Refuses (and
// starts nothing) when the planned range does not fit the z soft limits.
std::optional<RpcError> Instrument::start_focus_scan(
    const std::optional<std::vector<double>>& positions, std::uint32_t shots_per_position,
    std::optional<double> s0_guess_um) {
    op_->positions_um.clear();
    op_->shots.clear();
    op_->profiles.clear();
    op_->index = 0;
    if (positions) {
        op_->positions_um = *positions;
        op_->shots.assign(positions->size(), shots_per_position);
        progress(0.0, "moving", 0.0);
        calibration_step();
    } else {
        // The scan plan (exchange search on the estimator's bound) takes about a second:
        // off the loop.
        progress(0.0, "planning", 0.0);
        model::PlanOptions plan = cfg_.calibration.plan;
        if (s0_guess_um) plan.s0_guess_um = *s0_guess_um;
        // Candidate positions s = s0_guess + sign * q stay inside the soft limits, with room
        // for the backlash approach.
        const auto& motion = dev_->stage->settings(Axis::z);
        const double lo_um = motion.lowest_target_um();
        const double hi_um = motion.highest_target_um();
        const double sign = plan.sign >= 0 ? 1.0 : -1.0;
        const double q_a = sign * (lo_um - plan.s0_guess_um) * 1e-6;
        const double q_b = sign * (hi_um - plan.s0_guess_um) * 1e-6;
        plan.q_min_m = std::max(plan.q_min_m, std::min(q_a, q_b));
        plan.q_max_m = std::min(plan.q_max_m, std::max(q_a, q_b));
        if (!(plan.q_max_m > plan.q_min_m + plan.q_step_m)) {
            return rpc(
                proto::kInvalidParams,
                fmt::format("the scan range around s0_guess {} um does not fit the z soft limits "
                            "[{}, {}] um",
                            plan.s0_guess_um, motion.min_um, motion.max_um));
        }
        auto scene = cfg_.scene;
        const std::uint64_t id = op_->id;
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
    return std::nullopt;
}

void Instrument::calibration_step() {
    if (!op_) return;
    if (op_->cancelled) {
        finish_operation(rpc(proto::kCancelled, "calibration cancelled"));
        return;
    }
    const std::size_t n = op_->positions_um.size();
    if (op_->index >= n) {
        if (op_->kind == OperationKind::monitor)
            monitor_fit();
        else
            calibration_fit();
        return;
    }
    const double time_scale = dev_->time_scale();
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
                    finish_operation(rpc(proto::kCancelled, op_->name() + " cancelled"));
                else
                    latch_fault(d.result.error(), "stage axis z");
                return;
            }
            auto timer = std::make_shared<asio::steady_timer>(
                io_, std::chrono::milliseconds(
                         static_cast<std::int64_t>(1000.0 * cfg_.calibration.settle_s / dev_->time_scale())));
            timer->async_wait([this, id, timer, remaining, n,
                               position = d.position_um.value_or(d.target_um)](auto) {
                if (!op_ || op_->id != id) return;
                if (op_->cancelled) {  // no acquisition (and no pulse) after a cancel
                    finish_operation(rpc(proto::kCancelled, op_->name() + " cancelled"));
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
                            if (is_digitizer_link_fault(p.error())) {
                                latch_fault(p.error(), "digitizer");
                                return;
                            }
                            finish_operation(op_->cancelled
                                                 ? rpc(proto::kCancelled, "calibration cancelled")
                                                 : device_rpc(p.error()));
                            return;
                        }
                        op_->profiles.push_back(to_model_profile(p.value(), position, cfg_.calibration.channel));
                        ++op_->index;
                        calibration_step();
                    });
            });
        });
}

// Fits the running operation's profiles on the worker pool. `done` runs on the loop, with
// the fit or the reason it was refused, only while that operation is still current; a
// cancelled one ends here instead.
void Instrument::fit_on_worker(const model::FocusOptions& options,
                               std::function<void(FocusOutcome)> done) {
    const std::uint64_t id = op_->id;
    asio::post(workers_, [this, id, profiles = op_->profiles, sign = cfg_.calibration.plan.sign,
                          scene = cfg_.scene, options, done = std::move(done)]() mutable {
        FocusOutcome out;
        const auto inst = model::FocusInstrument::of(scene, sign);
        try {
            out.fit = model::fit_focus(inst, profiles, options);
            if (out.fit->verdict != model::FocusVerdict::saturated)
                out.lateral = model::estimate_lateral_magnitude(inst, profiles, out.fit->s0_um, options);
        } catch (const std::exception& e) {
            out.error = e.what();
        }
        asio::post(io_, [this, id, out = std::move(out), done = std::move(done)]() mutable {
            if (!op_ || op_->id != id) return;
            if (op_->cancelled) {
                finish_operation(rpc(proto::kCancelled, op_->kind == OperationKind::monitor
                                                            ? "monitor cycle cancelled"
                                                            : "calibration cancelled"));
                return;
            }
            done(std::move(out));
        });
    });
}

void Instrument::calibration_fit() {
    progress(static_cast<double>(op_->positions_um.size()) /
                 static_cast<double>(op_->positions_um.size() + 1),
             "fitting", 0.0);
    fit_on_worker({}, [this](FocusOutcome outcome) {
        const std::optional<model::FocusFit>& fit = outcome.fit;
        if (!fit) {
            finish_operation(
                rpc(proto::kInvalidParams, "the focus fit refused the data: " + outcome.error));
            return;
        }
        op_->lateral = outcome.lateral;
        spdlog::info("focus fit: s0 = {:.2f} um, sigma {:.2f} um, verdict {}", fit->s0_um,
                     fit->sigma_um, model::to_string(fit->verdict));
        json::object f;
        f["verdict"] = model::to_string(fit->verdict);
        f["ok"] = fit->verdict == model::FocusVerdict::ok;
        f["chi2_per_dof"] = fit->chi2_dof;
        f["reason"] = fit->reason;
        f["lateral_score_z"] = fit->lateral_score_z;
        last_fit_ = *fit;
        remember_scan(*fit);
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
            r["position_um"] = optional_number(dev_->stage->snapshot(Axis::z).position_um);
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
            set_lateral(rec, op_->lateral);
            r["lateral"] = to_json(rec).at("lateral");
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
            if (op_->align && !op_->align->finishing) {
                // A focus calibration inside focus.align: on disk, the alignment goes on.
                op_->saving = false;
                align_next();
                return;
            }
            finish_operation(std::move(result));
        });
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
            set_lateral(rec, op_->lateral);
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

proto::Result<json::object> Instrument::set_target(model::TargetMode mode,
                                                   std::optional<double> q_um, SessionId origin) {
    if (auto refused = refuse_new_operation()) return *refused;
    if (!last_good(history_))
        return rpc(proto::kDeviceError, "no accepted calibration yet: focus.calibrate first");
    const std::uint64_t id = begin_operation(OperationKind::set_target, origin);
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
    // The same question as the last one (the web pages all ask for one curve at the current
    // offset): the same answer, without the model.
    if (efficiency_memo_ && efficiency_memo_->q_um == q && efficiency_memo_->z_m == z_m) {
        reply(efficiency_memo_->result);
        return;
    }
    if (efficiency_pending_ && efficiency_pending_->q_um == q && efficiency_pending_->z_m == z_m) {
        efficiency_pending_->replies.push_back(std::move(reply));
        return;
    }
    if (!efficiency_pending_) efficiency_pending_ = EfficiencyPending{z_m, q, {}};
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
        asio::post(io_, [this, q, z_m = std::move(z_m), reply = std::move(reply),
                         out = std::move(out)]() mutable {
            // Those who asked the same while it was computed get the same answer.
            std::vector<std::function<void(proto::Result<json::object>)>> others;
            if (efficiency_pending_ && efficiency_pending_->q_um == q &&
                efficiency_pending_->z_m == z_m) {
                others = std::move(efficiency_pending_->replies);
                efficiency_pending_.reset();
            }
            if (out) efficiency_memo_ = EfficiencyMemo{std::move(z_m), q, out.value()};
            for (auto& other : others) other(out);
            reply(std::move(out));
        });
    });
}

}  // namespace lidar::daemon
