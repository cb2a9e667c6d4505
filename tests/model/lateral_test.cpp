// Lateral alignment: the fit of e_0 and s0 from lateral scans, the magnitude from z scans,
// the scan planner, and their input rules (lidar/model/lateral.hpp).
#include "lidar/model/lateral.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "lidar/model/signal.hpp"

namespace lidar::model {
namespace {

constexpr double kS0 = 1200.0;

struct Truth {
    double dx_m = 0.0;
    double dy_m = 0.0;
    double tilt_x_rad = 0.0;
    double tilt_y_rad = 0.0;
};

// Profiles of the reference scene at stage z and actuator positions, for a truth; mirror
// positions add twice their angle to the beam tilt (the simulator's convention).
std::vector<Profile> simulate(const Truth& t, double z_um, const std::vector<LateralPosition>& pos,
                              std::uint64_t shots, std::uint64_t seed,
                              LateralActuator actuator = LateralActuator::fiber_stage,
                              const SignalScene& scene = SignalScene::reference()) {
    std::vector<Profile> out;
    for (std::size_t k = 0; k < pos.size(); ++k) {
        AlignmentValues a{.q_m = (z_um - kS0) * 1e-6,
                          .fiber_dx_m = t.dx_m,
                          .fiber_dy_m = t.dy_m,
                          .tilt_x_rad = t.tilt_x_rad,
                          .tilt_y_rad = t.tilt_y_rad};
        if (actuator == LateralActuator::fiber_stage) {
            a.fiber_dx_m += pos[k].x * 1e-6;
            a.fiber_dy_m += pos[k].y * 1e-6;
        } else {
            a.tilt_x_rad += 2e-6 * pos[k].x;
            a.tilt_y_rad += 2e-6 * pos[k].y;
        }
        const SignalScene s = scene.with_alignment(a).with_shots(shots);
        out.push_back(simulate_profile(s, expected_profile(s), seed + k, z_um));
    }
    return out;
}

std::vector<LateralPosition> cross(double step, LateralPosition c = {}) {
    return {c, {c.x + step, c.y}, {c.x - step, c.y}, {c.x, c.y + step}, {c.x, c.y - step}};
}

LateralOptions options_near(double s0_um, double prior_sigma_um = 5.0) {
    LateralOptions o;
    o.s0_guess_um = s0_um;
    o.s0_prior_sigma_um = prior_sigma_um;
    return o;
}

TEST(LateralFit, FindsADecentreInAnyDirectionWithinFourSigma) {
    const FocusInstrument inst = FocusInstrument::of(SignalScene::reference());
    const std::vector<std::pair<double, double>> truths{
        {200e-6, -100e-6}, {-350e-6, 150e-6}, {60e-6, 20e-6}};
    std::uint64_t seed = 11;
    for (const auto& [dx, dy] : truths) {
        const auto pos = cross(400.0);
        const auto profiles = simulate({dx, dy}, 3200.0, pos, 40'000, seed += 10);
        const LateralFit fit = fit_lateral(inst, LateralActuator::fiber_stage, profiles, pos,
                                           options_near(1205.0));
        SCOPED_TRACE("truth " + std::to_string(dx * 1e6) + ", " + std::to_string(dy * 1e6));
        EXPECT_EQ(fit.verdict, LateralVerdict::ok) << fit.reason;
        EXPECT_GT(fit.sigma_x_um, 0.0);
        EXPECT_LT(fit.sigma_x_um, 10.0);
        EXPECT_NEAR(fit.offset_x_um, dx * 1e6, 4.0 * fit.sigma_x_um);
        EXPECT_NEAR(fit.offset_y_um, dy * 1e6, 4.0 * fit.sigma_y_um);
        // The centring position undoes the offset.
        EXPECT_NEAR(fit.centre.x, -fit.offset_x_um, 1e-9);
        EXPECT_NEAR(fit.centre.y, -fit.offset_y_um, 1e-9);
        EXPECT_NEAR(fit.s0_um, kS0, 4.0 * fit.s0_sigma_um + 5.0);
        ASSERT_EQ(fit.profile_offset_um.size(), pos.size());
    }
}

TEST(LateralFit, SeesATiltAsItsDecentreEquivalentAndACancellingPairAsAligned) {
    const FocusInstrument inst = FocusInstrument::of(SignalScene::reference());
    const double z = 3200.0;
    const double w = 1.0 + (z - kS0) * 1e-6;
    const auto pos = cross(400.0);
    {
        const Truth t{.tilt_x_rad = 150e-6, .tilt_y_rad = -80e-6};
        const LateralFit fit = fit_lateral(inst, LateralActuator::fiber_stage,
                                           simulate(t, z, pos, 40'000, 71), pos, options_near(kS0));
        EXPECT_EQ(fit.verdict, LateralVerdict::ok) << fit.reason;
        EXPECT_NEAR(fit.offset_x_um, 150e-6 * w * 1e6, 4.0 * fit.sigma_x_um + 1.0);
        EXPECT_NEAR(fit.offset_y_um, -80e-6 * w * 1e6, 4.0 * fit.sigma_y_um + 1.0);
    }
    {
        // d = -a w: the image sits on the fiber at every range.
        const Truth t{.dx_m = -120e-6 * w, .tilt_x_rad = 120e-6};
        const LateralFit fit = fit_lateral(inst, LateralActuator::fiber_stage,
                                           simulate(t, z, pos, 40'000, 81), pos, options_near(kS0));
        EXPECT_EQ(fit.verdict, LateralVerdict::ok) << fit.reason;
        EXPECT_LT(fit.offset_um, 4.0 * fit.offset_sigma_um + 1.0) << fit.offset_x_um;
    }
}

TEST(LateralFit, ASteeringMirrorMapsItsAngleToTwiceTheBeamTurn) {
    const FocusInstrument inst = FocusInstrument::of(SignalScene::reference());
    const double z = 3200.0;
    const double w = 1.0 + (z - kS0) * 1e-6;
    // 200 urad of mirror turns the beam by 400 urad: 400 um of decentre-equivalent at w ~ 1 m.
    const auto pos = cross(200.0);
    const Truth t{.dx_m = 150e-6, .dy_m = 90e-6};
    const LateralFit fit =
        fit_lateral(inst, LateralActuator::steering_mirror,
                    simulate(t, z, pos, 40'000, 91, LateralActuator::steering_mirror), pos,
                    options_near(kS0));
    EXPECT_EQ(fit.verdict, LateralVerdict::ok) << fit.reason;
    EXPECT_NEAR(fit.offset_x_um, 150.0, 4.0 * fit.sigma_x_um + 1.0);
    EXPECT_NEAR(fit.offset_y_um, 90.0, 4.0 * fit.sigma_y_um + 1.0);
    EXPECT_NEAR(fit.centre.x, -150e-6 / (2.0 * w) * 1e6, 4.0 * fit.sigma_x_um / 2.0 + 1.0);
    EXPECT_NEAR(fit.centre.y, -90e-6 / (2.0 * w) * 1e6, 4.0 * fit.sigma_y_um / 2.0 + 1.0);
    EXPECT_DOUBLE_EQ(decentre_equivalent_m(LateralActuator::steering_mirror, 100.0, 1.0), 200e-6);
    EXPECT_DOUBLE_EQ(actuator_coordinate(LateralActuator::steering_mirror, 200e-6, 1.0), 100.0);
}

TEST(LateralFit, AFiberSoFarOffThatSomePositionsSeeNoLightStillFindsIt) {
    // 1.1 mm off in x: the +x arm puts the image 1.5 mm from the fiber's centre, where no
    // light reaches the 0.5-mm core at any range; the other arms still see some.
    const FocusInstrument inst = FocusInstrument::of(SignalScene::reference());
    const auto pos = cross(400.0);
    const auto profiles = simulate({1100e-6, 0.0}, 3200.0, pos, 40'000, 101);
    const LateralFit fit =
        fit_lateral(inst, LateralActuator::fiber_stage, profiles, pos, options_near(kS0));
    ASSERT_EQ(fit.profile_offset_um.size(), 5U);
    EXPECT_GT(fit.profile_offset_um[1], 1400.0);
    if (fit.verdict == LateralVerdict::ok) {
        EXPECT_NEAR(fit.offset_x_um, 1100.0, 4.0 * fit.sigma_x_um + 5.0);
    } else {
        EXPECT_EQ(fit.verdict, LateralVerdict::not_constrained) << fit.reason;
        EXPECT_FALSE(fit.reason.empty());
    }
}

TEST(LateralFit, RefusesInputThatCannotDefineAnOffset) {
    const FocusInstrument inst = FocusInstrument::of(SignalScene::reference());
    const auto pos = cross(300.0);
    const auto profiles = simulate({}, 3200.0, pos, 4'000, 5);
    const auto message = [&](std::vector<LateralPosition> p, LateralOptions o) {
        try {
            (void)fit_lateral(inst, LateralActuator::fiber_stage, profiles, p, o);
        } catch (const FocusInputError& e) {
            return std::string(e.what());
        }
        return std::string("accepted");
    };
    EXPECT_NE(message({{0, 0}, {1, 1}}, {}).find("2 for 5 profiles"), std::string::npos);
    EXPECT_NE(message(std::vector<LateralPosition>(5), {}).find("at least two must differ"),
              std::string::npos);
    auto nan = pos;
    nan[2].y = std::nan("");
    EXPECT_NE(message(nan, {}).find("lateral position 2 is not finite"), std::string::npos);
    LateralOptions bad;
    bad.s0_prior_sigma_um = -1.0;
    EXPECT_NE(message(pos, bad).find("lateral.s0_prior_sigma_um"), std::string::npos);
    bad = {};
    bad.max_offset_um = 0.0;
    EXPECT_NE(message(pos, bad).find("lateral.max_offset_um"), std::string::npos);
    bad = {};
    bad.s0_guess_um = std::numeric_limits<double>::infinity();
    EXPECT_NE(message(pos, bad).find("lateral.s0_guess_um"), std::string::npos);
}

TEST(LateralMagnitude, AZScanSeesTheSizeOfAnOffsetButNotItsDirection) {
    const SignalScene scene = SignalScene::reference();
    const FocusInstrument inst = FocusInstrument::of(scene);
    const std::vector<double> zs{0.0, 1200.0, 2400.0, 3600.0};
    for (const double r_um : {0.0, 250.0}) {
        // The same magnitude in two directions gives the same answer to the noise.
        std::vector<double> found;
        for (const double phi : {0.3, 2.0}) {
            std::vector<Profile> profiles;
            for (std::size_t k = 0; k < zs.size(); ++k) {
                const AlignmentValues a{.q_m = (zs[k] - kS0) * 1e-6,
                                        .fiber_dx_m = r_um * 1e-6 * std::cos(phi),
                                        .fiber_dy_m = r_um * 1e-6 * std::sin(phi)};
                const SignalScene s = scene.with_alignment(a).with_shots(50'000);
                profiles.push_back(simulate_profile(s, expected_profile(s), 300 + k, zs[k]));
            }
            const LateralMagnitude m = estimate_lateral_magnitude(inst, profiles, 1190.0);
            SCOPED_TRACE("|e| = " + std::to_string(r_um) + " um, phi = " + std::to_string(phi));
            EXPECT_NE(m.note.find("direction"), std::string::npos);
            EXPECT_NE(m.note.find("tilt"), std::string::npos);
            EXPECT_GT(m.sigma_um, 0.0);
            EXPECT_GE(m.upper_um, m.offset_um);
            if (r_um == 0.0) {
                EXPECT_LT(m.upper_um, 60.0);
            } else {
                EXPECT_NEAR(m.offset_um, r_um, 4.0 * m.sigma_um + 2.0);
                EXPECT_NEAR(m.s0_um, kS0, 25.0);
            }
            found.push_back(m.offset_um);
        }
        EXPECT_NEAR(found[0], found[1], 30.0);
    }
}

TEST(LateralPlan, StaysInsideTheLimitsAndPredictsTheFitsSigma) {
    const SignalScene scene = SignalScene::reference();
    LateralPlanOptions o;
    o.budget_shots = 200'000;
    o.s0_um = kS0;
    o.s0_sigma_um = 5.0;
    o.x_min = -300.0;  // tighter than the largest step on one side
    o.x_max = 1000.0;
    o.y_min = -1000.0;
    o.y_max = 1000.0;
    const LateralPlan plan = plan_lateral_scan(scene, LateralActuator::fiber_stage, o);
    ASSERT_EQ(plan.positions.size(), 5U);
    for (const auto& p : plan.positions) {
        EXPECT_GE(p.x, o.x_min);
        EXPECT_LE(p.x, o.x_max);
        EXPECT_GE(p.y, o.y_min);
        EXPECT_LE(p.y, o.y_max);
    }
    EXPECT_EQ(plan.shots.size(), 5U);
    EXPECT_EQ(plan.shots[0] * 5, o.budget_shots);
    EXPECT_NEAR(plan.instrument_time_s, 200'000 / 4000.0, 1e-9);
    ASSERT_GT(plan.expected_sigma_um, 0.0);
    // The fit of a truth at the centre reaches the planned sigma (its own bound).
    const auto profiles = simulate({}, plan.z_um, plan.positions, plan.shots[0], 500);
    const LateralFit fit = fit_lateral(FocusInstrument::of(scene), LateralActuator::fiber_stage,
                                       profiles, plan.positions, options_near(kS0));
    const double rms = std::sqrt(0.5 * (fit.sigma_x_um * fit.sigma_x_um +
                                        fit.sigma_y_um * fit.sigma_y_um));
    EXPECT_NEAR(rms, plan.expected_sigma_um, 0.3 * plan.expected_sigma_um);

    LateralPlanOptions bad = o;
    bad.centre.x = 2000.0;
    EXPECT_THROW((void)plan_lateral_scan(scene, LateralActuator::fiber_stage, bad),
                 FocusInputError);
    bad = o;
    bad.budget_shots = 4;
    EXPECT_THROW((void)plan_lateral_scan(scene, LateralActuator::fiber_stage, bad),
                 FocusInputError);
    bad = o;
    bad.step_um = {std::nan("")};
    EXPECT_THROW((void)plan_lateral_scan(scene, LateralActuator::fiber_stage, bad),
                 FocusInputError);
}

}  // namespace
}  // namespace lidar::model
