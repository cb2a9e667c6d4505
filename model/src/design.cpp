#include "lidar/model/design.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <limits>

#include <boost/math/tools/minima.hpp>

namespace lidar::model::design {

double marginal_ray_angle_rad(double D_m, double f_m) { return std::atan(D_m / (2.0 * f_m)); }

double image_distance_m(double z_m, double f_m) { return z_m * f_m / (z_m - f_m); }

double image_shift_m(double z_m, double f_m) { return f_m * f_m / (z_m - f_m); }

double image_diameter_m(double z_m, double f_m, double D_t_m, double theta_rad) {
    return (D_t_m + z_m * theta_rad) * f_m / (z_m - f_m);
}

double image_diameter_far_m(double z_m, double f_m, double D_t_m, double theta_rad) {
    return f_m * (theta_rad + D_t_m / z_m);
}

double image_diameter_infinity_m(double f_m, double theta_rad) { return f_m * theta_rad; }

std::optional<double> z_m_infinity_focus_m(double D_m, double f_m, double D_t_m, double theta_rad,
                                           double d_f_m) {
    const double den = d_f_m - f_m * theta_rad;
    if (!(den > 0.0)) return std::nullopt;
    return f_m * (D_m + D_t_m) / den;
}

double q_max_capture_m(double D_m, double f_m, double D_t_m, double z_t_m) {
    return (1.0 + D_t_m / D_m) * f_m * f_m / (2.0 * z_t_m);
}

double p_m(double D_m, double f_m, double D_t_m, double z_t_m) {
    return (1.0 - D_t_m / D_m) * f_m * f_m / (2.0 * z_t_m);
}

double min_blur_diameter_m(double D_m, double f_m, double D_t_m, double theta_rad,
                           double z_t_m) {
    return f_m * theta_rad + (D_m + D_t_m) * f_m / (2.0 * z_t_m);
}

double matched_f_number(double A_n) { return 0.5 * std::sqrt(1.0 / (A_n * A_n) - 1.0); }

std::optional<double> z_t_m(double D_m, double f_m, double D_t_m, double theta_rad,
                            double d_f_m) {
    const double den = 2.0 * (d_f_m / f_m - theta_rad);
    if (!(den > 0.0)) return std::nullopt;
    return (D_m + D_t_m) / den;
}

double blur_disk_efficiency_eq33(double z_m, double f_m, double D_m, double d_f_m) {
    const double r = d_f_m * z_m / (f_m * D_m);
    return r * r;
}

std::optional<double> z_o_m(double f_m, double D_o_m, double d_f_m, double q_m) {
    if (!(D_o_m > d_f_m)) return std::nullopt;
    const double den = 1.0 - f_m * (1.0 - d_f_m / D_o_m) / (f_m + q_m);
    if (!(den > 0.0)) return std::nullopt;
    return f_m / den;
}

double z_o_approx_m(double f_m, double D_o_m, double d_f_m) { return f_m * D_o_m / d_f_m; }

namespace {

// The geometry of docs/MODEL.md written as functions of u = 1/z, in which the conditions
// for "every ray lands in the core" and "no ray does" are convex or piecewise linear.
struct Geometry {
    double f, w, q, R, R_o, rho_f;
    double rho0, alpha;      // beam support radius at z: rho0 + alpha*z
    double bx, by, ax, ay;   // beam lateral offset and tilt
    double cx, cy;           // fiber decentre

