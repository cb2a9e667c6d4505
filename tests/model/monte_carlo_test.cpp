// Tests of the Monte Carlo ray trace (lidar/model/monte_carlo.hpp): reproducibility, the
// statistics of its estimator, closed-form cases derived by hand, option validation, and
// the acceptance test against the exact geometric model (lidar/model/efficiency.hpp).
//
// Tolerances. Every statistical comparison allows 4 standard errors: a correct tracer
// fails one such comparison with probability 6e-5, so about 30 of them fail together with
// probability below 0.2%; and since every run is seeded, a passing comparison passes for
// ever. Comparisons of one standard error with another allow the estimator's own noise
// (relative 1/sqrt(2 (N-1)) for N beam points), again at about 3-4 of its sigmas.
#include "lidar/model/monte_carlo.hpp"

#include <ostream>

#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include "lidar/model/efficiency.hpp"
#include "lidar/model/parameters.hpp"

namespace lidar::model {
namespace {

// A scene written as numbers; the defaults are the paper's Fig. 6 scene.
struct SceneSpec {
    double D_m = 0.40;
    double f_m = 1.00;
    double D_o_m = 0.05;
    double d_f_m = 1e-3;
    double A_n = 0.2;
    double D_t_m = 0.05;
    double theta_rad = 0.09e-3;
    BeamProfile profile = BeamProfile::gaussian;
    double truncation = 1.0;
    AlignmentValues alignment{.q_m = 2.24e-3};
};

Scene build(const SceneSpec& s) {
    return Scene(Receiver(s.D_m, s.f_m, s.D_o_m), Fiber(s.d_f_m, s.A_n),
                 Beam(s.D_t_m, s.theta_rad, s.profile, s.truncation), Alignment(s.alignment));
}

// A point beam (D_t = theta = 0) on the axis, fiber at the infinity focus: every
// scatterer images to the axis, and the ray fan is a blur disk (or annulus) of radius
// R_b = |1 - w/v| R = R f/z, centred on the axis.
SceneSpec point_beam(double D_o_m) {
    SceneSpec s;
    s.D_o_m = D_o_m;
    s.D_t_m = 0.0;
    s.theta_rad = 0.0;
    s.profile = BeamProfile::top_hat;
    s.alignment = AlignmentValues{};
    return s;
}

// Area of the intersection of two disks of radii r1 and r2 whose centres are d apart.
double disk_overlap_area(double r1, double r2, double d) {
    if (d >= r1 + r2) return 0.0;
    const double r_min = std::min(r1, r2);
    if (d <= std::abs(r1 - r2)) return std::numbers::pi * r_min * r_min;
    const double a1 = std::acos((d * d + r1 * r1 - r2 * r2) / (2.0 * d * r1));
    const double a2 = std::acos((d * d + r2 * r2 - r1 * r1) / (2.0 * d * r2));
    const double kite =
        0.5 * std::sqrt((-d + r1 + r2) * (d + r1 - r2) * (d - r1 + r2) * (d + r1 + r2));
    return r1 * r1 * a1 + r2 * r2 * a2 - kite;
}

// |mc.eta - reference| <= k (SE + reference_error): the tracer's statistical error plus
// the reference's own error bound (negligible for the closed forms and the exact model).
::testing::AssertionResult agrees_within_sigmas(const MonteCarloResult& mc, double reference,
                                                double reference_error, double k_sigma = 4.0) {
    const double allowed = k_sigma * mc.standard_error + reference_error;
    const double deviation = std::abs(mc.eta - reference);
    if (deviation <= allowed) return ::testing::AssertionSuccess();
    return ::testing::AssertionFailure()
           << "eta = " << mc.eta << " +- " << mc.standard_error << ", reference " << reference
           << " +- " << reference_error << ": off by " << deviation / mc.standard_error
           << " standard errors (allowed " << k_sigma << ")";
}

MonteCarloOptions rays(std::uint64_t beam_points, std::uint64_t mirror_points,
                       std::uint64_t seed = 1, bool acceptance_cone = true) {
    return MonteCarloOptions{.beam_points = beam_points,
                             .mirror_points = mirror_points,
                             .seed = seed,
                             .acceptance_cone = acceptance_cone};
}

// ---------------------------------------------------------------------------------------
// Reproducibility

TEST(MonteCarloTrace, SameSeedGivesBitIdenticalResults) {
    SceneSpec spec;  // misaligned, Gaussian, with a fast receiver so the cone test runs too
    spec.f_m = 0.6;
    spec.alignment = AlignmentValues{.q_m = 1e-3, .fiber_dx_m = 1e-4, .tilt_x_rad = 2e-5};
    const Scene scene = build(spec);
    const MonteCarloOptions options = rays(300, 3000, 12345);
    const MonteCarloResult a = trace_efficiency(scene, 150.0, options);
    const MonteCarloResult b = trace_efficiency(scene, 150.0, options);
    EXPECT_EQ(std::bit_cast<std::uint64_t>(a.eta), std::bit_cast<std::uint64_t>(b.eta));
    EXPECT_EQ(std::bit_cast<std::uint64_t>(a.standard_error),
              std::bit_cast<std::uint64_t>(b.standard_error));
    EXPECT_EQ(a.rays, b.rays);
}

// Pins the generator, the sampling order and the arithmetic: the same seed must give the
// same number on every platform and in every later version, or published runs cannot be
// repeated. If an intended change of the method moves these values, update them and say
// so in the change log.
TEST(MonteCarloTrace, PinnedResultForAFixedSeed) {
    const MonteCarloResult r = trace_efficiency(Scene::paper_fig6(), 100.0, rays(20, 500, 7));
    EXPECT_EQ(r.rays, 10000U);
    EXPECT_EQ(std::bit_cast<std::uint64_t>(r.eta), 0x3fb802de03b4c856U) << r.eta;
    EXPECT_EQ(std::bit_cast<std::uint64_t>(r.standard_error), 0x3f6ca95b71f4b10dU)
        << r.standard_error;
}

TEST(MonteCarloTrace, DifferentSeedsDifferButAgreeStatistically) {
    const Scene scene = Scene::paper_fig6();
    const MonteCarloResult a = trace_efficiency(scene, 120.0, rays(400, 2500, 1));
    const MonteCarloResult b = trace_efficiency(scene, 120.0, rays(400, 2500, 2));
    EXPECT_NE(a.eta, b.eta);
    const double sigma = std::hypot(a.standard_error, b.standard_error);
    EXPECT_LE(std::abs(a.eta - b.eta), 4.0 * sigma) << a.eta << " vs " << b.eta;
}

// ---------------------------------------------------------------------------------------
// The estimator's standard error

// The standard error must describe the real seed-to-seed scatter. 40 seeds: the sample
// standard deviation has a relative noise of 1/sqrt(2*39) = 11%, so [0.65, 1.45] is about
// 3.5 of its sigmas either side.
TEST(MonteCarloTrace, StandardErrorMatchesSeedToSeedScatter) {
    const Scene scene = Scene::paper_fig6();
    constexpr int kSeeds = 40;
    double sum = 0.0;
    double sum_sq = 0.0;
    double sum_se2 = 0.0;
    for (int k = 0; k < kSeeds; ++k) {
        const MonteCarloResult r =
            trace_efficiency(scene, 150.0, rays(100, 1000, 1000 + static_cast<std::uint64_t>(k)));
        sum += r.eta;
        sum_sq += r.eta * r.eta;
        sum_se2 += r.standard_error * r.standard_error;
    }
    const double mean = sum / kSeeds;
    const double scatter = std::sqrt((sum_sq - kSeeds * mean * mean) / (kSeeds - 1));
    const double typical_se = std::sqrt(sum_se2 / kSeeds);
    EXPECT_GT(scatter / typical_se, 0.65);
    EXPECT_LT(scatter / typical_se, 1.45);
}

// 16 times the rays, a quarter of the error. For a point beam all beam points are alike
// and the error is binomial, so more mirror points help; for an extended beam the
// between-point spread dominates, so the test scales the beam points (variance ~ 1/N).
// The ratio of two estimated errors with N >= 200 points is noisy to about 6%: band
// [3.2, 5] around 4.
TEST(MonteCarloTrace, StandardErrorShrinksAsOneOverRootRays) {
    const Scene point = build(point_beam(0.05));
    const MonteCarloResult few = trace_efficiency(point, 300.0, rays(200, 500));
    const MonteCarloResult many = trace_efficiency(point, 300.0, rays(200, 8000));
    ASSERT_GT(many.standard_error, 0.0);
    EXPECT_GT(few.standard_error / many.standard_error, 3.2);
    EXPECT_LT(few.standard_error / many.standard_error, 5.0);

    const Scene fig6 = Scene::paper_fig6();
    const MonteCarloResult coarse = trace_efficiency(fig6, 150.0, rays(250, 400));
    const MonteCarloResult fine = trace_efficiency(fig6, 150.0, rays(4000, 400));
    ASSERT_GT(fine.standard_error, 0.0);
    EXPECT_GT(coarse.standard_error / fine.standard_error, 3.2);
    EXPECT_LT(coarse.standard_error / fine.standard_error, 5.0);
}

TEST(MonteCarloTrace, OneBeamPointUsesTheBinomialError) {
    const Scene scene = build(point_beam(0.0));
    const MonteCarloResult r = trace_efficiency(scene, 200.0, rays(1, 40000));
    ASSERT_GT(r.eta, 0.0);
    EXPECT_DOUBLE_EQ(r.standard_error, std::sqrt(r.eta * (1.0 - r.eta) / 40000.0));
}

// ---------------------------------------------------------------------------------------
// Closed-form cases

// Fig. 6 scene at 2000 m: the blur (radius 0.35 mm) plus the beam image (0.06 mm) lies
// inside the 0.5-mm core, and the marginal slope 0.200 is inside the cone (0.204): every
// ray is captured, so eta is exactly 1 and there is no statistical error.
TEST(MonteCarloTrace, Fig6FullCaptureAt2000m) {
    const MonteCarloResult r = trace_efficiency(Scene::paper_fig6(), 2000.0);
    EXPECT_EQ(r.eta, 1.0);
    EXPECT_EQ(r.standard_error, 0.0);
    EXPECT_EQ(r.rays, 20'000'000U);  // the paper's 200 x 1e5
}

TEST(MonteCarloTrace, FiberDecentredByFiveCentimetresCapturesNothing) {
    SceneSpec spec;
    spec.alignment.fiber_dx_m = 0.05;
    const MonteCarloResult r = trace_efficiency(build(spec), 2000.0, rays(200, 5000));
    EXPECT_EQ(r.eta, 0.0);
    EXPECT_EQ(r.standard_error, 0.0);
}

TEST(MonteCarloTrace, NoRayReachingTheAnnulusGivesZeroWithoutError) {
    // D_o = 0.9999 D drops a ray with probability 0.9998; seed 3 drops all 10 rays, so no
    // light reaches the annulus: the estimate is defined as 0 with standard error 0.
    SceneSpec spec;
    spec.D_o_m = 0.39996;
    const MonteCarloResult r = trace_efficiency(build(spec), 500.0, rays(1, 10, 3));
    EXPECT_EQ(r.rays, 10U);
    EXPECT_EQ(r.eta, 0.0);
    EXPECT_EQ(r.standard_error, 0.0);
}

// Point beam, no obstruction, q = 0: the blur disk has radius R f/z = 0.2 mm at 1000 m,
// inside the 0.5-mm core.
TEST(MonteCarloTrace, PointBeamBlurDiskInsideTheCore) {
    const MonteCarloResult r = trace_efficiency(build(point_beam(0.0)), 1000.0, rays(50, 4000));
    EXPECT_EQ(r.eta, 1.0);
    EXPECT_EQ(r.standard_error, 0.0);
}

// Blur disk of radius 1 mm at 200 m over the centred 0.5-mm core: eta = (r_f/R_b)^2 =
// 0.25, the paper's Eq. (33) exactly.
TEST(MonteCarloTrace, PointBeamBlurDiskLargerThanTheCore) {
    const MonteCarloResult r = trace_efficiency(build(point_beam(0.0)), 200.0, rays(100, 20000));
    EXPECT_TRUE(agrees_within_sigmas(r, 0.25, 0.0));
}

// Blur disk of radius 0.4 mm at 500 m, core decentred by 0.6 mm: eta = lens area / disk.
TEST(MonteCarloTrace, PointBeamBlurDiskPartlyOverlappingADecentredCore) {
    SceneSpec spec = point_beam(0.0);
    spec.alignment.fiber_dx_m = 0.36e-3;
    spec.alignment.fiber_dy_m = 0.48e-3;  // |decentre| = 0.6 mm
    const double R_b = 0.2 * 1.0 / 500.0;
    const double expected = disk_overlap_area(R_b, 0.5e-3, 0.6e-3) / (std::numbers::pi * R_b * R_b);
    const MonteCarloResult r = trace_efficiency(build(spec), 500.0, rays(100, 20000));
    EXPECT_TRUE(agrees_within_sigmas(r, expected, 1e-15));
}

// Obstruction D_o = 10 cm: the fan at 200 m is an annulus of radii 1 mm and 0.25 mm, and
// the core keeps (0.5^2 - 0.25^2)/(1^2 - 0.25^2) = 0.2 of it.
TEST(MonteCarloTrace, PointBeamBlurAnnulusOverTheCore) {
    const MonteCarloResult r = trace_efficiency(build(point_beam(0.10)), 200.0, rays(100, 20000));
    EXPECT_TRUE(agrees_within_sigmas(r, 0.2, 1e-15));
}

// A receiver faster than the fiber's matched f-number (f/D = 1.5 < 2.45, Eq. 27) with a
// core large enough for the whole blur: only the cone cuts. A ray through pupil radius rho
// has slope rho/v, so the cone keeps rho <= v tan(asin A_n) of the annulus.
TEST(MonteCarloTrace, ConeCutOfAFastReceiver) {
    SceneSpec spec = point_beam(0.05);
    spec.f_m = 0.6;
    const Scene scene = build(spec);
    const double z = 1000.0;
    const double v = z * 0.6 / (z - 0.6);
    const double rho = v * 0.2 / std::sqrt(1.0 - 0.04);
    const double expected = (rho * rho - 0.025 * 0.025) / (0.2 * 0.2 - 0.025 * 0.025);
    const MonteCarloResult with_cone = trace_efficiency(scene, z, rays(100, 20000));
    EXPECT_TRUE(agrees_within_sigmas(with_cone, expected, 1e-15));
    const MonteCarloResult without_cone = trace_efficiency(scene, z, rays(100, 20000, 1, false));
    EXPECT_EQ(without_cone.eta, 1.0);
}

// Where the cone cannot cut (Fig. 6 receiver, f/D = 2.5 > 2.45), applying it changes
// nothing, bit for bit.
TEST(MonteCarloTrace, ConeChangesNothingWhereItCannotMatter) {
    const Scene scene = Scene::paper_fig6();
    const MonteCarloResult with_cone = trace_efficiency(scene, 100.0, rays(200, 5000, 9, true));
    const MonteCarloResult without_cone = trace_efficiency(scene, 100.0, rays(200, 5000, 9, false));
    EXPECT_EQ(std::bit_cast<std::uint64_t>(with_cone.eta),
              std::bit_cast<std::uint64_t>(without_cone.eta));
}

// ---------------------------------------------------------------------------------------
// Validation

void expect_rejects(const MonteCarloOptions& options, const std::string& parameter) {
    try {
        (void)trace_efficiency(Scene::paper_fig6(), 500.0, options);
        ADD_FAILURE() << "expected ParameterError for " << parameter;
    } catch (const ParameterError& e) {
        EXPECT_EQ(e.parameter(), parameter);
        EXPECT_NE(std::string(e.what()).find(parameter), std::string::npos) << e.what();
        EXPECT_FALSE(e.allowed().empty());
    }
}

TEST(MonteCarloTrace, RejectsOptionsOutOfRange) {
    expect_rejects(rays(0, 100), "beam_points");
    expect_rejects(rays(10'000'001, 100), "beam_points");
    expect_rejects(rays(100, 0), "mirror_points");
    expect_rejects(rays(100, 1'000'000'001), "mirror_points");
    expect_rejects(rays(10'000'000, 1'000'000), "beam_points*mirror_points");
    expect_rejects(rays(~std::uint64_t{0}, ~std::uint64_t{0}), "beam_points");
}

TEST(MonteCarloTrace, AcceptsTheLimits) {
    // 1 x 1 and the largest factor with a small partner; 1e11 itself is too slow to run.
    EXPECT_NO_THROW((void)trace_efficiency(Scene::paper_fig6(), 500.0, rays(1, 1)));
    EXPECT_NO_THROW((void)trace_efficiency(Scene::paper_fig6(), 500.0, rays(10'000'000, 1)));
}

TEST(MonteCarloTrace, RejectsAltitudesWithoutARealImage) {
    const Scene scene = Scene::paper_fig6();
    for (const double z :
         {1.0, 0.5, -10.0, 2e12, std::nan(""), std::numeric_limits<double>::infinity()}) {
        try {
            (void)trace_efficiency(scene, z, rays(1, 1));
            ADD_FAILURE() << "z = " << z << " accepted";
        } catch (const ParameterError& e) {
            EXPECT_EQ(e.parameter(), "z");
        }
    }
    EXPECT_NO_THROW((void)trace_efficiency(scene, 1.0 + 1e-9, rays(10, 10)));
}

// ---------------------------------------------------------------------------------------
// Acceptance: agreement with the exact model within 4 standard errors, 1e6 rays each.

struct AcceptanceCase {
    std::string name;
    SceneSpec scene;
    double z_m;
    bool acceptance_cone = true;
    std::uint64_t seed = 1;
};

// GoogleTest prints parameters by this name (in ctest's listing, too) instead of bytes.
void PrintTo(const AcceptanceCase& c, std::ostream* os) { *os << c.name << " at z = " << c.z_m << " m"; }

// The configurations: the Fig. 6 scene along its curve, then one change at a time
// (profile, truncation, obstruction, q, fiber decentre, beam tilt and offset, fast
// receivers where the cone cuts), each at an altitude where 0 < eta < 1.
std::vector<AcceptanceCase> acceptance_cases() {
    std::vector<AcceptanceCase> cases;
    const auto add = [&cases](std::string name, double z_m, auto&& modify,
                              bool acceptance_cone = true) {
        SceneSpec spec;
        modify(spec);
        // A seed of its own per case keeps the comparisons independent of each other (one
        // shared seed would shift all of them together).
        const std::uint64_t seed = 2024 + cases.size();
        cases.push_back({std::move(name), spec, z_m, acceptance_cone, seed});
    };
    const auto fig6 = [](SceneSpec&) {};
    const auto fast = [](SceneSpec& s) {  // f/D = 1.5, below the matched 2.45 (Eq. 27)
        s.f_m = 0.6;
        s.d_f_m = 2e-3;
        s.alignment.q_m = 0.5e-3;
    };

    add("Fig6_z30", 30.0, fig6);
    add("Fig6_z60", 60.0, fig6);
    add("Fig6_z120", 120.0, fig6);
    add("Fig6_z200", 200.0, fig6);
    add("TopHat_z150", 150.0, [](SceneSpec& s) { s.profile = BeamProfile::top_hat; });
    add("GaussianWideTruncation_z200", 200.0, [](SceneSpec& s) { s.truncation = 2.5; });
    add("GaussianNarrowTruncation_z150", 150.0, [](SceneSpec& s) { s.truncation = 0.5; });
    add("NoObstruction_z40", 40.0, [](SceneSpec& s) { s.D_o_m = 0.0; });
    add("LargeObstruction_z200", 200.0, [](SceneSpec& s) { s.D_o_m = 0.30; });
    add("InfinityFocus_z300", 300.0, [](SceneSpec& s) { s.alignment.q_m = 0.0; });
    add("NegativeQ_z400", 400.0, [](SceneSpec& s) { s.alignment.q_m = -1.0e-3; });
    add("LargePositiveQ_z400", 400.0, [](SceneSpec& s) { s.alignment.q_m = 6.0e-3; });
    add("FiberDecentred_z500", 500.0, [](SceneSpec& s) { s.alignment.fiber_dx_m = 0.45e-3; });
    add("FiberDecentredXY_z150", 150.0, [](SceneSpec& s) {
        s.alignment.fiber_dx_m = 0.2e-3;
        s.alignment.fiber_dy_m = -0.25e-3;
    });
    add("BeamTilt_z1000", 1000.0, [](SceneSpec& s) { s.alignment.tilt_x_rad = 0.35e-3; });
    add("BeamTiltXYTopHat_z2000", 2000.0, [](SceneSpec& s) {
        s.profile = BeamProfile::top_hat;
        s.alignment.tilt_x_rad = 0.15e-3;
        s.alignment.tilt_y_rad = 0.12e-3;
    });
    add("LateralOffset_z1000", 1000.0, [](SceneSpec& s) { s.alignment.offset_x_m = 0.4; });
    add("OffsetAgainstTilt_z450", 450.0, [](SceneSpec& s) {
        s.alignment.offset_y_m = 0.3;
        s.alignment.tilt_y_rad = -0.2e-3;
        s.alignment.fiber_dx_m = 0.1e-3;
    });
    add("PointBeamDecentred_z700", 700.0, [](SceneSpec& s) {
        s.D_t_m = 0.0;
        s.theta_rad = 0.0;
        s.alignment.fiber_dy_m = 0.4e-3;
    });
    add("FarFieldOnTheCoreEdge_z1e6", 1e6, [](SceneSpec& s) { s.alignment.fiber_dx_m = 0.5e-3; });
    add("FastReceiverCone_z1000", 1000.0, fast);
    add("FastReceiverConeAndBlur_z70", 70.0, fast);
    add("FastReceiverConeMisaligned_z400", 400.0, [&fast](SceneSpec& s) {
        fast(s);
        s.alignment.fiber_dx_m = 0.3e-3;
        s.alignment.tilt_y_rad = 0.2e-3;
        s.alignment.offset_x_m = 0.1;
    });
    add("FastReceiverConeNegativeQ_z500", 500.0, [&fast](SceneSpec& s) {
        fast(s);
        s.profile = BeamProfile::top_hat;
        s.alignment.q_m = -0.5e-3;
    });
    add("FastReceiverConeIgnored_z80", 80.0, fast, false);
    return cases;
}

class MonteCarloAcceptance : public ::testing::TestWithParam<AcceptanceCase> {};

TEST_P(MonteCarloAcceptance, AgreesWithTheExactModelWithinFourStandardErrors) {
    const AcceptanceCase& c = GetParam();
    const Scene scene = build(c.scene);
    // 1e-8 is far below the tracer's ~5e-4 error, so the exact model's own error is
    // negligible; its estimate still enters the allowance.
    const ExactModel exact(scene,
                           ExactOptions{.tolerance = 1e-8, .acceptance_cone = c.acceptance_cone});
    const EfficiencyResult reference = exact.at(c.z_m);
    const MonteCarloResult mc =
        trace_efficiency(scene, c.z_m, rays(1000, 1000, c.seed, c.acceptance_cone));
    // Each case is chosen to be informative: a fraction strictly between 0 and 1.
    ASSERT_GT(mc.standard_error, 0.0) << "eta = " << mc.eta;
    EXPECT_TRUE(agrees_within_sigmas(mc, reference.eta, reference.error_estimate));
}

INSTANTIATE_TEST_SUITE_P(Configurations, MonteCarloAcceptance,
                         ::testing::ValuesIn(acceptance_cases()),
                         [](const ::testing::TestParamInfo<AcceptanceCase>& case_info) {
                             return case_info.param.name;
                         });

TEST(MonteCarloAcceptanceSet, CoversAtLeastTwentyConfigurations) {
    EXPECT_GE(acceptance_cases().size(), 20U);
}

}  // namespace
}  // namespace lidar::model
