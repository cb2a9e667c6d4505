// Misalignment detector: watches routine focus-dither fits for focus drift and lateral
// misalignment, with a stated false-alarm rate and detection delay (docs/CALIBRATION.md).
//
// Input: one FocusFit per dither cycle (profiles at s_op - d, s_op, s_op + d taken close
// in time, fitted with fit_focus), every `cycle_s` seconds.
// Focus drift: standardised residuals x = (s0 - s0_cal)/sigma feed a two-sided CUSUM
// with reference k = delta/2 (delta = drift_threshold / typical sigma); its threshold h
// is set from the requested false-alarm rate per hour with Siegmund's approximation of
// the in-control average run length. The same approximation states the detection delay
// for a drift of given size.
// Lateral misalignment (fiber decentre, beam tilt): each fit's one-sided score statistic
// against a small lateral misalignment (FocusFit::lateral_score_z, N(0, 1) when aligned)
// feeds a one-sided CUSUM set the same way.
// An alarm latches until its CUSUM has returned to zero (raised and cleared events).
//
// Threads: one monitor per thread. Errors: the constructor throws ParameterError
// (MonitorOptions::validate()).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "lidar/model/focus.hpp"

namespace lidar::model {

struct MonitorOptions {
    double calibrated_s0_um = 0.0;
    double drift_threshold_um = 20.0;  ///< drift worth detecting, > 0
    double typical_sigma_um = 5.0;     ///< sigma of one dither cycle's s0, > 0
    double cycle_s = 60.0;             ///< time between fits, > 0
    double false_alarms_per_hour =
        1e-3;  ///< expected false alarms per hour of each detector, in (0, 60]
    double lateral_excess_sigma = 1.0;  ///< mean lateral score worth detecting (standardised), > 0

    /// Throws ParameterError (a std::invalid_argument) named "monitor.<field>", with the
    /// allowed range, unless calibrated_s0_um is finite; drift_threshold_um,
    /// typical_sigma_um, cycle_s and lateral_excess_sigma are finite and > 0; and
    /// false_alarms_per_hour is in (0, 60]. MisalignmentMonitor's constructor calls it.
    void validate() const;
};

struct MonitorEvent {
    enum class Kind : std::uint8_t {
        focus_drift_raised,
        focus_drift_cleared,
        lateral_raised,
        lateral_cleared
    };
    Kind kind;
    double time_s;
    double statistic;  ///< CUSUM value at the decision
    double threshold;
    double drift_um;  ///< latest s0 - s0_cal (focus events)
    std::string message;
};
[[nodiscard]] std::string_view to_string(MonitorEvent::Kind kind) noexcept;

class MisalignmentMonitor {
  public:
    explicit MisalignmentMonitor(const MonitorOptions& options);

    /// Feeds one dither-cycle fit taken at time t (seconds, increasing). A fit whose s0 ran
    /// to the edge of its search interval raises the drift alarm at once (the drift exceeds
    /// what the interval allows). Other fits whose verdict is saturated, not_constrained or
    /// too_noisy carry no information and are skipped; model_mismatch fits feed the lateral
    /// detector only. Returns the events this update raised or cleared.
    std::vector<MonitorEvent> update(const FocusFit& fit, double time_s);

    [[nodiscard]] bool focus_drift_alarm() const noexcept { return drift_alarm_; }
    [[nodiscard]] bool lateral_alarm() const noexcept { return lateral_alarm_; }
    [[nodiscard]] double drift_threshold_h() const noexcept { return h_drift_; }
    [[nodiscard]] double lateral_threshold_h() const noexcept { return h_lateral_; }
    /// The CUSUM statistics now (in units of the fits' sigma): the upward and downward
    /// focus-drift detectors and the lateral one. An alarm is raised when one reaches its
    /// threshold.
    [[nodiscard]] double drift_up_statistic() const noexcept { return up_; }
    [[nodiscard]] double drift_down_statistic() const noexcept { return down_; }
    [[nodiscard]] double lateral_statistic() const noexcept { return lateral_; }

    /// Stated probability of at least one false alarm of the focus-drift detector in an hour
    /// (Siegmund's run length, Poisson arrivals: 1 - exp(-rate)).
    [[nodiscard]] double false_alarm_probability_per_hour() const noexcept;
    /// Stated mean delay (seconds) to detect a step drift of `drift_um` (Siegmund, plus
    /// half a cycle of sampling).
    [[nodiscard]] double detection_delay_s(double drift_um) const noexcept;

  private:
    MonitorOptions options_;
    double k_drift_;
    double h_drift_;
    double k_lateral_;
    double h_lateral_;
    double up_ = 0.0;
    double down_ = 0.0;
    double lateral_ = 0.0;
    bool drift_alarm_ = false;
    bool lateral_alarm_ = false;
};

/// Siegmund's approximation of a one-sided CUSUM's average run length (in samples) for
/// unit-variance Gaussian observations of mean mu, reference k, threshold h.
[[nodiscard]] double cusum_average_run_length(double mu, double k, double h) noexcept;

}  // namespace lidar::model
