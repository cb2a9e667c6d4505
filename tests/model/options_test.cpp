// validate() of the option structs that the configuration fills: every rule the model relies
// on, each broken on its own, named in the exception with its allowed range; the defaults
// and the edges of each range pass; the model's own entry points apply the same rules.
#include <gtest/gtest.h>

#include <functional>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "lidar/model/focus.hpp"
#include "lidar/model/monitor.hpp"
#include "lidar/model/plan.hpp"
#include "lidar/model/signal.hpp"

namespace lidar::model {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

template <class Options>
struct Case {
    std::string label;
    std::function<void(Options&)> change;
    std::string field;    // the name the error must carry
    std::string allowed;  // a part of the allowed range the message must state
};

// The ParameterError's name and allowed range; "none" when validate() accepts.
template <class Options>
void expect_parameter_error(const Case<Options>& c) {
    SCOPED_TRACE(c.label);
    Options o;
    c.change(o);
    try {
        o.validate();
        ADD_FAILURE() << "accepted";
    } catch (const ParameterError& e) {
        EXPECT_EQ(e.parameter(), c.field) << e.what();
        EXPECT_NE(std::string(e.what()).find(c.allowed), std::string::npos) << e.what();
    }
}

// --- PlanOptions ------------------------------------------------------------------------

TEST(PlanOptionsValidate, DefaultsAndRangeEdgesPass) {
    EXPECT_NO_THROW(PlanOptions{}.validate());
    PlanOptions o;
    o.sign = -1;
    o.min_shots = 1;
    o.budget_shots = 2;
    o.max_positions = 10;
    EXPECT_NO_THROW(o.validate());
    o.budget_shots = 1'000'000'000'000ULL;
    o.max_positions = 2;
    EXPECT_NO_THROW(o.validate());
    o = PlanOptions{};
    o.q_step_m = o.q_max_m - o.q_min_m;  // two candidates
    EXPECT_NO_THROW(o.validate());
    o.q_step_m = (o.q_max_m - o.q_min_m) / 200.0;  // 201 candidates
    EXPECT_NO_THROW(o.validate());
}

TEST(PlanOptionsValidate, EachRuleNamesItsFieldAndRange) {
    using C = Case<PlanOptions>;
    const std::vector<C> cases = {
        {"sign 0", [](PlanOptions& o) { o.sign = 0; }, "plan.sign", "+1 or -1"},
        {"sign 2", [](PlanOptions& o) { o.sign = 2; }, "plan.sign", "+1 or -1"},
        {"s0 guess NaN", [](PlanOptions& o) { o.s0_guess_um = kNaN; }, "plan.s0_guess_um",
         "finite"},
        {"s0 guess inf", [](PlanOptions& o) { o.s0_guess_um = kInf; }, "plan.s0_guess_um",
         "finite"},
        {"one position", [](PlanOptions& o) { o.max_positions = 1; }, "plan.max_positions",
         "2 .. 10"},
        {"eleven positions", [](PlanOptions& o) { o.max_positions = 11; }, "plan.max_positions",
         "2 .. 10"},
        {"no shots", [](PlanOptions& o) { o.min_shots = 0; }, "plan.min_shots", ">= 1"},
        {"budget below twice the minimum",
         [](PlanOptions& o) {
             o.min_shots = 100;
             o.budget_shots = 199;
         },
         "plan.budget_shots", ">= 2 * min_shots (= 200)"},
        {"budget above 1e12", [](PlanOptions& o) { o.budget_shots = 1'000'000'000'001ULL; },
         "plan.budget_shots", "<= 1e12"},
        {"minimum whose double wraps",
         [](PlanOptions& o) {
             o.min_shots = (1ULL << 63U) + 1U;
             o.budget_shots = 1000;
         },
         "plan.budget_shots", "2 * min_shots"},
        {"q_min NaN", [](PlanOptions& o) { o.q_min_m = kNaN; }, "plan.q_min_m", "finite"},
        {"q_max inf", [](PlanOptions& o) { o.q_max_m = kInf; }, "plan.q_max_m", "finite"},
        {"q_max at q_min", [](PlanOptions& o) { o.q_max_m = o.q_min_m; }, "plan.q_max_m",
         "> q_min"},
        {"q_max below q_min",
         [](PlanOptions& o) {
             o.q_min_m = 1e-3;
             o.q_max_m = -1e-3;
         },
         "plan.q_max_m", "> q_min"},
        {"q_step 0", [](PlanOptions& o) { o.q_step_m = 0.0; }, "plan.q_step_m",
         "2 to 10001 candidates"},
        {"q_step negative", [](PlanOptions& o) { o.q_step_m = -1e-4; }, "plan.q_step_m",
         "2 to 10001 candidates"},
        {"q_step NaN", [](PlanOptions& o) { o.q_step_m = kNaN; }, "plan.q_step_m",
         "2 to 10001 candidates"},
        {"too many candidates", [](PlanOptions& o) { o.q_step_m = 1e-8; }, "plan.q_step_m",
         "2 to 10001 candidates"},
        {"one candidate", [](PlanOptions& o) { o.q_step_m = 1.5 * (o.q_max_m - o.q_min_m); },
         "plan.q_step_m", "2 to 10001 candidates"},
    };
    for (const C& c : cases) expect_parameter_error(c);
}

TEST(PlanOptionsValidate, PlanFocusScanAppliesItAndTheFocalLengthRule) {
    const SignalScene scene = SignalScene::reference();
    PlanOptions o;
    o.budget_shots = 150;
    EXPECT_THROW((void)plan_focus_scan(scene, o), ParameterError);
    // |q| < f/2 needs the scene: validate() accepts it, the planner does not.
    o = PlanOptions{};
    o.q_max_m = scene.optics().receiver().focal_length_m();
    o.q_step_m = (o.q_max_m - o.q_min_m) / 10.0;
    EXPECT_NO_THROW(o.validate());
    try {
        (void)plan_focus_scan(scene, o);
        ADD_FAILURE() << "planned with |q_max| > f/2";
    } catch (const ParameterError& e) {
        EXPECT_EQ(e.parameter(), "plan.q_max_m");
        EXPECT_NE(std::string(e.what()).find("f/2"), std::string::npos) << e.what();
    }
}

// --- TargetRequest ----------------------------------------------------------------------

TEST(TargetRequestValidate, OnlyTheFieldsOfTheModeCount) {
    TargetRequest r;
    r.q_m = kNaN;
    r.window_min_m = -1.0;
    r.max_dynamic_range = 0.0;
    r.mode = TargetMode::infinity;
    EXPECT_NO_THROW(r.validate());
    r.mode = TargetMode::max_capture;
    EXPECT_NO_THROW(r.validate());
    EXPECT_NO_THROW(TargetRequest{TargetMode::dynamic_range}.validate());
    EXPECT_NO_THROW((TargetRequest{TargetMode::given_q, 1e-3}).validate());
}

TEST(TargetRequestValidate, EachRuleNamesItsFieldAndRange) {
    using C = Case<TargetRequest>;
    const auto dynamic = [](std::function<void(TargetRequest&)> more) {
        return [more](TargetRequest& r) {
            r.mode = TargetMode::dynamic_range;
            more(r);
        };
    };
    const std::vector<C> cases = {
        {"given q NaN",
         [](TargetRequest& r) {
             r.mode = TargetMode::given_q;
             r.q_m = kNaN;
         },
         "target.q_m", "finite"},
        {"window min 0", dynamic([](TargetRequest& r) { r.window_min_m = 0.0; }),
         "target.window_min_m", "> 0"},
        {"window min NaN", dynamic([](TargetRequest& r) { r.window_min_m = kNaN; }),
         "target.window_min_m", "> 0"},
        {"window max at min", dynamic([](TargetRequest& r) { r.window_max_m = r.window_min_m; }),
         "target.window_max_m", "> window_min_m = 100"},
        {"window max above 1e6", dynamic([](TargetRequest& r) { r.window_max_m = 2e6; }),
         "target.window_max_m", "<= 1e6 m"},
        {"dynamic range 1", dynamic([](TargetRequest& r) { r.max_dynamic_range = 1.0; }),
         "target.max_dynamic_range", "> 1"},
        {"dynamic range inf", dynamic([](TargetRequest& r) { r.max_dynamic_range = kInf; }),
         "target.max_dynamic_range", "> 1"},
        {"unknown mode", [](TargetRequest& r) { r.mode = static_cast<TargetMode>(9); },
         "target.mode", "given_q"},
    };
    for (const C& c : cases) expect_parameter_error(c);
}

TEST(TargetRequestValidate, OperatingPointAppliesItAndTheFocalLengthRules) {
    const Scene optics = Scene::paper_fig6();
    const double f = optics.receiver().focal_length_m();
    TargetRequest r{TargetMode::dynamic_range};
    r.window_max_m = r.window_min_m;
    EXPECT_THROW((void)operating_point(optics, 0.0, +1, r), ParameterError);
    // window_min_m > f and |q| < f/2 need the optics.
    r = TargetRequest{TargetMode::dynamic_range};
    r.window_min_m = 0.5 * f;
    EXPECT_NO_THROW(r.validate());
    try {
        (void)operating_point(optics, 0.0, +1, r);
        ADD_FAILURE() << "accepted a window below f";
    } catch (const ParameterError& e) {
        EXPECT_EQ(e.parameter(), "target.window_min_m");
    }
    r = TargetRequest{TargetMode::given_q, f};
    EXPECT_NO_THROW(r.validate());
    try {
        (void)operating_point(optics, 0.0, +1, r);
        ADD_FAILURE() << "accepted |q| > f/2";
    } catch (const ParameterError& e) {
        EXPECT_EQ(e.parameter(), "target.q_m");
        EXPECT_NE(std::string(e.what()).find("f/2"), std::string::npos) << e.what();
    }
}

// --- MonitorOptions ---------------------------------------------------------------------

TEST(MonitorOptionsValidate, DefaultsAndRangeEdgesPass) {
    EXPECT_NO_THROW(MonitorOptions{}.validate());
    MonitorOptions o;
    o.false_alarms_per_hour = 60.0;
    o.calibrated_s0_um = -1e6;
    EXPECT_NO_THROW(o.validate());
}

TEST(MonitorOptionsValidate, EachRuleNamesItsFieldAndRange) {
    using C = Case<MonitorOptions>;
    const std::vector<C> cases = {
        {"s0 NaN", [](MonitorOptions& o) { o.calibrated_s0_um = kNaN; }, "monitor.calibrated_s0_um",
         "finite"},
        {"threshold 0", [](MonitorOptions& o) { o.drift_threshold_um = 0.0; },
         "monitor.drift_threshold_um", "> 0"},
        {"threshold inf", [](MonitorOptions& o) { o.drift_threshold_um = kInf; },
         "monitor.drift_threshold_um", "> 0"},
        {"sigma negative", [](MonitorOptions& o) { o.typical_sigma_um = -1.0; },
         "monitor.typical_sigma_um", "> 0"},
        {"sigma NaN", [](MonitorOptions& o) { o.typical_sigma_um = kNaN; },
         "monitor.typical_sigma_um", "> 0"},
        {"cycle 0", [](MonitorOptions& o) { o.cycle_s = 0.0; }, "monitor.cycle_s", "> 0"},
        {"cycle inf", [](MonitorOptions& o) { o.cycle_s = kInf; }, "monitor.cycle_s", "> 0"},
        {"false alarms 0", [](MonitorOptions& o) { o.false_alarms_per_hour = 0.0; },
         "monitor.false_alarms_per_hour", "(0, 60]"},
        {"false alarms above 60", [](MonitorOptions& o) { o.false_alarms_per_hour = 61.0; },
         "monitor.false_alarms_per_hour", "(0, 60]"},
        {"false alarms NaN", [](MonitorOptions& o) { o.false_alarms_per_hour = kNaN; },
         "monitor.false_alarms_per_hour", "(0, 60]"},
        {"lateral 0", [](MonitorOptions& o) { o.lateral_excess_sigma = 0.0; },
         "monitor.lateral_excess_sigma", "> 0"},
        {"lateral inf", [](MonitorOptions& o) { o.lateral_excess_sigma = kInf; },
         "monitor.lateral_excess_sigma", "> 0"},
    };
    for (const C& c : cases) expect_parameter_error(c);
}

TEST(MonitorOptionsValidate, TheMonitorsConstructorAppliesIt) {
    MonitorOptions o;
    o.typical_sigma_um = 0.0;
    try {
        MisalignmentMonitor m(o);
        ADD_FAILURE() << "built a monitor with a zero sigma";
    } catch (const ParameterError& e) {
        EXPECT_EQ(e.parameter(), "monitor.typical_sigma_um");
    }
    EXPECT_NO_THROW(MisalignmentMonitor{MonitorOptions{}});
}

// --- FocusOptions -----------------------------------------------------------------------

TEST(FocusOptionsValidate, DefaultsAndRangeEdgesPass) {
    EXPECT_NO_THROW(FocusOptions{}.validate());
    FocusOptions o;
    o.eta_tolerance = 1e-12;
    o.p_value_floor = 0.0;
    o.search_margin_um = 0.0;
    o.search_min_um = -10.0;
    o.search_max_um = 10.0;
    EXPECT_NO_THROW(o.validate());
    o.eta_tolerance = 1e-3;
    EXPECT_NO_THROW(o.validate());
}

TEST(FocusOptionsValidate, EachRuleNamesItsFieldAndRange) {
    struct FocusCase {
        std::string label;
        std::function<void(FocusOptions&)> change;
        std::string field;
        std::string allowed;
    };
    const std::vector<FocusCase> cases = {
        {"background negative", [](FocusOptions& o) { o.background_from_m = -1.0; },
         "focus.background_from_m", ">= 0"},
        {"background NaN", [](FocusOptions& o) { o.background_from_m = kNaN; },
         "focus.background_from_m", ">= 0"},
        {"fit min inf", [](FocusOptions& o) { o.fit_min_range_m = kInf; }, "focus.fit_min_range_m",
         ">= 0"},
        {"fit max negative", [](FocusOptions& o) { o.fit_max_range_m = -5.0; },
         "focus.fit_max_range_m", ">= 0"},
        {"search min NaN", [](FocusOptions& o) { o.search_min_um = kNaN; }, "focus.search_min_um",
         "finite"},
        {"search max inf", [](FocusOptions& o) { o.search_max_um = kInf; }, "focus.search_max_um",
         "finite"},
        {"search interval empty",
         [](FocusOptions& o) {
             o.search_min_um = 10.0;
             o.search_max_um = 10.0;
         },
         "focus.search_max_um", "> search_min_um = 10"},
        {"search interval reversed", [](FocusOptions& o) { o.search_min_um = 5.0; },
         "focus.search_max_um", "> search_min_um = 5"},
        {"margin negative", [](FocusOptions& o) { o.search_margin_um = -1.0; },
         "focus.search_margin_um", ">= 0"},
        {"coarse step 0", [](FocusOptions& o) { o.coarse_step_um = 0.0; }, "focus.coarse_step_um",
         "> 0"},
        {"coarse step inf", [](FocusOptions& o) { o.coarse_step_um = kInf; },
         "focus.coarse_step_um", "> 0"},
        {"eta tolerance tiny", [](FocusOptions& o) { o.eta_tolerance = 1e-13; },
         "focus.eta_tolerance", "[1e-12, 1e-3]"},
        {"eta tolerance large", [](FocusOptions& o) { o.eta_tolerance = 2e-3; },
         "focus.eta_tolerance", "[1e-12, 1e-3]"},
        {"p floor 1", [](FocusOptions& o) { o.p_value_floor = 1.0; }, "focus.p_value_floor",
         "[0, 1)"},
        {"p floor negative", [](FocusOptions& o) { o.p_value_floor = -0.1; }, "focus.p_value_floor",
         "[0, 1)"},
        {"dead time 0", [](FocusOptions& o) { o.dead_time_fraction_limit = 0.0; },
         "focus.dead_time_fraction_limit", "(0, 1)"},
        {"dead time 1", [](FocusOptions& o) { o.dead_time_fraction_limit = 1.0; },
         "focus.dead_time_fraction_limit", "(0, 1)"},
        {"max sigma 0", [](FocusOptions& o) { o.max_sigma_um = 0.0; }, "focus.max_sigma_um", "> 0"},
        {"max sigma NaN", [](FocusOptions& o) { o.max_sigma_um = kNaN; }, "focus.max_sigma_um",
         "> 0"},
    };
    for (const FocusCase& c : cases) {
        SCOPED_TRACE(c.label);
        FocusOptions o;
        c.change(o);
        try {
            o.validate();
            ADD_FAILURE() << "accepted";
        } catch (const FocusInputError& e) {
            const std::string what = e.what();
            EXPECT_EQ(what.rfind(c.field + " = ", 0), 0U) << what;
            EXPECT_NE(what.find(c.allowed), std::string::npos) << what;
        }
    }
}

TEST(FocusOptionsValidate, FitFocusAppliesIt) {
    // The options are checked before anything is fitted: even two empty profiles are
    // reported for the option, not for their bins.
    const FocusInstrument inst = FocusInstrument::of(SignalScene::reference());
    std::vector<Profile> profiles(2);
    FocusOptions o;
    o.p_value_floor = 2.0;
    try {
        (void)fit_focus(inst, profiles, o);
        ADD_FAILURE() << "fitted with a p-value floor of 2";
    } catch (const FocusInputError& e) {
        EXPECT_NE(std::string(e.what()).find("focus.p_value_floor"), std::string::npos) << e.what();
    }
}

// --- detectors and sky ------------------------------------------------------------------

TEST(DetectorAndSkyValidate, EachRuleNamesItsField) {
    EXPECT_NO_THROW(PhotonCountingDetector{}.validate());
    EXPECT_NO_THROW(AnalogDetector{}.validate());
    EXPECT_NO_THROW(SkyBackground{}.validate());
    expect_parameter_error(Case<PhotonCountingDetector>{
        "efficiency 0", [](PhotonCountingDetector& d) { d.efficiency = 0.0; },
        "detector.efficiency", "(0, 1]"});
    expect_parameter_error(Case<PhotonCountingDetector>{
        "dead time 1 us+", [](PhotonCountingDetector& d) { d.dead_time_s = 2e-6; },
        "detector.dead_time_s", "[0, 1e-06]"});
    expect_parameter_error(Case<PhotonCountingDetector>{
        "dark rate negative", [](PhotonCountingDetector& d) { d.dark_rate_hz = -1.0; },
        "detector.dark_rate_hz", "[0, 1e+07]"});
    expect_parameter_error(Case<AnalogDetector>{"efficiency above 1",
                                                [](AnalogDetector& d) { d.efficiency = 1.5; },
                                                "detector.efficiency", "(0, 1]"});
    expect_parameter_error(
        Case<AnalogDetector>{"kappa 0", [](AnalogDetector& d) { d.mV_per_photoelectron = 0.0; },
                             "detector.mV_per_photoelectron", "(0, 1000]"});
    expect_parameter_error(
        Case<AnalogDetector>{"F below 1", [](AnalogDetector& d) { d.excess_noise_factor = 0.9; },
                             "detector.excess_noise_factor", "[1, 10]"});
    expect_parameter_error(Case<AnalogDetector>{"noise negative",
                                                [](AnalogDetector& d) { d.noise_rms_mV = -0.1; },
                                                "detector.noise_rms_mV", "[0, 1000]"});
    expect_parameter_error(Case<AnalogDetector>{"offset far",
                                                [](AnalogDetector& d) { d.offset_mV = 2e3; },
                                                "detector.offset_mV", "[-1000, 1000]"});
    expect_parameter_error(Case<AnalogDetector>{"7 bits", [](AnalogDetector& d) { d.adc_bits = 7; },
                                                "detector.adc_bits", "[8, 24]"});
    expect_parameter_error(Case<AnalogDetector>{"range 0",
                                                [](AnalogDetector& d) { d.input_range_mV = 0.0; },
                                                "detector.input_range_mV", "(0, 10000]"});
    expect_parameter_error(Case<SkyBackground>{
        "radiance above 10", [](SkyBackground& s) { s.radiance_W_per_m2_sr_nm = 11.0; },
        "sky.radiance", "[0, 10]"});
    expect_parameter_error(
        Case<SkyBackground>{"bandwidth 0", [](SkyBackground& s) { s.filter_bandwidth_nm = 0.0; },
                            "sky.filter_bandwidth", "(0, 100]"});
}

TEST(DetectorAndSkyValidate, TheSignalSceneAppliesThem) {
    const SignalScene ref = SignalScene::reference();
    AnalogDetector bad;
    bad.adc_bits = 30;
    EXPECT_THROW((void)ref.with_detector(bad), ParameterError);
}

}  // namespace
}  // namespace lidar::model
