// The paper's design equations, its Table 1, and the exact model's critical altitudes.
#include "lidar/model/design.hpp"

#include <cmath>

#include <gtest/gtest.h>

#include "lidar/model/efficiency.hpp"
#include "lidar/model/paper_table.hpp"

namespace lidar::model {
namespace {

using namespace lidar::model::design;
constexpr auto kT = paper::kTable1Scene;

Scene table_scene(double D, double q) {
    const double f = matched_f_number(kT.A_n) * D;
    return Scene(Receiver(D, f, kT.D_o_m), Fiber(kT.d_f_m, kT.A_n),
                 Beam(kT.D_t_m, kT.theta_rad, BeamProfile::gaussian, 1.0),
                 Alignment(AlignmentValues{.q_m = q}));
}

TEST(Design, EquationsAsPrinted) {
    EXPECT_NEAR(std::tan(marginal_ray_angle_rad(0.4, 1.0)), 0.2, 1e-15);          // Eq. (1)
    EXPECT_NEAR(image_distance_m(101.0, 1.0), 101.0 / 100.0, 1e-15);              // Eq. (6)
    EXPECT_NEAR(image_shift_m(101.0, 1.0), image_distance_m(101.0, 1.0) - 1.0, 1e-15);  // (7)
    EXPECT_NEAR(image_diameter_m(1001.0, 1.0, 0.05, 1e-4), (0.05 + 0.1001) / 1000.0, 1e-15);
    EXPECT_NEAR(image_diameter_far_m(1000.0, 1.0, 0.05, 1e-4), 1e-4 + 5e-5, 1e-15);  // (10)
    EXPECT_NEAR(image_diameter_infinity_m(2.0, 1e-4), 2e-4, 1e-18);                  // (11)
    EXPECT_NEAR(matched_f_number(0.2), std::sqrt(6.0), 1e-14);                       // (27), (29)
    EXPECT_FALSE(z_t_m(0.4, 20.0, 0.05, 1e-4, 1e-3).has_value());  // far image overfills
    EXPECT_FALSE(z_o_m(1.0, 0.5e-3, 1e-3, 0.0).has_value());       // shadow smaller than core
    // Eq. (21) + (22) = f^2/z_t (Eq. 19); Eq. (23) with Eq. (28) gives d_b = d_f (Eq. 24).
    const double zt = *z_t_m(0.4, 1.0, 0.05, 0.09e-3, 1e-3);
    EXPECT_NEAR(q_max_capture_m(0.4, 1.0, 0.05, zt) + p_m(0.4, 1.0, 0.05, zt), 1.0 / zt, 1e-15);
    EXPECT_NEAR(min_blur_diameter_m(0.4, 1.0, 0.05, 0.09e-3, zt), 1e-3, 1e-15);
    EXPECT_NEAR(blur_disk_efficiency_eq33(100.0, 1.0, 0.4, 1e-3), 0.0625, 1e-15);    // (33)
    EXPECT_NEAR(z_o_approx_m(1.0, 0.05, 1e-3), 50.0, 1e-12);                         // (37)
}

// Table 1 as printed against the paper's own equations. Stated tolerances (docs/MODEL.md):
// f to half the printed 0.1 cm (+0.01 cm for D = 100 cm, printed 244.9 for 244.95);
// z_o to 0.12 m (rounding of the printed q), except D = 60 cm, whose printed 68.9 m is
// 0.28 m above Eq. (36) and is taken as a misprint of 68.6; z_t and z_m differ from
// Eqs. (28) and (15) by one focal length, in opposite directions, to half the printed 0.1 m.
TEST(Design, ReproducesTable1) {
    for (const auto& row : paper::kTable1) {
        const PaperDesign p = paper_design(row.D_m, kT.A_n, kT.d_f_m, kT.D_t_m, kT.D_o_m,
                                           kT.theta_rad);
        SCOPED_TRACE(row.D_m);
        EXPECT_NEAR(p.f_m, row.f_m, 0.0006);
        ASSERT_TRUE(p.z_o_m && p.z_t_m && p.z_m_m && p.q_m);
        EXPECT_NEAR(*p.z_o_m, row.z_o_m, row.D_m == 0.60 ? 0.3 : 0.12);
        EXPECT_NEAR(*p.z_t_m - row.z_t_m, p.f_m, 0.05);
        EXPECT_NEAR(row.z_m_m - *p.z_m_m, p.f_m, 0.05);
    }
}

TEST(Design, ExactFullCaptureAtInfinityFocusIsEquation15) {
    // With q = 0 the exact condition "every ray lands in the core" is linear in 1/z and
    // gives Eq. (15) without approximation for a beam truncated at its 1/e^2 diameter.
    for (const auto& row : paper::kTable1) {
        const Scene s = table_scene(row.D_m, 0.0);
        const auto c = exact_critical_altitudes(s);
        const auto eq15 = z_m_infinity_focus_m(row.D_m, s.receiver().focal_length_m(),
                                               kT.D_t_m, kT.theta_rad, kT.d_f_m);
        ASSERT_TRUE(c.z_full_m && eq15);
        EXPECT_NEAR(*c.z_full_m / *eq15, 1.0, 1e-12) << row.D_m;
        EXPECT_FALSE(c.z_full_upper_m.has_value());
    }
}

TEST(Design, ExactZoEqualsEquation36ForACoaxialBeam) {
    for (const double q : {0.0, 1e-3, 2.24e-3}) {
        const Scene s = Scene::paper_fig6().with_q(q);
        const auto c = exact_critical_altitudes(s);
        const auto eq36 = z_o_m(1.0, 0.05, 1e-3, q);
        ASSERT_TRUE(c.z_o_m && eq36);
        EXPECT_NEAR(*c.z_o_m / *eq36, 1.0, 1e-12) << q;
    }
}

TEST(Design, ExactCriticalAltitudesAgreeWithTheExactModel) {
    const Scene s = Scene::paper_fig6();
    const auto c = exact_critical_altitudes(s);
    ASSERT_TRUE(c.z_full_m && c.z_in_focus_m);
    // Closed form (docs/MODEL.md): z_full = w (R + D_t/2)/(d_f/2 - theta w/2 + R q/f).
    const double w = 1.00224;
    EXPECT_NEAR(*c.z_full_m, w * 0.225 / (0.5e-3 - 0.045e-3 * w + 0.2 * 2.24e-3), 1e-9);
    EXPECT_NEAR(*c.z_in_focus_m, w / 2.24e-3, 1e-9);
    const ExactModel m(s);
    EXPECT_EQ(m.at(*c.z_full_m * (1 + 1e-12)).eta, 1.0);
    EXPECT_EQ(m.at(*c.z_full_m * (1 + 1e-12)).path, Path::closed_form);
    EXPECT_LT(m.at(*c.z_full_m * (1 - 1e-4)).eta, 1.0);
    EXPECT_GT(m.at(*c.z_full_m * (1 - 1e-4)).eta, 0.999);
    // A coaxial beam never goes fully dark above f: the beam's edge keeps seeing the core.
    EXPECT_FALSE(c.z_dark_m.has_value());
}

TEST(Design, ExactMaxCaptureQMinimisesTheFullCaptureAltitude) {
    const Scene s = Scene::paper_fig6();
    const auto q = exact_max_capture_q_m(s);
    ASSERT_TRUE(q);
    EXPECT_NEAR(*q, 1.0 * (1e-3 - 0.09e-3) / (0.4 + 0.09e-3), 1e-15);
    const auto at = [&](double qq) { return exact_critical_altitudes(s.with_q(qq)); };
    const auto best = at(*q);
    ASSERT_TRUE(best.z_full_m);
    EXPECT_FALSE(best.z_full_upper_m.has_value());  // full capture up to infinity
    // A little less q: full capture starts higher. A little more: it stops at some height.
    EXPECT_GT(*at(*q * 0.99).z_full_m, *best.z_full_m);
    ASSERT_TRUE(at(*q * 1.01).z_full_upper_m.has_value());
    // Paper's Eq. (21)/(28) pair for the same receiver, for the record in the docs.
    const auto zt = z_t_m(0.4, 1.0, 0.05, 0.09e-3, 1e-3);
    ASSERT_TRUE(zt);
    EXPECT_NEAR(*best.z_full_m / *zt, 1.0, 0.01);
    // Misaligned scenes have no closed form.
    EXPECT_FALSE(exact_max_capture_q_m(Scene(s.receiver(), s.fiber(), s.beam(),
                                             Alignment(AlignmentValues{.fiber_dx_m = 1e-4})))
                     .has_value());
}

TEST(Design, DarkAltitudeBehindALargeObstruction) {
    // D_o = 0.3 m of a 0.4-m mirror, q = 0: every beam point's shadow covers the core up
    // to z = (R_o - D_t/2)/(d_f/2 + theta/2) = 0.125/0.000545 m.
    const Scene s(Receiver(0.4, 1.0, 0.3), Fiber(1e-3, 0.2),
                  Beam(0.05, 0.09e-3, BeamProfile::top_hat), Alignment());
    const auto c = exact_critical_altitudes(s);
    ASSERT_TRUE(c.z_dark_m);
    EXPECT_NEAR(*c.z_dark_m, 0.125 / 0.000545, 1e-9);
    const ExactModel m(s);
    EXPECT_EQ(m.at(*c.z_dark_m * (1 - 1e-9)).eta, 0.0);
    EXPECT_EQ(m.at(*c.z_dark_m * (1 - 1e-9)).path, Path::closed_form);
    EXPECT_GT(m.at(*c.z_dark_m * (1 + 1e-6)).eta, 0.0);
}

}  // namespace
}  // namespace lidar::model
