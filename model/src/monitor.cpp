// Misalignment detector (lidar/model/monitor.hpp).

#include "lidar/model/monitor.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "lidar/model/parameters.hpp"

namespace lidar::model {

std::string_view to_string(MonitorEvent::Kind kind) noexcept {
    switch (kind) {
        case MonitorEvent::Kind::focus_drift_raised:
            return "focus_drift_raised";
        case MonitorEvent::Kind::focus_drift_cleared:
            return "focus_drift_cleared";
        case MonitorEvent::Kind::lateral_raised:
            return "lateral_misalignment_raised";
        case MonitorEvent::Kind::lateral_cleared:
            return "lateral_misalignment_cleared";
    }
    return "unknown";
}

double cusum_average_run_length(double mu, double k, double h) noexcept {
    // Siegmund (1985): ARL = (exp(-2 D b) + 2 D b - 1) / (2 D^2), D = mu - k, b = h + 1.166;
    // b^2 in the limit D -> 0.
    const double delta = mu - k;
    const double b = h + 1.166;
    const double x = 2.0 * delta * b;
    if (std::abs(x) < 1e-6) return b * b;
    if (-x > 700.0) return std::numeric_limits<double>::max();
    return (std::exp(-x) + x - 1.0) / (2.0 * delta * delta);
}

namespace {

// Threshold h whose in-control ARL (samples) reaches `arl` for reference k (one side).
double threshold_for(double k, double arl) {
    double lo = 0.0;
    double hi = 1.0;
    while (cusum_average_run_length(0.0, k, hi) < arl && hi < 1e6) hi *= 2.0;
    for (int i = 0; i < 200; ++i) {
        const double mid = 0.5 * (lo + hi);
        (cusum_average_run_length(0.0, k, mid) < arl ? lo : hi) = mid;
    }
    return hi;
}

void require(bool ok, const char* name, double value, const char* allowed) {
    if (!ok) throw ParameterError(name, value, allowed);
}

}  // namespace

void MonitorOptions::validate() const {
    require(std::isfinite(calibrated_s0_um), "monitor.calibrated_s0_um", calibrated_s0_um,
            "finite");
    require(drift_threshold_um > 0.0 && std::isfinite(drift_threshold_um),
            "monitor.drift_threshold_um", drift_threshold_um, "finite and > 0");
    require(typical_sigma_um > 0.0 && std::isfinite(typical_sigma_um), "monitor.typical_sigma_um",
            typical_sigma_um, "finite and > 0");
    require(cycle_s > 0.0 && std::isfinite(cycle_s), "monitor.cycle_s", cycle_s, "finite and > 0");
    require(false_alarms_per_hour > 0.0 && false_alarms_per_hour <= 60.0,
            "monitor.false_alarms_per_hour", false_alarms_per_hour, "in (0, 60]");
    require(lateral_excess_sigma > 0.0 && std::isfinite(lateral_excess_sigma),
            "monitor.lateral_excess_sigma", lateral_excess_sigma, "finite and > 0");
}

MisalignmentMonitor::MisalignmentMonitor(const MonitorOptions& o) : options_(o) {
    o.validate();
    // In-control ARL (cycles) that makes the expected false alarms per hour the request:
    // cycles per hour / ARL. The two-sided drift detector runs two one-sided CUSUMs, each
    // given half the budget.
    const double cycles_per_hour = 3600.0 / o.cycle_s;
    const double arl_total = cycles_per_hour / o.false_alarms_per_hour;
    k_drift_ = 0.5 * o.drift_threshold_um / o.typical_sigma_um;
    h_drift_ = threshold_for(k_drift_, 2.0 * arl_total);
    k_lateral_ = 0.5 * o.lateral_excess_sigma;
    h_lateral_ = threshold_for(k_lateral_, arl_total);
}

double MisalignmentMonitor::false_alarm_probability_per_hour() const noexcept {
    const double cycles_per_hour = 3600.0 / options_.cycle_s;
    const double rate = cycles_per_hour * 2.0 / cusum_average_run_length(0.0, k_drift_, h_drift_);
    return -std::expm1(-rate);  // Poisson: P(at least one) in an hour
}

double MisalignmentMonitor::detection_delay_s(double drift_um) const noexcept {
    const double mu = std::abs(drift_um) / options_.typical_sigma_um;
    return (cusum_average_run_length(mu, k_drift_, h_drift_) + 0.5) * options_.cycle_s;
}

std::vector<MonitorEvent> MisalignmentMonitor::update(const FocusFit& fit, double time_s) {
    std::vector<MonitorEvent> events;
    // A fit whose s0 ran to the edge of its search interval means a drift larger than the
    // interval allows (a knock, a slipped stage): that is itself the alarm.
    if (fit.at_search_edge && fit.verdict == FocusVerdict::not_constrained) {
        if (!drift_alarm_) {
            drift_alarm_ = true;
            const double drift = fit.s0_um - options_.calibrated_s0_um;
            events.push_back(
                {MonitorEvent::Kind::focus_drift_raised, time_s,
                 std::numeric_limits<double>::infinity(), h_drift_, drift,
                 "focus drift beyond the dither fit's search interval: |s0 - s0_cal| >= " +
                     std::to_string(std::abs(drift)) + " um"});
        }
        return events;
    }
    const bool informative =
        fit.verdict == FocusVerdict::ok || fit.verdict == FocusVerdict::model_mismatch;
    if (!informative || !(fit.dof > 0.0)) return events;
    // Lateral: the fit's score statistic against a small lateral misalignment, N(0, 1)
    // when aligned.
    const double y = fit.lateral_score_z;
    lateral_ = std::max(0.0, lateral_ + y - k_lateral_);
    if (!lateral_alarm_ && lateral_ > h_lateral_) {
        lateral_alarm_ = true;
        events.push_back({MonitorEvent::Kind::lateral_raised, time_s, lateral_, h_lateral_, 0.0,
                          "lateral misalignment: the profiles lose capture as a decentred fiber or "
                          "a tilted beam "
                          "makes them (score z = " +
                              std::to_string(y) + ")"});
    } else if (lateral_alarm_ && lateral_ == 0.0) {
        lateral_alarm_ = false;
        events.push_back({MonitorEvent::Kind::lateral_cleared, time_s, lateral_, h_lateral_, 0.0,
                          "lateral misalignment cleared"});
    }
    if (fit.verdict != FocusVerdict::ok || !(fit.sigma_um > 0.0)) return events;
    // Focus drift: two-sided CUSUM of the standardised s0 residual.
    const double drift = fit.s0_um - options_.calibrated_s0_um;
    const double x = drift / fit.sigma_um;
    up_ = std::max(0.0, up_ + x - k_drift_);
    down_ = std::max(0.0, down_ - x - k_drift_);
    const double stat = std::max(up_, down_);
    if (!drift_alarm_ && stat > h_drift_) {
        drift_alarm_ = true;
        events.push_back({MonitorEvent::Kind::focus_drift_raised, time_s, stat, h_drift_, drift,
                          "focus drift: s0 - s0_cal = " + std::to_string(drift) + " um"});
    } else if (drift_alarm_ && stat == 0.0) {
        drift_alarm_ = false;
        events.push_back({MonitorEvent::Kind::focus_drift_cleared, time_s, stat, h_drift_, drift,
                          "focus drift cleared"});
    }
    return events;
}

}  // namespace lidar::model
