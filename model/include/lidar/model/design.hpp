// The paper's design equations (Jenness, Lysak, Philbrick, Appl. Opt. 36, 1997), each as
// printed, with its equation number, and the exact geometric model's counterparts.
//
// Units: metres and radians. The paper's equations assume z >> f and small angles; the
// "exact" functions below use the full thin-lens geometry of docs/MODEL.md instead, so a
// user can see how good each approximation is. Functions are pure; those taking raw
// numbers do not validate them (callers pass validated parameter objects' values), the
// ones taking a Scene rely on its validation.
#pragma once

#include <optional>

#include "lidar/model/parameters.hpp"

namespace lidar::model::design {

/// Eq. (1): tan(Psi) = D/(2f), the off-axis angle of the marginal ray (returns Psi).
[[nodiscard]] double marginal_ray_angle_rad(double D_m, double f_m);
/// Eq. (6): image distance v = z f/(z - f).
[[nodiscard]] double image_distance_m(double z_m, double f_m);
/// Eq. (7): v - f = f^2/(z - f).
[[nodiscard]] double image_shift_m(double z_m, double f_m);
/// Eq. (9): image diameter d_i = (D_t + z theta) f/(z - f).
[[nodiscard]] double image_diameter_m(double z_m, double f_m, double D_t_m, double theta_rad);
/// Eq. (10): d_i = f (theta + D_t/z), for z >> f.
[[nodiscard]] double image_diameter_far_m(double z_m, double f_m, double D_t_m, double theta_rad);
/// Eq. (11): d_i = f theta, for very large z (and Eq. (8): v = f).
[[nodiscard]] double image_diameter_infinity_m(double f_m, double theta_rad);
/// Eq. (15): z_m = f (D + D_t)/(d_f - f theta), the transitional altitude with the fiber at
/// the infinity focus. Returns nullopt when d_f <= f theta (the far-field image never fits).
[[nodiscard]] std::optional<double> z_m_infinity_focus_m(double D_m, double f_m, double D_t_m,
                                                         double theta_rad, double d_f_m);
/// Eq. (21): the maximum-capture fiber position q = (1 + D_t/D) f^2/(2 z_t).
[[nodiscard]] double q_max_capture_m(double D_m, double f_m, double D_t_m, double z_t_m);
/// Eq. (22): p = (1 - D_t/D) f^2/(2 z_t).
[[nodiscard]] double p_m(double D_m, double f_m, double D_t_m, double z_t_m);
/// Eq. (23): minimum blur-disk diameter d_b = f theta + (D + D_t) f/(2 z_t).
[[nodiscard]] double min_blur_diameter_m(double D_m, double f_m, double D_t_m, double theta_rad,
                                         double z_t_m);
/// Eq. (27): f/D = 0.5 sqrt(1/A_n^2 - 1), the f-number matched to the fiber's NA.
[[nodiscard]] double matched_f_number(double A_n);
/// Eq. (28): z_t = (D + D_t)/(2 (d_f/f - theta)), the transitional altitude with the fiber
/// at the maximum-capture position. nullopt when d_f/f <= theta.
[[nodiscard]] std::optional<double> z_t_m(double D_m, double f_m, double D_t_m, double theta_rad,
                                          double d_f_m);
/// Eq. (33): uniform blur-disk efficiency (d_f/d_b)^2 = d_f^2 z^2/(f D)^2 (not capped).
[[nodiscard]] double blur_disk_efficiency_eq33(double z_m, double f_m, double D_m, double d_f_m);
/// Eq. (36): z_o = f/[1 - f (1 - d_f/D_o)/(f + q)], below which light from the beam centre
/// misses the fiber. nullopt when D_o <= d_f (the shadow never covers the core).
[[nodiscard]] std::optional<double> z_o_m(double f_m, double D_o_m, double d_f_m, double q_m);
/// Eq. (37): z_o ~ f D_o/d_f.
[[nodiscard]] double z_o_approx_m(double f_m, double D_o_m, double d_f_m);

/// Critical altitudes that the exact geometric model gives for a scene. Each is nullopt
/// when it does not exist (for example eta never reaches 1). Exact in closed form or to a
/// relative 1e-12 by bracketing (the conditions are convex in 1/z).
struct ExactCriticalAltitudes {
    /// Lowest altitude at which eta = 1 (every ray of every beam point lands in the core):
    /// the exact counterpart of z_m (Eq. 15) at q = 0 and of z_t (Eq. 28) at the
    /// maximum-capture q. Ignores the acceptance cone.
    std::optional<double> z_full_m;
    /// Highest altitude of full capture; nullopt when eta = 1 up to infinity.
    std::optional<double> z_full_upper_m;
    /// Highest altitude at which the obstruction's shadow covers the whole core for some
    /// point of the beam: the exact counterpart of z_o (Eq. 36, which it equals for a
    /// coaxial beam whose centre is the first point to go dark).
    std::optional<double> z_o_m;
    /// Highest altitude at and below which eta = 0: no ray from any beam point reaches the core.
    std::optional<double> z_dark_m;
    /// Altitude whose image lies in the fiber plane (v = w): zero blur. nullopt for q <= 0.
    std::optional<double> z_in_focus_m;
};
[[nodiscard]] ExactCriticalAltitudes exact_critical_altitudes(const Scene& scene);

/// The fiber offset q that minimises z_full while keeping eta = 1 up to infinity, for a
/// coaxial scene, in closed form: q = f (d_f - k theta f)/(D + k theta f), with k the beam's
/// truncation (1 for top-hat). nullopt when the far-field image alone overfills the core or
/// the scene is not coaxial.
[[nodiscard]] std::optional<double> exact_max_capture_q_m(const Scene& scene);

/// A receiver as the paper's design procedure gives it (Eqs. 27, 28, 21, 15, 36).
struct PaperDesign {
    double f_m;                    ///< Eq. (27)
    std::optional<double> z_o_m;   ///< Eq. (36) at the maximum-capture q
    double z_o_approx_m;           ///< Eq. (37)
    std::optional<double> z_t_m;   ///< Eq. (28)
    std::optional<double> z_m_m;   ///< Eq. (15)
    std::optional<double> q_m;     ///< Eq. (21)
};
[[nodiscard]] PaperDesign paper_design(double D_m, double A_n, double d_f_m, double D_t_m,
                                       double D_o_m, double theta_rad);

}  // namespace lidar::model::design
