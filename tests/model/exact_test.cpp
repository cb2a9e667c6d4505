// The exact capture efficiency: accuracy against the extended-precision reference, the
// honesty of its error estimate, the path each scene takes, and physical invariances.
#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "lidar/model/design.hpp"
#include "lidar/model/efficiency.hpp"
#include "test_support.hpp"

namespace lidar::model {
namespace {

using test::fig6_with;
using test::NamedScene;
using test::within_requested_tolerance;

const std::vector<double> kAltitudes{1.5, 3.0, 8.0, 20.0, 45.0, 80.0, 150.0, 230.0, 249.0,
                                     400.0, 447.4, 900.0, 3000.0, 1e5};

std::vector<NamedScene> scenes() {
    using BP = BeamProfile;
    return {
        {"fig6", Scene::paper_fig6()},
        {"fig6 top-hat", fig6_with({.q_m = 2.24e-3}, BP::top_hat)},
        {"infinity focus", fig6_with({})},
        {"q negative", fig6_with({.q_m = -1.5e-3})},
        {"q large", fig6_with({.q_m = 8e-3})},
        {"decentred fiber", fig6_with({.q_m = 2.24e-3, .fiber_dx_m = 3e-4, .fiber_dy_m = -1e-4})},
        {"decentred top-hat", fig6_with({.q_m = 1e-3, .fiber_dx_m = 4e-4}, BP::top_hat)},
        {"tilted beam", fig6_with({.q_m = 2.24e-3, .tilt_x_rad = 2e-4})},
        {"biaxial offset", fig6_with({.q_m = 2.24e-3, .offset_x_m = 0.3})},
        {"biaxial top-hat", fig6_with({.q_m = 0.0, .tilt_y_rad = -1e-4, .offset_y_m = 0.25}, BP::top_hat)},
        {"narrow gaussian", fig6_with({.q_m = 2.24e-3, .fiber_dy_m = 2e-4}, BP::gaussian, 3.0)},
        {"wide truncation", fig6_with({.q_m = 2.24e-3, .tilt_x_rad = 1e-4}, BP::gaussian, 8.0)},
        {"no obstruction", Scene(Receiver(0.4, 1.0, 0.0), Fiber(1e-3, 0.2),
                                 Beam(0.05, 0.09e-3, BP::gaussian), Alignment({.q_m = 2e-3}))},
        {"cone matters", Scene(Receiver(0.4, 0.9, 0.05), Fiber(1e-3, 0.2),
                               Beam(0.05, 0.09e-3, BP::gaussian), Alignment({.q_m = 1e-3}))},
        {"cone + decentre", Scene(Receiver(0.4, 0.9, 0.05), Fiber(1e-3, 0.2),
                                  Beam(0.05, 0.09e-3, BP::top_hat),
                                  Alignment({.q_m = 1e-3, .fiber_dx_m = 2e-4}))},
    };
}

TEST(Exact, MeetsEveryRequestedToleranceWithAnHonestEstimate) {
    for (const auto& [name, scene] : scenes()) {
        const bool slow = std::string(name).starts_with("cone");
        for (const double tol : {0.1, 1e-2, 1e-3, 1e-4, 1e-6, 1e-8, 1e-10, 1e-12}) {
            if (slow && tol < 1e-8) continue;  // nested 2-D path: kept for the benchmark
            for (const double z : kAltitudes) {
                EXPECT_TRUE(within_requested_tolerance(scene, z, tol)) << name << " tol " << tol;
            }
        }
    }
}

TEST(Exact, AlignedSceneTakesOnlyClosedFormsAndOneDimensionalIntegrals) {
    const ExactModel m(Scene::paper_fig6());
    std::vector<double> grid;
    for (int i = 1; i <= 4096; ++i) grid.push_back(3.75 * i);
    const auto res = m.on_grid(grid);
    const double z_full = *design::exact_critical_altitudes(Scene::paper_fig6()).z_full_m;
    std::size_t quadrature = 0;
    for (std::size_t i = 0; i < grid.size(); ++i) {
        const auto& r = res[i];
        EXPECT_FALSE(r.cone_applied);  // f/D = 2.5 > 2.449 (Eq. 27): the cone never matters
        if (grid[i] >= z_full) {
            EXPECT_EQ(r.path, Path::closed_form) << grid[i];
            EXPECT_EQ(r.evaluations, 0u);
            EXPECT_EQ(r.eta, 1.0);
        } else {
            EXPECT_EQ(r.path, Path::radial_1d) << grid[i];
            ++quadrature;
        }
        EXPECT_EQ(r.eta, m.at(grid[i]).eta);
    }
    EXPECT_EQ(quadrature, 66u);  // 3.75 m .. 247.5 m
}

TEST(Exact, PathsFollowTheScene) {
    const double z = 120.0;
    EXPECT_EQ(ExactModel(fig6_with({.fiber_dx_m = 2e-4}, BeamProfile::top_hat)).at(z).path,
              Path::offset_1d);
    // Gaussian whose truncation edge matters, off centre: the arc weight needs quadrature.
    EXPECT_EQ(ExactModel(fig6_with({.fiber_dx_m = 2e-4})).at(z).path, Path::nested_2d);
    // Wide truncation: the Gaussian's edge carries < 1e-13 of the weight; W is a Bessel
    // closed form and the integral stays 1-D.
    EXPECT_EQ(ExactModel(fig6_with({.fiber_dx_m = 2e-4}, BeamProfile::gaussian, 6.0)).at(z).path,
              Path::offset_1d);
    // Far decentre: no ray reaches the core.
    const auto far = ExactModel(fig6_with({.fiber_dx_m = 0.05})).at(z);
    EXPECT_EQ(far.path, Path::closed_form);
    EXPECT_EQ(far.eta, 0.0);
}

TEST(Exact, PiecesBoundedBelowTheToleranceCostNoQuadrature) {
    // Fig. 6 at 20 m: eta ~ 1e-4. Asked to 1e-2, the bound F <= fiber/ring area times the
    // closed-form beam mass already settles it; asked to 1e-10, it must integrate.
    const Scene scene = Scene::paper_fig6();
    const double truth = static_cast<double>(exact_efficiency_extended(scene, 20.0, 1e-16L, true).eta);
    const auto loose = ExactModel(scene, ExactOptions{1e-2, true}).at(20.0);
    EXPECT_EQ(loose.evaluations, 0U);
    EXPECT_EQ(loose.path, Path::closed_form);
    EXPECT_LE(std::abs(loose.eta - truth), loose.error_estimate);
    EXPECT_LE(loose.error_estimate, 1e-2);
    const auto tight = ExactModel(scene, ExactOptions{1e-10, true}).at(20.0);
    EXPECT_EQ(tight.path, Path::radial_1d);
    EXPECT_GT(tight.evaluations, 0U);
    EXPECT_NEAR(tight.eta, truth, 1e-10);
}

TEST(Exact, AcceptanceConeIsEvaluatedOnlyWhereItCanMatter) {
    // f/D = 2.25 < 2.449: the marginal ray lies outside the NA-0.2 cone.
    const Scene fast(Receiver(0.4, 0.9, 0.05), Fiber(1e-3, 0.2), Beam(0.05, 0.09e-3, BeamProfile::gaussian),
                     Alignment({.q_m = 1e-3}));
    // In the near field the core takes rays from the pupil's centre only, so the cut
    // evaluated there changes nothing; in the far field it removes the pupil's rim.
    const auto near_with = ExactModel(fast).at(100.0);
    const auto near_without = ExactModel(fast, {1e-10, false}).at(100.0);
    EXPECT_TRUE(near_with.cone_applied);
    EXPECT_NEAR(near_with.eta, near_without.eta, 1e-10);
    const auto with = ExactModel(fast).at(1000.0);
    const auto without = ExactModel(fast, {1e-10, false}).at(1000.0);
    EXPECT_TRUE(with.cone_applied);
    EXPECT_FALSE(without.cone_applied);
    EXPECT_EQ(without.eta, 1.0);
    EXPECT_NEAR(with.eta, 0.8428, 1e-3);  // ray trace: 0.84273 +- 0.00018
    // NA 0.5 holds every ray of this receiver: the cut is skipped and changes nothing.
    const Scene wide(Receiver(0.4, 0.9, 0.05), Fiber(1e-3, 0.5), Beam(0.05, 0.09e-3, BeamProfile::gaussian),
                     Alignment({.q_m = 1e-3}));
    const auto w1 = ExactModel(wide).at(100.0);
    EXPECT_EQ(ExactModel(wide).at(1000.0).eta, 1.0);
    EXPECT_FALSE(w1.cone_applied);
    EXPECT_EQ(w1.eta, near_without.eta);
}

TEST(Exact, DecentreInXAndYAreEquivalent) {
    for (const double z : {30.0, 120.0, 600.0}) {
        const double ex = ExactModel(fig6_with({.q_m = 1e-3, .fiber_dx_m = 3e-4})).at(z).eta;
        const double ey = ExactModel(fig6_with({.q_m = 1e-3, .fiber_dy_m = -3e-4})).at(z).eta;
        EXPECT_NEAR(ex, ey, 2e-10) << z;
    }
}

TEST(Exact, FiberDecentreEqualsTheBeamOffsetThatMovesItsImageAlike) {
    // A core at c_f sees what a centred core sees of a beam moved by c_f z/w: the beam
    // centre enters only through c_b - s*, s* = -c_f z/w.
    const double z = 150.0;
    const double q = 2.24e-3;
    const double w = 1.0 + q;
    for (const auto profile : {BeamProfile::top_hat, BeamProfile::gaussian}) {
        const double a = ExactModel(fig6_with({.q_m = q, .fiber_dx_m = 2.5e-4}, profile)).at(z).eta;
        const double b =
            ExactModel(fig6_with({.q_m = q, .offset_x_m = 2.5e-4 * z / w}, profile)).at(z).eta;
        const double c = ExactModel(fig6_with({.q_m = q, .tilt_x_rad = 2.5e-4 / w}, profile)).at(z).eta;
        EXPECT_NEAR(a, b, 2e-10);
        EXPECT_NEAR(a, c, 2e-10);
    }
}

TEST(Exact, MisalignmentNeverRaisesFullCaptureAndCostsFarRangeLight) {
    const auto aligned = ExactModel(Scene::paper_fig6());
    const auto off = ExactModel(fig6_with({.q_m = 2.24e-3, .fiber_dx_m = 3e-4}));
    for (const double z : {300.0, 1000.0, 5000.0}) {
        EXPECT_EQ(aligned.at(z).eta, 1.0);
        EXPECT_LT(off.at(z).eta, 1.0) << z;
    }
}

TEST(Exact, EfficiencyGrowsThroughTheNearField) {
    // Fig. 6: eta rises monotonically from the lowest altitudes to full capture.
    const ExactModel m(Scene::paper_fig6());
    double prev = 0.0;
    for (double z = 1.5; z < 260.0; z *= 1.05) {
        const double eta = m.at(z).eta;
        EXPECT_GE(eta, prev) << z;
        prev = eta;
    }
}

TEST(Exact, FigureSixStatements) {
    // "The capture efficiency falls below 0.01 at 50 m, but the z^2 factor boosts the
    // simulated output signal strength to approximately 3.5."
    const ExactModel m(Scene::paper_fig6());
    const double eta50 = m.at(50.0).eta;
    EXPECT_LT(eta50, 0.01);
    EXPECT_NEAR(signal_strength(eta50, 50.0), 3.5, 0.25);
    EXPECT_EQ(signal_strength(1.0, 1000.0), 1.0);
}

TEST(Exact, RejectsBadToleranceAndAltitude) {
    EXPECT_THROW(ExactModel(Scene::paper_fig6(), {0.0}), ParameterError);
    EXPECT_THROW(ExactModel(Scene::paper_fig6(), {std::nan("")}), ParameterError);
    EXPECT_THROW(ExactModel(Scene::paper_fig6(), {0.5}), ParameterError);
    const ExactModel m(Scene::paper_fig6());
    EXPECT_THROW((void)m.at(1.0), ParameterError);
    const std::vector<double> grid{10.0, 0.5};
    EXPECT_THROW((void)m.on_grid(grid), ParameterError);
}

}  // namespace
}  // namespace lidar::model
