// Misalignment detector: Siegmund's run lengths, measured false alarms and delays on
// synthetic fits, and the lateral detector.
#include "lidar/model/monitor.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace lidar::model {
namespace {

FocusFit fit_with(double s0, double sigma, double chi2, double dof, double lateral_z = 0.0) {
    FocusFit f;
    f.lateral_score_z = lateral_z;
    f.s0_um = s0;
    f.sigma_um = sigma;
    f.crb_sigma_um = sigma;
    f.chi2 = chi2;
    f.dof = dof;
    f.chi2_dof = chi2 / dof;
    return f;
}

TEST(Monitor, SiegmundRunLengthsMatchTabulatedCusums) {
    // Tabulated in-control ARLs of a one-sided CUSUM with k = 0.5: about 336 (h = 4) and
    // 930 (h = 5). Siegmund's approximation is within 3 % of them.
    EXPECT_NEAR(cusum_average_run_length(0.0, 0.5, 4.0), 336.0, 0.03 * 336.0);
    EXPECT_NEAR(cusum_average_run_length(0.0, 0.5, 5.0), 930.0, 0.03 * 930.0);
    // Out of control (mu = 1, h = 5): about 10.4.
    EXPECT_NEAR(cusum_average_run_length(1.0, 0.5, 5.0), 10.4, 0.5);
}

TEST(Monitor, MeasuredFalseAlarmsAndDelaysMatchTheStatedOnes) {
    MonitorOptions o;
    o.calibrated_s0_um = 100.0;
    o.drift_threshold_um = 20.0;
    o.typical_sigma_um = 10.0;
    o.cycle_s = 60.0;
    o.false_alarms_per_hour = 0.05;  // high enough to count alarms in a test
    std::mt19937_64 rng(42);
    std::normal_distribution<double> n01;
    // In control: mean run length in cycles against the stated rate.
    const MisalignmentMonitor probe(o);
    double cycles = 0.0;
    int alarms = 0;
    for (int run = 0; run < 400; ++run) {
        MisalignmentMonitor m(o);
        for (int t = 0; t < 1'000'000; ++t) {
            ++cycles;
            const auto ev =
                m.update(fit_with(100.0 + 10.0 * n01(rng), 10.0, 5000.0, 5000.0), t * 60.0);
            if (m.focus_drift_alarm()) {
                ++alarms;
                break;
            }
        }
    }
    const double measured_per_hour = alarms / (cycles / 60.0);
    // 400 runs: the mean run length is known to 5 % (1 sigma); Siegmund adds a few %.
    EXPECT_NEAR(measured_per_hour, o.false_alarms_per_hour, 0.2 * o.false_alarms_per_hour);
    EXPECT_NEAR(probe.false_alarm_probability_per_hour(), -std::expm1(-o.false_alarms_per_hour),
                1e-6);
    // Step drift of 2 x threshold: mean delay against the stated one (within 20 %).
    double delay = 0.0;
    for (int run = 0; run < 300; ++run) {
        MisalignmentMonitor m(o);
        for (int t = 0;; ++t) {
            (void)m.update(fit_with(140.0 + 10.0 * n01(rng), 10.0, 5000.0, 5000.0), t * 60.0);
            if (m.focus_drift_alarm()) {
                delay += (t + 1) * 60.0;
                break;
            }
        }
    }
    delay /= 300.0;
    EXPECT_NEAR(delay, probe.detection_delay_s(40.0), 0.2 * probe.detection_delay_s(40.0));
}

TEST(Monitor, LateralMisfitRaisesAndClears) {
    MonitorOptions o;
    MisalignmentMonitor m(o);
    const double dof = 10'000.0;
    bool raised = false;
    int t = 0;
    for (; t < 200 && !raised; ++t) {
        for (const auto& e : m.update(fit_with(0.0, 5.0, dof, dof, 3.0), t * 60.0)) {
            raised = raised || e.kind == MonitorEvent::Kind::lateral_raised;
        }
    }
    EXPECT_TRUE(raised);
    EXPECT_TRUE(m.lateral_alarm());
    EXPECT_FALSE(m.focus_drift_alarm());
    bool cleared = false;
    for (int i = 0; i < 2000 && !cleared; ++i, ++t) {
        for (const auto& e : m.update(fit_with(0.0, 5.0, dof, dof, -1.0), t * 60.0)) {
            cleared = cleared || e.kind == MonitorEvent::Kind::lateral_cleared;
        }
    }
    EXPECT_TRUE(cleared);
    EXPECT_FALSE(m.lateral_alarm());
}

TEST(Monitor, UninformativeFitsAreSkipped) {
    MonitorOptions o;
    MisalignmentMonitor m(o);
    FocusFit f = fit_with(1e6, 1.0, 1e9, 100.0);
    f.verdict = FocusVerdict::saturated;
    for (int t = 0; t < 100; ++t) EXPECT_TRUE(m.update(f, t).empty());
    EXPECT_FALSE(m.focus_drift_alarm());
    EXPECT_FALSE(m.lateral_alarm());
}

TEST(Monitor, AFitAtTheSearchEdgeIsADriftAlarmAtOnce) {
    // A knock larger than the dither fit's search interval: s0 runs to the interval's end.
    MonitorOptions o;
    o.calibrated_s0_um = 100.0;
    MisalignmentMonitor m(o);
    FocusFit edge = fit_with(1100.0, 5.0, 1000.0, 1000.0);
    edge.verdict = FocusVerdict::not_constrained;
    edge.at_search_edge = true;
    const auto events = m.update(edge, 60.0);
    ASSERT_EQ(events.size(), 1U);
    EXPECT_EQ(events[0].kind, MonitorEvent::Kind::focus_drift_raised);
    EXPECT_DOUBLE_EQ(events[0].drift_um, 1000.0);
    EXPECT_TRUE(m.focus_drift_alarm());
    EXPECT_TRUE(m.update(edge, 120.0).empty());  // raised once
}

TEST(Monitor, RejectsBadOptions) {
    MonitorOptions o;
    o.cycle_s = 0.0;
    EXPECT_THROW(MisalignmentMonitor{o}, ParameterError);
    o = MonitorOptions{};
    o.false_alarms_per_hour = 61.0;
    EXPECT_THROW(MisalignmentMonitor{o}, ParameterError);
}

}  // namespace
}  // namespace lidar::model