    explicit Geometry(const Scene& s) {
        const auto& r = s.receiver();
        const auto& b = s.beam();
        const auto& a = s.alignment().values();
        f = r.focal_length_m();
        q = a.q_m;
        w = f + q;
        R = 0.5 * r.mirror_diameter_m();
        R_o = 0.5 * r.obstruction_diameter_m();
        rho_f = 0.5 * s.fiber().core_diameter_m();
        rho0 = 0.5 * b.truncation() * b.initial_diameter_m();
        alpha = 0.5 * b.truncation() * b.divergence_rad();
        bx = a.offset_x_m;
        by = a.offset_y_m;
        ax = a.tilt_x_rad;
        ay = a.tilt_y_rad;
        cx = a.fiber_dx_m;
        cy = a.fiber_dy_m;
    }
    // 1 - w/v: the blur annulus radii are |m|*R and |m|*R_o.
    [[nodiscard]] double m(double u) const { return w * u - q / f; }
    // Distance, in the fiber plane, between the core centre and the centre of the image
    // of the beam centre; and the image radius of the beam support.
    [[nodiscard]] double centre_distance(double u) const {
        return std::hypot(w * u * bx + w * ax + cx, w * u * by + w * ay + cy);
    }
    [[nodiscard]] double support(double u) const { return w * rho0 * u + w * alpha; }
    [[nodiscard]] double full(double u) const {  // <= rho_f  <=>  eta = 1
        return centre_distance(u) + support(u) + std::abs(m(u)) * R;
    }
    // Some beam point has the whole core in its shadow.
    [[nodiscard]] bool shadowed_somewhere(double u) const {
        const double d_min = std::max(0.0, centre_distance(u) - support(u));
        return d_min + rho_f <= std::abs(m(u)) * R_o;
    }
    // No ray of any beam point reaches the core.
    [[nodiscard]] bool dark(double u) const {
        const double d_max = centre_distance(u) + support(u);
        const double d_min = std::max(0.0, centre_distance(u) - support(u));
        return d_max + rho_f <= std::abs(m(u)) * R_o || d_min >= rho_f + std::abs(m(u)) * R;
    }
};

// Bisection on a predicate that holds at lo and fails at hi (either order of lo, hi).
double bisect(const std::function<bool(double)>& holds, double lo, double hi) {
    for (int i = 0; i < 200 && std::abs(hi - lo) > 1e-15 * std::abs(lo); ++i) {
        const double mid = 0.5 * (lo + hi);
        (holds(mid) ? lo : hi) = mid;
    }
    return lo;
}

// Log-spaced altitude grid from just above f to far beyond any lidar range, used to
// bracket conditions that are not convex; brackets are then refined by bisection.
template <class Pred>
std::optional<double> highest_altitude_from_below(const Geometry& g, Pred holds_at_z) {
    constexpr int kSteps = 4000;
    const double z_lo = g.f * (1.0 + 1e-9);
    const double z_hi = 1e9;
    if (!holds_at_z(z_lo)) return std::nullopt;
    double prev = z_lo;
    for (int i = 1; i <= kSteps; ++i) {
        const double z = z_lo * std::pow(z_hi / z_lo, double(i) / kSteps);
        if (!holds_at_z(z)) return bisect(holds_at_z, prev, z);
        prev = z;
    }
    return std::nullopt;  // holds everywhere we looked: no finite answer
}

}  // namespace

ExactCriticalAltitudes exact_critical_altitudes(const Scene& scene) {
    const Geometry g(scene);
    ExactCriticalAltitudes out;
    if (g.q > 0.0) out.z_in_focus_m = g.w * g.f / g.q;

    // Full capture: g.full(u) is convex in u, so {u : full(u) <= rho_f} is an interval.
    const double u_max = 1.0 / g.f;
    const auto [u_best, h_best] = boost::math::tools::brent_find_minima(
        [&](double u) { return g.full(u); }, 0.0, u_max, std::numeric_limits<double>::digits);
    if (h_best <= g.rho_f) {
        const auto fits = [&](double u) { return g.full(u) <= g.rho_f; };
        const double u_hi = fits(u_max) ? u_max : bisect(fits, u_best, u_max);
        out.z_full_m = 1.0 / u_hi;
        if (!fits(0.0)) out.z_full_upper_m = 1.0 / bisect(fits, u_best, 0.0);
    }

    // On the near side of the focus the shadow grows as z falls; look for the highest
    // altitude below which it keeps covering the core.
    const double z_focus = out.z_in_focus_m.value_or(std::numeric_limits<double>::infinity());
    const auto near = [&](double z) { return z < z_focus; };
    out.z_o_m = highest_altitude_from_below(
        g, [&](double z) { return near(z) && g.shadowed_somewhere(1.0 / z); });
    out.z_dark_m = highest_altitude_from_below(g, [&](double z) { return g.dark(1.0 / z); });
    return out;
}

std::optional<double> exact_max_capture_q_m(const Scene& scene) {
    if (!scene.alignment().is_coaxial()) return std::nullopt;
    const double f = scene.receiver().focal_length_m();
    const double D = scene.receiver().mirror_diameter_m();
    const double d_f = scene.fiber().core_diameter_m();
    const double k_theta = scene.beam().truncation() * scene.beam().divergence_rad();
    const double num = d_f - k_theta * f;
    if (!(num > 0.0)) return std::nullopt;
    const double q = f * num / (D + k_theta * f);
    if (!(q < 0.5 * f)) return std::nullopt;
    return q;
}

PaperDesign paper_design(double D_m, double A_n, double d_f_m, double D_t_m, double D_o_m,
                         double theta_rad) {
    PaperDesign p{};
    p.f_m = matched_f_number(A_n) * D_m;
    p.z_t_m = z_t_m(D_m, p.f_m, D_t_m, theta_rad, d_f_m);
    if (p.z_t_m) p.q_m = q_max_capture_m(D_m, p.f_m, D_t_m, *p.z_t_m);
    p.z_o_m = z_o_m(p.f_m, D_o_m, d_f_m, p.q_m.value_or(0.0));
    p.z_o_approx_m = z_o_approx_m(p.f_m, D_o_m, d_f_m);
    p.z_m_m = z_m_infinity_focus_m(D_m, p.f_m, D_t_m, theta_rad, d_f_m);
    return p;
}

}  // namespace lidar::model::design
