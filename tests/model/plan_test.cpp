// Experiment design and operating points.
#include "lidar/model/plan.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "lidar/model/design.hpp"
#include "lidar/model/efficiency.hpp"
#include "lidar/model/focus.hpp"

namespace lidar::model {
namespace {

TEST(Plan, DesignIsTheBestOfItsCandidatesAndScalesWithShots) {
    const SignalScene scene = SignalScene::reference();
    PlanOptions o;
    o.budget_shots = 160'000;
    o.s0_guess_um = 1000.0;
    o.q_step_m = 0.5e-3;
    o.max_positions = 4;
    const FocusPlan p = plan_focus_scan(scene, o);
    ASSERT_GE(p.positions_um.size(), 2U);
    ASSERT_LE(p.positions_um.size(), 4U);
    ASSERT_EQ(p.shots.size(), p.positions_um.size());
    ASSERT_EQ(p.sigma_by_positions_um.size(), 3U);
    double best = p.sigma_by_positions_um[0];
    for (const double s : p.sigma_by_positions_um) best = std::min(best, s);
    EXPECT_DOUBLE_EQ(p.expected_sigma_um, best);
    EXPECT_GT(p.expected_sigma_um, 0.0);
    // The plan's bound is focus_cramer_rao_um of its own design.
    EXPECT_NEAR(focus_cramer_rao_um(scene, +1, o.s0_guess_um, p.positions_um, p.shots),
                p.expected_sigma_um, 1e-9 * p.expected_sigma_um);
    // Positions follow s = s0 + sign q.
    for (std::size_t i = 0; i < p.q_m.size(); ++i) {
        EXPECT_NEAR(p.positions_um[i], o.s0_guess_um + p.q_m[i] * 1e6, 1e-6);
    }
    EXPECT_NEAR(p.instrument_time_s, 160'000.0 / 4000.0, 1e-9);
    // Photon noise: four times the shots halve the bound (dead time and background scale
    // with shots too, so the ratio is 0.5 within 2 %).
    const double wide = focus_cramer_rao_um(scene, +1, 0.0, std::vector<double>{-500.0, 1500.0},
                                            std::vector<std::uint64_t>{40'000, 40'000});
    const double deep = focus_cramer_rao_um(scene, +1, 0.0, std::vector<double>{-500.0, 1500.0},
                                            std::vector<std::uint64_t>{160'000, 160'000});
    EXPECT_NEAR(deep / wide, 0.5, 0.01);
}

// The exchange search scores designs with per-candidate terms precomputed for its equal
// shots; its bound must be the general one (focus_cramer_rao_um) of the same design, for
// both detector kinds and for every number of positions it tried.
TEST(Plan, TheSearchsBoundIsTheGeneralBoundForBothDetectors) {
    const SignalScene counting = SignalScene::reference();
    const SignalScene analog = SignalScene::reference()
                                   .with_laser(Laser(532e-9, 30e-3, 10e-9, 20.0))
                                   .with_detector(AnalogDetector{});
    for (const SignalScene* scene : {&counting, &analog}) {
        PlanOptions o;
        o.budget_shots = scene == &analog ? 6'000 : 120'000;
        o.s0_guess_um = -300.0;
        o.sign = -1;
        o.q_step_m = 0.5e-3;
        o.max_positions = 4;
        const FocusPlan p = plan_focus_scan(*scene, o);
        ASSERT_GE(p.positions_um.size(), 2U);
        const double general =
            focus_cramer_rao_um(*scene, o.sign, o.s0_guess_um, p.positions_um, p.shots);
        EXPECT_NEAR(general, p.expected_sigma_um, 1e-9 * general)
            << (scene == &analog ? "analog" : "photon counting");
        EXPECT_TRUE(std::isfinite(general));
    }
}

TEST(Plan, RejectsBadOptionsByName) {
    const SignalScene scene = SignalScene::reference();
    const auto name_of = [&](PlanOptions o) {
        try {
            (void)plan_focus_scan(scene, o);
        } catch (const ParameterError& e) {
            return e.parameter();
        }
        return std::string("none");
    };
    PlanOptions o;
    o.budget_shots = 10;
    EXPECT_EQ(name_of(o), "plan.budget_shots");
    o = PlanOptions{};
    o.sign = 2;
    EXPECT_EQ(name_of(o), "plan.sign");
    o = PlanOptions{};
    o.q_max_m = o.q_min_m;
    EXPECT_EQ(name_of(o), "plan.q_max_m");
    o = PlanOptions{};
    o.max_positions = 1;
    EXPECT_EQ(name_of(o), "plan.max_positions");
}

TEST(OperatingPoint, ModesGiveTheirQAndTheStagePosition) {
    const Scene optics = Scene::paper_fig6();
    const auto inf = operating_point(optics, 1234.0, +1, TargetRequest{TargetMode::infinity});
    EXPECT_EQ(inf.q_m, 0.0);
    EXPECT_EQ(inf.stage_position_um, 1234.0);
    const auto mc = operating_point(optics, 1234.0, -1, TargetRequest{TargetMode::max_capture});
    const auto q_exact = design::exact_max_capture_q_m(optics.with_q(0.0));
    ASSERT_TRUE(q_exact.has_value());
    EXPECT_EQ(mc.q_m, *q_exact);
    EXPECT_NEAR(mc.stage_position_um, 1234.0 - *q_exact * 1e6, 1e-9);
    ASSERT_TRUE(mc.paper_q_m.has_value());
    // Eq. (21) with Eq. (28) for the Fig. 6 receiver at f = 1.00 m: z_t = 0.45/(2 (1e-3 -
    // 0.09e-3)) = 247.25 m, q = 1.125 f^2/(2 z_t) = 2.275 mm (the paper quotes 2.24 mm, from
    // f = 0.98 m: docs/MODEL.md).
    EXPECT_NEAR(*mc.paper_q_m, 2.275e-3, 0.001e-3);
    ASSERT_TRUE(mc.full_capture_m.has_value());
    const auto given = operating_point(optics, 0.0, +1, TargetRequest{TargetMode::given_q, 1.5e-3});
    EXPECT_NEAR(given.stage_position_um, 1500.0, 1e-9);
    EXPECT_THROW((void)operating_point(optics, 0.0, +1, TargetRequest{TargetMode::given_q, 0.6}),
                 ParameterError);
}

// One spelling per mode, which the tools, the configuration and the API share
// (docs/GLOSSARY.md), and parse_target_mode reads exactly that spelling back.
TEST(TargetMode, NamesRoundTripAndNothingElseParses) {
    const std::vector<std::string> names{"infinity", "max-capture", "dynamic-range", "given-q"};
    ASSERT_EQ(kTargetModes.size(), names.size());
    for (std::size_t i = 0; i < names.size(); ++i) {
        EXPECT_EQ(to_string(kTargetModes[i]), names[i]);
        EXPECT_EQ(parse_target_mode(names[i]), kTargetModes[i]);
    }
    for (const std::string_view other : {"q", "", "Infinity", "max_capture", "given_q", "tophat"})
        EXPECT_FALSE(parse_target_mode(other).has_value()) << other;
}

TEST(OperatingPoint, DynamicRangeModeMeetsTheLimitAtTheLargestQ) {
    const Scene optics = Scene::paper_fig6();
    TargetRequest r{TargetMode::dynamic_range};
    r.window_min_m = 100.0;
    r.window_max_m = 5000.0;
    // Between the dynamic range at q = 0 and at the maximum-capture q.
    const double q_top = *design::exact_max_capture_q_m(optics.with_q(0.0));
    const auto dr = [&](double q) {
        const ExactModel m(optics.with_q(q), ExactOptions{1e-9, true});
        double lo = 1e300;
        double hi = 0.0;
        for (int i = 0; i <= 128; ++i) {
            const double z = 100.0 * std::pow(50.0, i / 128.0);
            const double s = signal_strength(m.at(z).eta, z);
            lo = std::min(lo, s);
            hi = std::max(hi, s);
        }
        return hi / lo;
    };
    r.max_dynamic_range = std::sqrt(dr(0.0) * dr(q_top));
    const auto op = operating_point(optics, 0.0, +1, r);
    ASSERT_TRUE(op.dynamic_range.has_value());
    EXPECT_LE(*op.dynamic_range, r.max_dynamic_range * (1.0 + 1e-12));
    EXPECT_GT(op.q_m, 0.0);
    EXPECT_LT(op.q_m, q_top);
    EXPECT_GT(dr(op.q_m + 0.02e-3), r.max_dynamic_range);  // a little more q breaks the limit
    // A limit below what q = 0 reaches is impossible and says what is reachable.
    r.max_dynamic_range = 1.5;
    try {
        (void)operating_point(optics, 0.0, +1, r);
        ADD_FAILURE() << "no error";
    } catch (const ParameterError& e) {
        EXPECT_EQ(e.parameter(), "target.max_dynamic_range");
        EXPECT_NE(e.allowed().find("smallest dynamic range"), std::string::npos);
    }
}

}  // namespace
}  // namespace lidar::model
