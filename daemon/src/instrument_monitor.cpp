// Misalignment monitoring: dither cycles fitted and fed to the CUSUM detectors (instrument.hpp).
#include <lidar/model/focus.hpp>
#include "instrument_internal.hpp"

namespace lidar::daemon {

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
    json::object stats;
    stats["drift_up"] = monitor_.drift_up_statistic();
    stats["drift_down"] = monitor_.drift_down_statistic();
    stats["lateral"] = monitor_.lateral_statistic();
    r["cusum"] = std::move(stats);
    r["last_s0_um"] = monitor_history_.empty() ? json::value(nullptr)
                                               : monitor_history_.back().at("s0_um");
    json::object thresholds;
    thresholds["drift"] = monitor_.drift_threshold_h();
    thresholds["lateral"] = monitor_.lateral_threshold_h();
    r["thresholds"] = std::move(thresholds);
    json::array hist;
    for (const auto& h : monitor_history_) hist.push_back(h);
    r["history"] = std::move(hist);
    return r;
}

void Instrument::schedule_monitor_cycle() {
    if (!cfg_.monitor.enabled || shut_down_) return;
    if (!monitor_timer_) monitor_timer_ = std::make_unique<asio::steady_timer>(io_);
    monitor_timer_->expires_after(std::chrono::milliseconds(
        static_cast<std::int64_t>(1000.0 * cfg_.monitor.options.cycle_s / dev_->time_scale())));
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
    begin_operation(OperationKind::monitor, kNoSession);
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
    fit_on_worker(options, [this](FocusOutcome outcome) {
        const std::optional<model::FocusFit>& fit = outcome.fit;
        ++monitor_cycles_;
        if (!fit) {
            monitor_last_ = "cycle fit refused the data: " + outcome.error;
            finish_operation(rpc(proto::kInvalidParams, monitor_last_));
            return;
        }
        const double t =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count();
        const auto events = monitor_.update(*fit, t);
        remember_monitor_cycle(*fit, fit->s0_um - last_good(history_)->s0_um);
        monitor_last_ =
            fmt::format("cycle {}: s0 {:.2f} um +- {:.2f} um ({}), drift {:+.2f} um",
                        monitor_cycles_, fit->s0_um, fit->sigma_um, model::to_string(fit->verdict),
                        fit->s0_um - last_good(history_)->s0_um);
        spdlog::info("monitor {}", monitor_last_);
        bool realign = false;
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
            if (e.kind == K::lateral_raised) {
                // How far off, from this cycle's z scan (its direction is not observable).
                const auto& l = outcome.lateral;
                json::object est;
                est["offset_um"] = l ? json::value(l->offset_um) : json::value();
                est["sigma_um"] = l && std::isfinite(l->sigma_um) ? json::value(l->sigma_um)
                                                                  : json::value();
                est["upper_um"] = l && std::isfinite(l->upper_um) ? json::value(l->upper_um)
                                                                  : json::value();
                est["note"] = l ? l->note : std::string("not estimated");
                p["lateral"] = std::move(est);
                if (l) {
                    p["message"] = e.message + fmt::format(
                                                   " (estimated offset {:.0f} +- {:.0f} um, "
                                                   "decentre-equivalent)",
                                                   l->offset_um, l->sigma_um);
                }
                realign = cfg_.monitor.realign;
                p["realign"] = realign;
            }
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
        if (realign) {
            // [monitor] realign: the alarm starts focus.align, which refuses by itself while
            // an operation runs, a fault is latched or the laser is inhibited or disarmed.
            auto started = align(AlignRequest{}, kNoSession);
            if (started) {
                spdlog::warn("monitor: lateral alarm: focus.align started (operation {})",
                             started->at("operation").to_number<std::uint64_t>());
                monitor_last_ += "; focus.align started";
            } else {
                spdlog::warn("monitor: lateral alarm: focus.align refused: {}",
                             started.error().message);
                monitor_last_ += "; focus.align refused: " + started.error().message;
            }
        }
    });
}

}  // namespace lidar::daemon
