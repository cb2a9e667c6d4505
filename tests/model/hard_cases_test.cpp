// Every hard case of docs/MODEL.md ("Hard cases"): a finite result within the requested tolerance
// (checked against the extended-precision reference) or a clear error; never NaN.
#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "lidar/model/efficiency.hpp"
#include "test_support.hpp"

namespace lidar::model {
namespace {

using test::fig6_with;
using test::within_requested_tolerance;
using BP = BeamProfile;

constexpr double kTol = 1e-10;

Scene scene(double D, double f, double D_o, double d_f, double D_t, double theta,
            const AlignmentValues& a = {}, BP profile = BP::gaussian, double k = 1.0) {
    return Scene(Receiver(D, f, D_o), Fiber(d_f, 0.2), Beam(D_t, theta, profile, k), Alignment(a));
}

TEST(HardCases, AltitudeJustAboveTheFocalLength) {
    const Scene s = Scene::paper_fig6();
    for (const double z : {std::nextafter(1.0, 2.0), 1.0 + 1e-12, 1.0 + 1e-6, 1.001}) {
        EXPECT_TRUE(within_requested_tolerance(s, z, kTol)) << z;
    }
}

TEST(HardCases, AltitudeAtOrBelowTheFocalLengthIsAClearError) {
    const ExactModel m(Scene::paper_fig6());
    for (const double z : {1.0, 0.5, 0.0, -3.0}) {
        try {
            (void)m.at(z);
            ADD_FAILURE() << z;
        } catch (const ParameterError& e) {
            EXPECT_EQ(e.parameter(), "z");
        }
    }
    EXPECT_THROW((void)blur_disk_efficiency(Scene::paper_fig6(), 0.9), ParameterError);
}

TEST(HardCases, ImageExactlyInFocus) {
    // q = 1/512 m, f = 1 m: w/z - q/f vanishes exactly at z = w f/q = 513 m.
    const double q = 1.0 / 512.0;
    const Scene s = fig6_with({.q_m = q});
    const double z = (1.0 + q) / q;
    ASSERT_EQ((1.0 + q) / z - q, 0.0);
    const auto r = ExactModel(s).at(z);
    EXPECT_EQ(r.eta, 1.0);  // sharp image of a 0.0962-m spot: 0.19 mm, inside the core
    EXPECT_EQ(r.path, Path::closed_form);
    // Decentred so that the sharp image straddles the core's edge: an indicator integral.
    const Scene off = fig6_with({.q_m = q, .fiber_dx_m = 5.5e-4}, BP::top_hat);
    EXPECT_TRUE(within_requested_tolerance(off, z, kTol));
    const double eta = ExactModel(off).at(z).eta;
    EXPECT_GT(eta, 0.0);
    EXPECT_LT(eta, 1.0);
    // One ulp either side of focus: continuous.
    EXPECT_NEAR(ExactModel(off).at(std::nextafter(z, 0.0)).eta, eta, 1e-9);
    EXPECT_NEAR(ExactModel(off).at(std::nextafter(z, 1e9)).eta, eta, 1e-9);
}

TEST(HardCases, NoObstructionAndAlmostTotalObstruction) {
    for (const double D_o : {0.0, 0.2, 0.39, 0.4 * (1 - 1e-6)}) {
        const Scene s = scene(0.4, 1.0, D_o, 1e-3, 0.05, 0.09e-3, {.q_m = 2e-3});
        for (const double z : {5.0, 50.0, 200.0, 1000.0}) {
            EXPECT_TRUE(within_requested_tolerance(s, z, kTol)) << D_o << " " << z;
        }
    }
    // As large as the mirror: no light reaches the pupil, so eta is undefined - an error.
    try {
        (void)Receiver(0.4, 1.0, 0.4);
        ADD_FAILURE();
    } catch (const ParameterError& e) {
        EXPECT_EQ(e.parameter(), "D_o");
    }
}

TEST(HardCases, FiberFarSmallerAndFarLargerThanTheBlur) {
    for (const double d_f : {1e-6, 1e-5, 0.05, 0.5}) {
        const Scene s = scene(0.4, 1.0, 0.05, d_f, 0.05, 0.09e-3, {.q_m = 1e-3});
        for (const double z : {2.0, 20.0, 300.0, 1e4}) {
            EXPECT_TRUE(within_requested_tolerance(s, z, kTol)) << d_f << " " << z;
        }
    }
}

TEST(HardCases, BlurExactlyTangentToTheCoreEdge) {
    // Point beam on axis, no obstruction: the blur disk |m| R equals the core radius at
    // m = rho_f/R, i.e. z = w/(rho_f/R + q/f). At and above it eta = 1; just below, the
    // deficit starts from zero like (r - r0)^(3/2).
    const Scene s = scene(0.4, 1.0, 0.0, 1e-3, 0.0, 0.0);
    const double z0 = 1.0 / (0.5e-3 / 0.2);
    EXPECT_EQ(ExactModel(s).at(z0 * (1 + 1e-12)).eta, 1.0);
    EXPECT_NEAR(ExactModel(s).at(z0).eta, 1.0, 1e-12);
    // Just below: the blur disk exceeds the core by 1e-9 in radius, eta = (rho_f/R_b)^2.
    EXPECT_NEAR(ExactModel(s).at(z0 * (1 - 1e-9)).eta, (1 - 1e-9) * (1 - 1e-9), 1e-15);
    // Extended beam whose outermost ray grazes the core edge at z_full, both profiles.
    for (const auto p : {BP::top_hat, BP::gaussian}) {
        const Scene b = fig6_with({.q_m = 2.24e-3}, p);
        const double w = 1.00224;
        const double z_full = w * 0.225 / (0.5e-3 - 0.045e-3 * w + 0.2 * 2.24e-3);
        for (const double z : {z_full, z_full * (1 - 1e-12), z_full * (1 - 1e-7), z_full * (1 + 1e-7)}) {
            EXPECT_TRUE(within_requested_tolerance(b, z, kTol)) << z;
        }
    }
}

TEST(HardCases, ZeroDivergenceAndZeroBeamDiameter) {
    for (const auto& [D_t, theta] : {std::pair{0.0, 0.0}, {0.0, 0.09e-3}, {0.05, 0.0}}) {
        for (const auto p : {BP::top_hat, BP::gaussian}) {
            const Scene s = scene(0.4, 1.0, 0.05, 1e-3, D_t, theta, {.q_m = 2e-3}, p);
            for (const double z : {1.01, 10.0, 100.0, 1e6}) {
                EXPECT_TRUE(within_requested_tolerance(s, z, kTol)) << D_t << " " << theta << " " << z;
            }
        }
    }
    // A point beam is one scatterer: closed form, one evaluation.
    const auto r = ExactModel(scene(0.4, 1.0, 0.05, 1e-3, 0.0, 0.0, {.q_m = 2e-3})).at(100.0);
    EXPECT_EQ(r.path, Path::closed_form);
    EXPECT_EQ(r.evaluations, 1u);
}

TEST(HardCases, VeryLargeAltitude) {
    for (const double q : {-2e-3, 0.0, 2.24e-3, 3e-3}) {
        const Scene s = fig6_with({.q_m = q, .fiber_dx_m = 1e-4});
        EXPECT_TRUE(within_requested_tolerance(s, 1e7, kTol)) << q;
        EXPECT_TRUE(within_requested_tolerance(s, 1e12, kTol)) << q;
    }
    EXPECT_EQ(ExactModel(Scene::paper_fig6()).at(1e7).eta, 1.0);
}

TEST(HardCases, NegativeQ) {
    const Scene s = fig6_with({.q_m = -3e-3});
    for (const double z : {2.0, 30.0, 300.0, 3000.0}) {
        EXPECT_TRUE(within_requested_tolerance(s, z, kTol)) << z;
    }
}

TEST(HardCases, VeryNarrowGaussianInsideAWideTruncation) {
    // 1/e^2 diameter 0.1 mm, truncated at 500 times its radius: the weight lives in a
    // sliver of the support; the model integrates only where the weight is.
    const Scene s = scene(0.4, 1.0, 0.05, 1e-3, 1e-4, 0.0, {.q_m = 2e-3, .fiber_dx_m = 1e-4},
                          BP::gaussian, 500.0);
    for (const double z : {1.2, 10.0, 100.0, 1000.0}) {
        EXPECT_TRUE(within_requested_tolerance(s, z, kTol)) << z;
    }
}

TEST(HardCases, DecentreLargerThanTheCore) {
    for (const double dx : {6e-4, 2e-3, 1e-2}) {
        const Scene s = fig6_with({.q_m = 2.24e-3, .fiber_dx_m = dx});
        for (const double z : {2.0, 10.0, 60.0, 500.0}) {
            EXPECT_TRUE(within_requested_tolerance(s, z, kTol)) << dx << " " << z;
        }
    }
}

TEST(HardCases, InvalidParametersNameThemselves) {
    constexpr double nan = std::numeric_limits<double>::quiet_NaN();
    constexpr double inf = std::numeric_limits<double>::infinity();
    const auto name_of = [](auto build) -> std::string {
        try {
            build();
        } catch (const ParameterError& e) {
            return e.parameter();
        }
        return "<accepted>";
    };
    EXPECT_EQ(name_of([&] { (void)Receiver(nan, 1.0, 0.0); }), "D");
    EXPECT_EQ(name_of([&] { (void)Receiver(0.4, -1.0, 0.0); }), "f");
    EXPECT_EQ(name_of([&] { (void)Receiver(0.4, 1.0, -0.1); }), "D_o");
    EXPECT_EQ(name_of([&] { (void)Fiber(0.0, 0.2); }), "d_f");
    EXPECT_EQ(name_of([&] { (void)Fiber(1e-3, inf); }), "A_n");
    EXPECT_EQ(name_of([&] { (void)Beam(-1.0, 0.0, BP::top_hat); }), "D_t");
    EXPECT_EQ(name_of([&] { (void)Beam(0.0, nan, BP::top_hat); }), "theta");
    EXPECT_EQ(name_of([&] { (void)Beam(0.0, 0.0, BP::gaussian, 0.0); }), "truncation");
    EXPECT_EQ(name_of([&] { (void)Alignment({.q_m = nan}); }), "q");
    EXPECT_EQ(name_of([&] { (void)Alignment({.tilt_y_rad = inf}); }), "tilt_y");
    EXPECT_EQ(name_of([&] { (void)ExactModel(Scene::paper_fig6(), {-1.0}); }), "tolerance");
}

}  // namespace
}  // namespace lidar::model
