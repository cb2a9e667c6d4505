// Exact geometric capture efficiency (docs/MODEL.md, "The exact model").
//
// Reduction used here. A scatterer at lateral position s (altitude z) images its pupil
// annulus onto the fiber plane as an annulus centred at -s*w/z with radii |m|*R and
// |m|*R_o, m = 1 - w/v = w/z - q/f. Relative to the core centre c_f that annulus is at
// distance (w/z)*|s - s*| with s* = -c_f*z/w, so without the acceptance cone the capture
// fraction F depends on r = |s - s*| only:
//     F(r) = [A(rho_f, |m|R, kr) - A(rho_f, |m|R_o, kr)] / (pi (|m|R)^2 - pi (|m|R_o)^2),
// A the disk-disk overlap, k = w/z. Writing the beam in polar coordinates about s*,
//     eta = (1/N) * integral_0^inf F(r) W(r) r dr,
// where W(r) is the beam weight integrated over the circle of radius r about s*. W is a
// closed form for a top-hat beam (an arc length) and for a Gaussian whose truncation
// cannot matter (2 pi exp(-2(r-e)^2/r_z^2) I0e(4 r e/r_z^2), e = |c_b - s*|); only a
// truncated Gaussian off centre needs a numerical arc integral (nested_2d).
//
// F has kinks exactly where two of the circles are tangent (known in closed form, in r),
// and W where the circle about s* is tangent to the beam's edge. Splitting there leaves
// pieces on which the integrand is analytic inside and behaves like (r - a)^{1/2} or
// (r - a)^{3/2} at the ends; the substitution r = a + (b - a)(1 - cos t)/2 makes it
// analytic in t, so Gauss-Kronrod converges geometrically. Pieces where F is identically
// 0 or 1 (known from the breakpoints) cost nothing or a closed-form weight.
//
// With the acceptance cone, the cut is a third disk in the fiber plane (centre -s v/z,
// radius |v - w| tan(asin A_n)); F then depends on s as a whole unless everything is on
// the axis. The cone is evaluated only where max ray slope R/v + max|s|/z exceeds the
// cone; elsewhere it cannot change the answer.
//
// Errors: the returned error_estimate adds the quadrature estimates |K - G| (pessimistic
// for analytic integrands), the bound on neglected Gaussian tail mass, and a rounding
// allowance; it is at most the requested tolerance whenever converged is true.

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <vector>

#include <boost/math/quadrature/gauss_kronrod.hpp>
#include <boost/math/special_functions/bessel.hpp>

#include "geometry.hpp"
#include "grid_interpolation.hpp"
#include "lidar/model/efficiency.hpp"

namespace lidar::model {
namespace {

using detail::Disk;
using detail::kPi;
using detail::lens_area;

// One Gauss-Kronrod rule (nodes and weights from Boost.Math) on [lo, hi]. The error is
// |K - G| plus a rounding floor of a few ulp of the L1 norm, both scaled to the interval.
// (Boost's own integrate() floors its estimate at 2 eps of the value on [-1, 1], unscaled,
// which overstates the error of short intervals; adaptive refinement needs the true one.)
// `node(i, sign)` returns the integrand at mean + sign*scale*x[i]; i = 0 is the centre.
template <class Real, unsigned N, class Node>
Real combine_rule(const Node& node, Real scale, Real* error) {
    using Kronrod = boost::math::quadrature::gauss_kronrod<Real, N>;
    using Gauss = boost::math::quadrature::gauss<Real, (N - 1) / 2>;
    static_assert(((N - 1) / 2) % 2 == 1, "the centre must be a Gauss node");
    const auto& wk = Kronrod::weights();
    const auto& wg = Gauss::weights();
    const Real f0 = node(std::size_t{0}, Real(0));
    Real k = f0 * wk[0];
    Real gs = f0 * wg[0];
    Real l1 = std::abs(f0) * wk[0];
    for (std::size_t i = 1; i < wk.size(); ++i) {
        const Real fp = node(i, Real(1));
        const Real fm = node(i, Real(-1));
        k += (fp + fm) * wk[i];
        l1 += (std::abs(fp) + std::abs(fm)) * wk[i];
        if (i % 2 == 0) gs += (fp + fm) * wg[i / 2];
    }
    *error = std::abs(scale) * (std::abs(k - gs) + Real(4) * std::numeric_limits<Real>::epsilon() * l1);
    return scale * k;
}

template <class Real, unsigned N, class G>
Real gauss_kronrod_rule(const G& g, Real lo, Real hi, Real* error) {
    const auto& x = boost::math::quadrature::gauss_kronrod<Real, N>::abscissa();
    const Real mean = Real(0.5) * (lo + hi);
    const Real scale = Real(0.5) * (hi - lo);
    return combine_rule<Real, N>([&](std::size_t i, Real sign) { return g(mean + sign * scale * x[i]); },
                                 scale, error);
}

// The cosine substitution r = a + (b - a) u(t), u = (1 - cos t)/2 = sin^2(t/2), with
// dr = (b - a) sin(t)/2 dt, tabulated at the 15-point nodes on [0, pi]: every piece starts
// with this pass, and most need no other, so its sines are computed once.
// The cosine substitution r = a + (b - a) u(t), u = (1 - cos t)/2 = sin^2(t/2), with
// dr = (b - a) sin(t)/2 dt, tabulated at the N-point nodes of the dyadic subintervals of
// [0, pi] down to kTabulatedLevels bisections: every piece starts with the level-0 pass,
// and refinement halves intervals, so most nodes ever used are in the table and their
// sines are computed once.
constexpr unsigned kTabulatedLevels = 5;

template <class Real, unsigned N>
struct SubstitutionTable {
    static constexpr std::size_t kHalf = (N + 1) / 2;
    // Level L, interval i (i < 2^L) starts at offset (2^L - 1) + i; per interval, node i and
    // side (0: +x, 1: -x).
    std::vector<std::array<std::array<Real, 2>, kHalf>> u;
    std::vector<std::array<std::array<Real, 2>, kHalf>> jacobian;  // sin(t)/2
};

template <class Real, unsigned N>
const SubstitutionTable<Real, N>& substitution_table() {
    static const SubstitutionTable<Real, N> table = [] {
        SubstitutionTable<Real, N> t;
        const std::size_t intervals = (std::size_t{1} << (kTabulatedLevels + 1)) - 1;
        t.u.resize(intervals);
        t.jacobian.resize(intervals);
        const auto& x = boost::math::quadrature::gauss_kronrod<Real, N>::abscissa();
        for (unsigned level = 0; level <= kTabulatedLevels; ++level) {
            const std::size_t count = std::size_t{1} << level;
            const Real width = kPi<Real> / Real(count);
            for (std::size_t k = 0; k < count; ++k) {
                const std::size_t slot = count - 1 + k;
                const Real mean = width * (Real(k) + Real(0.5));
                for (std::size_t i = 0; i < x.size(); ++i) {
                    for (std::size_t side = 0; side < 2; ++side) {
                        const Real node = mean + (side == 0 ? Real(1) : Real(-1)) * Real(0.5) * width * x[i];
                        const Real sh = std::sin(Real(0.5) * node);
                        t.u[slot][i][side] = sh * sh;
                        t.jacobian[slot][i][side] = Real(0.5) * std::sin(node);
                    }
                }
            }
        }
        return t;
    }();
    return table;
}

template <class Real>
struct Quad {
    Real value = 0;
    Real error = 0;
    bool converged = true;
};

constexpr std::size_t kMaxIntervals = 400;

// Integrates f over [a, b] with the cosine substitution and an N-point Gauss-Kronrod rule,
// refining the interval of largest error estimate until the summed estimate is
// below abs_tol. Allocation-free.
template <class Real, unsigned N, class F>
Quad<Real> integrate_piece(const F& f, Real a, Real b, Real abs_tol, std::uint32_t& evals) {
    struct Interval {
        Real lo, hi, value, error;
        unsigned level;
        std::size_t index;  // position among the 2^level dyadic intervals of [0, pi]
    };
    const Real width_r = b - a;
    const auto g = [&](Real t) {
        ++evals;
        const Real s = std::sin(Real(0.5) * t);
        return f(a + width_r * s * s) * Real(0.5) * width_r * std::sin(t);
    };
    const auto& tab = substitution_table<Real, N>();
    std::array<Interval, kMaxIntervals> iv;  // filled as it grows: no zeroing of 400 slots
    std::size_t n = 0;
    const auto eval = [&](Real lo, Real hi, unsigned level, std::size_t index) {
        Real err = 0;
        if (level <= kTabulatedLevels) {
            const std::size_t slot = (std::size_t{1} << level) - 1 + index;
            const Real v = combine_rule<Real, N>(
                [&](std::size_t i, Real sign) {
                    ++evals;
                    const std::size_t side = sign < 0 ? 1 : 0;
                    return f(a + width_r * tab.u[slot][i][side]) * width_r * tab.jacobian[slot][i][side];
                },
                Real(0.5) * (hi - lo), &err);
            return Interval{lo, hi, v, err, level, index};
        }
        const Real v = gauss_kronrod_rule<Real, N>(g, lo, hi, &err);
        return Interval{lo, hi, v, err, level, index};
    };
    iv[n++] = eval(Real(0), kPi<Real>, 0, 0);
    Quad<Real> out;
    for (;;) {
        Real total_err = 0;
        std::size_t worst = 0;
        for (std::size_t i = 0; i < n; ++i) {
            total_err += iv[i].error;
            if (iv[i].error > iv[worst].error) worst = i;
        }
        const Real width = iv[worst].hi - iv[worst].lo;
        if (total_err <= abs_tol) break;
        if (n + 1 > kMaxIntervals || width < Real(64) * std::numeric_limits<Real>::epsilon()) {
            out.converged = false;
            break;
        }
        const Real mid = iv[worst].lo + Real(0.5) * width;
        const unsigned level = iv[worst].level + 1;
        const std::size_t index = 2 * iv[worst].index;
        const Interval left = eval(iv[worst].lo, mid, level, index);
        const Interval right = eval(mid, iv[worst].hi, level, index + 1);
        iv[worst] = left;
        iv[n++] = right;
    }
    for (std::size_t i = 0; i < n; ++i) {
        out.value += iv[i].value;
        out.error += iv[i].error;
    }
    return out;
}

// Integral of an analytic function over [lo, hi] to a relative tolerance: one 15-point
// Gauss-Kronrod rule, bisected recursively where its error estimate is too large.
template <class Real, class G>
Real smooth_integral(const G& g, Real lo, Real hi, Real rel_tol, Real* error,
                     std::uint32_t& evals, int depth = 0) {
    Real err = 0;
    const auto counted = [&](Real x) {
        ++evals;
        return g(x);
    };
    const Real v = gauss_kronrod_rule<Real, 15>(counted, lo, hi, &err);
    if (err <= rel_tol * std::abs(v) || depth >= 12) {
        *error += err;
        return v;
    }
    const Real mid = lo + Real(0.5) * (hi - lo);
    return smooth_integral<Real>(g, lo, mid, rel_tol, error, evals, depth + 1) +
           smooth_integral<Real>(g, mid, hi, rel_tol, error, evals, depth + 1);
}

// exp(-x) I0(x) for x >= 0, finite for any x.
template <class Real>
Real bessel_i0_scaled(Real x) {
    if (x < Real(400)) return boost::math::cyl_bessel_i(0, x) * std::exp(-x);
    // Asymptotic series: I0(x) e^-x sqrt(2 pi x) = sum_k ((2k-1)!!)^2 / (k! (8x)^k).
    Real term = 1;
    Real sum = 1;
    for (int k = 1; k < 30; ++k) {
        term *= Real((2 * k - 1) * (2 * k - 1)) / (Real(8) * x * Real(k));
        sum += term;
        if (term < std::numeric_limits<Real>::epsilon() * sum) break;
    }
    return sum / std::sqrt(Real(2) * kPi<Real> * x);
}

// Everything about a scene at one altitude, in the fiber plane's units.
template <class Real>
struct Altitude {
    // scene
    Real f, w, q, R, R_o, rho_f, tan_cone;
    Real cfx, cfy;
    bool gaussian;
    Real k_trunc;
    // altitude
    Real z, v, m, Rb, rb, kappa;
    Real r_z;            // beam radius (top-hat) or 1/e^2 radius (Gaussian)
    Real support;        // radius beyond which the beam carries no (or negligible) weight
    bool truncated;      // the Gaussian's truncation edge lies inside the support
    Real cbx, cby;       // beam centre
    Real ex, ey, e;      // beam centre relative to s*
    Real norm;           // integral of the beam weight over its cross-section
    Real tail;           // bound on the neglected weight fraction (Gaussian)
};

template <class Real>
Altitude<Real> make_altitude(const Scene& s, double z_in, Real tail_budget) {
    Altitude<Real> a{};
    const auto& rc = s.receiver();
    const auto& b = s.beam();
    const auto& al = s.alignment().values();
    const Real A_n = Real(s.fiber().numerical_aperture());
    a.f = Real(rc.focal_length_m());
    a.q = Real(al.q_m);
    a.w = a.f + a.q;
    a.R = Real(0.5) * Real(rc.mirror_diameter_m());
    a.R_o = Real(0.5) * Real(rc.obstruction_diameter_m());
    a.rho_f = Real(0.5) * Real(s.fiber().core_diameter_m());
    a.tan_cone = A_n / std::sqrt((Real(1) - A_n) * (Real(1) + A_n));
    a.cfx = Real(al.fiber_dx_m);
    a.cfy = Real(al.fiber_dy_m);
    a.gaussian = b.profile() == BeamProfile::gaussian;
    a.k_trunc = Real(b.truncation());

    a.z = Real(z_in);
    a.v = a.z * a.f / (a.z - a.f);
    a.m = a.w / a.z - a.q / a.f;
    a.Rb = std::abs(a.m) * a.R;
    a.rb = std::abs(a.m) * a.R_o;
    a.kappa = a.w / a.z;
    a.r_z = Real(0.5) * (Real(b.initial_diameter_m()) + Real(b.divergence_rad()) * a.z);
    a.cbx = Real(al.offset_x_m) + Real(al.tilt_x_rad) * a.z;
    a.cby = Real(al.offset_y_m) + Real(al.tilt_y_rad) * a.z;
    a.ex = a.cbx + a.cfx / a.kappa;  // c_b - s*, s* = -c_f z/w
    a.ey = a.cby + a.cfy / a.kappa;
    a.e = std::hypot(a.ex, a.ey);
    if (a.gaussian) {
        const Real edge = a.k_trunc * a.r_z;
        // Radius beyond which the untruncated Gaussian holds a weight fraction below the
        // budget: exp(-2 r^2/r_z^2) = budget.
        const Real cut = a.r_z * std::sqrt(Real(-0.5) * std::log(tail_budget));
        const Real lost_at_edge = -std::expm1(Real(-2) * a.k_trunc * a.k_trunc);
        a.norm = Real(0.5) * kPi<Real> * a.r_z * a.r_z * lost_at_edge;
        if (edge <= cut) {
            a.support = edge;
            a.truncated = true;
            a.tail = 0;
        } else {
            a.support = cut;
            a.truncated = false;
            a.tail = std::max(Real(0), (std::exp(Real(-2) * (cut / a.r_z) * (cut / a.r_z)) -
                                        std::exp(Real(-2) * a.k_trunc * a.k_trunc)) /
                                           lost_at_edge);
        }
    } else {
        a.support = a.r_z;
        a.truncated = true;
        a.norm = kPi<Real> * a.r_z * a.r_z;
        a.tail = 0;
    }
    return a;
}

// Capture fraction of one scatterer whose annulus centre lies delta from the core centre.
template <class Real>
Real fraction(const Altitude<Real>& a, Real delta) {
    if (a.Rb == Real(0)) return delta < a.rho_f ? Real(1) : Real(0);  // image in focus
    const Real outer = lens_area(a.rho_f, a.Rb, delta);
    const Real inner = a.rb > Real(0) ? lens_area(a.rho_f, a.rb, delta) : Real(0);
    const Real ring = kPi<Real> * (a.Rb - a.rb) * (a.Rb + a.rb);
    return std::clamp((outer - inner) / ring, Real(0), Real(1));
}

// Capture fraction with the acceptance cone, for a scatterer at lateral position (sx, sy).
template <class Real>
Real fraction_with_cone(const Altitude<Real>& a, Real sx, Real sy) {
    // Fiber-plane centres relative to the core centre.
    const Real ax = -sx * a.kappa - a.cfx;
    const Real ay = -sy * a.kappa - a.cfy;
    const Real vz = a.v / a.z;
    if (a.Rb == Real(0)) {
        // In focus: every ray meets at the image point; the cone then selects a part of
        // the pupil annulus, centred on the image's lateral position -s v/z.
        if (!(std::hypot(ax, ay) < a.rho_f)) return Real(0);
        const Real cone_r = a.v * a.tan_cone;
        const Real cx = -sx * vz;
        const Real cy = -sy * vz;
        const Real d = std::hypot(cx, cy);
        const Real ring = kPi<Real> * (a.R - a.R_o) * (a.R + a.R_o);
        const Real in = lens_area(a.R, cone_r, d) - lens_area(a.R_o, cone_r, d);
        return std::clamp(in / ring, Real(0), Real(1));
    }
    const Real cone_r = std::abs(a.v - a.w) * a.tan_cone;
    const Disk<Real> core{Real(0), Real(0), a.rho_f};
    const Disk<Real> cone{-sx * vz - a.cfx, -sy * vz - a.cfy, cone_r};
    const Real outer = detail::disks_intersection_area<Real, 3>({core, Disk<Real>{ax, ay, a.Rb}, cone});
    const Real inner = a.rb > Real(0)
                           ? detail::disks_intersection_area<Real, 3>({core, Disk<Real>{ax, ay, a.rb}, cone})
                           : Real(0);
    const Real ring = kPi<Real> * (a.Rb - a.rb) * (a.Rb + a.rb);
    return std::clamp((outer - inner) / ring, Real(0), Real(1));
}

template <class Real>
struct Evaluation {
    Real eta = 0;
    Real error = 0;
    Path path = Path::closed_form;
    bool cone = false;
    bool converged = true;
    std::uint32_t evals = 0;
};

// Sorted, de-duplicated breakpoints inside (lo, hi), with lo and hi at the ends.
template <class Real, std::size_t N>
std::size_t make_breaks(std::array<Real, N + 2>& out, const std::array<Real, N>& cand, Real lo,
                        Real hi) {
    std::size_t n = 0;
    out[n++] = lo;
    for (const Real c : cand) {
        if (c > lo && c < hi) out[n++] = c;
    }
    std::sort(out.begin() + 1, out.begin() + static_cast<std::ptrdiff_t>(n));
    out[n++] = hi;
    std::size_t k = 1;
    for (std::size_t i = 1; i < n; ++i) {
        if (out[i] > out[k - 1]) out[k++] = out[i];
    }
    return k;
}

template <class Real>
class Evaluator {
public:
    Evaluator(const Scene& scene, Real tol, bool cone)
        : scene_(scene), tol_(tol), cone_enabled_(cone) {}

    // One piece of a 1-D integral, always with the 15-point rule: a 7-point rule at loose
    // tolerances saved 10% of the time but its |K7 - G3| estimate missed a narrow
    // Gaussian's peak by 10x (tests/model/exact_test.cpp, tolerance 0.1).
    template <class F>
    Quad<Real> piece(const F& f, Real a, Real b, Real abs_tol, std::uint32_t& evals) const {
        return integrate_piece<Real, 15>(f, a, b, abs_tol, evals);
    }

    Evaluation<Real> at(double z_m) const {
        check_altitude(scene_, z_m);
        const Real tail_budget = tol_ * Real(1e-3);
        const Altitude<Real> a = make_altitude<Real>(scene_, z_m, tail_budget);
        Evaluation<Real> out;
        out.error = rounding();

        // Point beam: one scatterer.
        if (a.r_z == Real(0)) {
            out.cone = cone_matters(a);
            out.eta = out.cone ? fraction_with_cone(a, a.cbx, a.cby)
                               : fraction(a, a.kappa * a.e);
            out.evals = 1;
            return out;
        }
        out.cone = cone_matters(a);
        if (out.cone) return with_cone(a, out);
        return without_cone(a, out);
    }

private:
    [[nodiscard]] Real rounding() const {
        return Real(32) * std::numeric_limits<Real>::epsilon();
    }

    // The largest ray slope |s/z + p/v| over the beam support and the pupil.
    [[nodiscard]] bool cone_matters(const Altitude<Real>& a) const {
        if (!cone_enabled_) return false;
        const Real s_max = std::hypot(a.cbx, a.cby) + a.support;
        return s_max / a.z + a.R / a.v > a.tan_cone;
    }

    // Beam weight at distance rho from the beam centre (unnormalised).
    [[nodiscard]] static Real weight(const Altitude<Real>& a, Real rho) {
        if (!a.gaussian) return Real(1);
        const Real t = rho / a.r_z;
        return std::exp(Real(-2) * t * t);
    }

    // W(r): the beam weight integrated over the circle of radius r about s*.
    // Returns it with, where an inner quadrature was needed, its error added to *err.
    Real ring_weight(const Altitude<Real>& a, Real r, Real* err, std::uint32_t& evals,
                     bool& nested) const {
        const Real e = a.e;
        if (e == Real(0)) return r <= a.support ? Real(2) * kPi<Real> * weight(a, r) : Real(0);
        // Half-angle phi0 of the arc inside the support edge, as c = cos(phi0).
        const bool full_circle = r + e <= a.support;
        Real c = Real(-1);
        if (!full_circle) {
            if (r >= e + a.support || r <= e - a.support) return Real(0);
            // c = (r^2 + e^2 - support^2)/(2 r e), factored against cancellation.
            c = std::clamp(((r - a.support) * (r + a.support) + e * e) / (Real(2) * r * e),
                           Real(-1), Real(1));
        }
        if (!a.gaussian) return Real(2) * std::acos(c);
        const Real t = (r - e) / a.r_z;
        const Real scale = std::exp(Real(-2) * t * t);
        const Real kappa = Real(4) * r * e / (a.r_z * a.r_z);
        if (full_circle || !a.truncated) {
            return Real(2) * kPi<Real> * scale * bessel_i0_scaled(kappa);
        }
        // Truncated Gaussian, partial arc: A = integral_0^phi0 exp(-2 kappa sin^2(phi/2)) dphi,
        // analytic; its relative error is tracked in *err. In t = sin(phi/2) no node needs
        // trigonometry: A = integral_0^t0 2 exp(-2 kappa t^2) / sqrt(1 - t^2) dt with
        // t0 = sin(phi0/2) = sqrt((1 - c)/2). Past phi0 = 2 pi/3 (c < -1/2) the square root
        // steepens towards its endpoint singularity, so the arc is then the whole half
        // circle, pi I0e(kappa) in closed form, less the rest from phi0 to pi, which in
        // s = cos(phi/2) is integral_0^s0 2 exp(-2 kappa (1 - s^2)) / sqrt(1 - s^2) ds,
        // s0 = sqrt((1 + c)/2) < 1/2.
        nested = true;
        Real inner_err = 0;
        Real inner = 0;
        if (c >= Real(-0.5)) {
            const auto g = [&](Real u) {
                return Real(2) * std::exp(Real(-2) * kappa * u * u) / std::sqrt((Real(1) - u) * (Real(1) + u));
            };
            const Real t0 = std::sqrt(Real(0.5) * (Real(1) - c));
            inner = smooth_integral<Real>(g, Real(0), t0, tol_ * Real(0.01), &inner_err, evals);
        } else {
            const auto g = [&](Real u) {
                const Real one_less = (Real(1) - u) * (Real(1) + u);
                return Real(2) * std::exp(Real(-2) * kappa * one_less) / std::sqrt(one_less);
            };
            const Real s0 = std::sqrt(Real(0.5) * (Real(1) + c));
            const Real half = kPi<Real> * bessel_i0_scaled(kappa);
            // The integrand falls with phi, so the rest (an arc under pi/3) is at most half
            // of A: its error relative to A is at most half the one asked of it.
            const Real rest = smooth_integral<Real>(g, Real(0), s0, tol_ * Real(0.01), &inner_err, evals);
            inner = half - rest;
        }
        if (err && inner > Real(0)) *err = std::max(*err, inner_err / inner);
        return Real(2) * scale * inner;
    }

    Evaluation<Real> without_cone(const Altitude<Real>& a, Evaluation<Real> out) const {
        const Real e = a.e;
        const Real r_lo = std::max(Real(0), e - a.support);
        const Real r_hi = e + a.support;
        const Real d_lo = a.kappa * r_lo;
        const Real d_hi = a.kappa * r_hi;
        // Whole beam captured, or nothing reaches the core: closed form.
        if (d_hi + a.Rb <= a.rho_f) {
            out.eta = Real(1) - a.tail;
            out.error += a.tail;
            return out;
        }
        if (d_lo >= a.rho_f + a.Rb || d_hi + a.rho_f <= a.rb) {
            out.eta = 0;
            return out;
        }
        const Real ik = Real(1) / a.kappa;
        const std::array<Real, 6> cand{
            std::abs(a.rho_f - a.Rb) * ik, (a.rho_f + a.Rb) * ik, std::abs(a.rho_f - a.rb) * ik,
            (a.rho_f + a.rb) * ik,        std::abs(a.support - e), a.support + e};
        std::array<Real, 8> br{};
        const std::size_t nb = make_breaks<Real, 6>(br, cand, r_lo, r_hi);

        const Real abs_tol = Real(0.5) * tol_ * a.norm;
        const Real piece_tol = abs_tol / Real(nb);
        Real sum = 0;
        Real err = 0;
        bool quadrature = false;
        bool nested = false;
        for (std::size_t i = 0; i + 1 < nb; ++i) {
            const Real lo = br[i];
            const Real hi = br[i + 1];
            const Real dm = a.kappa * Real(0.5) * (lo + hi);
            const bool none = dm >= a.rho_f + a.Rb || dm + a.rho_f <= a.rb;
            if (none) continue;
            const bool all = dm + a.Rb <= a.rho_f;
            if (all) {
                // F = 1 on this piece: the weight alone, in closed form where it exists.
                if (e == Real(0)) {
                    sum += closed_mass_centred(a, lo, hi);
                    continue;
                }
                if (!a.gaussian) {
                    sum += lens_area(hi, a.support, e) - lens_area(lo, a.support, e);
                    continue;
                }
            }
            // A piece whose whole contribution is bounded below its share of the tolerance
            // costs nothing: 0 <= contribution <= F_max * mass, so take the midpoint and
            // half the bound as the error. F <= fiber area / ring area when the ring is the
            // larger; the mass is a closed form for a centred beam and for a top-hat.
            if (e == Real(0) || !a.gaussian) {
                const Real mass = e == Real(0)
                                      ? closed_mass_centred(a, lo, hi)
                                      : lens_area(hi, a.support, e) - lens_area(lo, a.support, e);
                const Real ring = (a.Rb - a.rb) * (a.Rb + a.rb);
                const Real f_max = std::min(Real(1), a.rho_f * a.rho_f / ring);
                const Real bound = f_max * std::max(mass, Real(0));
                if (bound <= piece_tol) {
                    sum += Real(0.5) * bound;
                    err += Real(0.5) * bound;
                    continue;
                }
            }
            quadrature = true;
            Real inner_err = 0;  // largest relative error of an inner arc integral
            const auto f = [&](Real r) {
                const Real W = ring_weight(a, r, &inner_err, out.evals, nested);
                if (W == Real(0)) return Real(0);
                return (all ? Real(1) : fraction(a, a.kappa * r)) * W * r;
            };
            const Quad<Real> qd = piece(f, lo, hi, piece_tol, out.evals);
            sum += qd.value;
            // inner_err is the largest relative error of an arc weight on this piece.
            err += qd.error + inner_err * std::abs(qd.value);
            out.converged = out.converged && qd.converged;
        }
        out.eta = std::clamp(sum / a.norm, Real(0), Real(1));
        out.error += err / a.norm + a.tail;
        out.path = !quadrature ? Path::closed_form
                   : nested    ? Path::nested_2d
                   : e == Real(0) ? Path::radial_1d
                                  : Path::offset_1d;
        out.converged = out.converged && out.error <= tol_;
        return out;
    }

    // Weight of the centred beam between radii lo and hi.
    static Real closed_mass_centred(const Altitude<Real>& a, Real lo, Real hi) {
        if (!a.gaussian) return kPi<Real> * (hi - lo) * (hi + lo);
        const Real tl = lo / a.r_z;
        const Real th = hi / a.r_z;
        return Real(0.5) * kPi<Real> * a.r_z * a.r_z *
               (std::exp(Real(-2) * tl * tl) - std::exp(Real(-2) * th * th));
    }

    Evaluation<Real> with_cone(const Altitude<Real>& a, Evaluation<Real> out) const {
        const bool on_axis = a.cfx == Real(0) && a.cfy == Real(0) && a.cbx == Real(0) &&
                             a.cby == Real(0);
        const Real abs_tol = Real(0.5) * tol_ * a.norm;
        if (on_axis) {
            // Every centre lies on the line through the axis and the scatterer: 1-D.
            const Real cone_r = std::abs(a.v - a.w) * a.tan_cone;
            const Real vz = a.v / a.z;
            const Real ik = Real(1) / a.kappa;
            const Real mv = std::abs(a.m) * vz;  // cone-to-annulus distance per unit r
            const Real big = std::numeric_limits<Real>::max();
            const auto safe_div = [&](Real x, Real y) { return y > Real(0) ? x / y : big; };
            const std::array<Real, 12> cand{
                std::abs(a.rho_f - a.Rb) * ik,   (a.rho_f + a.Rb) * ik,
                std::abs(a.rho_f - a.rb) * ik,   (a.rho_f + a.rb) * ik,
                std::abs(a.rho_f - cone_r) / vz, (a.rho_f + cone_r) / vz,
                safe_div(std::abs(a.Rb - cone_r), mv), safe_div(a.Rb + cone_r, mv),
                safe_div(std::abs(a.rb - cone_r), mv), safe_div(a.rb + cone_r, mv),
                a.support, a.support};
            std::array<Real, 14> br{};
            const std::size_t nb = make_breaks<Real, 12>(br, cand, Real(0), a.support);
            Real sum = 0;
            Real err = 0;
            const auto f = [&](Real r) {
                return fraction_with_cone(a, r, Real(0)) * Real(2) * kPi<Real> * weight(a, r) * r;
            };
            for (std::size_t i = 0; i + 1 < nb; ++i) {
                const Quad<Real> qd =
                    piece(f, br[i], br[i + 1], abs_tol / Real(nb), out.evals);
                sum += qd.value;
                err += qd.error;
                out.converged = out.converged && qd.converged;
            }
            out.eta = std::clamp(sum / a.norm, Real(0), Real(1));
            out.error += err / a.norm + a.tail;
            out.path = Path::radial_1d;
            out.converged = out.converged && out.error <= tol_;
            return out;
        }
        // General: polar coordinates (rho, phi) about the beam centre. F has kinks where two
        // of the circles (core, blur annulus edges, cone) are tangent; in the scatterer
        // plane each such condition is a circle (centre c_k, radius a_k), so the kinks lie
        // where the circle of radius rho about c_b crosses one: closed-form angles. The
        // outer integrand has kinks where it is tangent to one: rho = |d_k +- a_k|.
        const Real vz = a.v / a.z;
        const Real cone_r = std::abs(a.v - a.w) * a.tan_cone;
        const Real vw = std::abs(a.v - a.w) / a.z;  // cone-to-annulus distance per unit |s|
        struct Circle {
            Real x, y, r;
        };
        std::array<Circle, 12> kinks{};
        std::size_t nk = 0;
        const auto add = [&](Real cx, Real cy, Real r) {
            if (std::isfinite(r) && r > Real(0)) kinks[nk++] = Circle{cx, cy, r};
        };
        const Real sx = -a.cfx / a.kappa, sy = -a.cfy / a.kappa;  // s*: core vs annulus
        const Real ox = -a.cfx / vz, oy = -a.cfy / vz;            // core vs cone
        for (const Real edge : {a.Rb, a.rb}) {
            add(sx, sy, std::abs(a.rho_f - edge) / a.kappa);
            add(sx, sy, (a.rho_f + edge) / a.kappa);
            if (vw > Real(0)) {
                add(Real(0), Real(0), std::abs(edge - cone_r) / vw);
                add(Real(0), Real(0), (edge + cone_r) / vw);
            }
        }
        add(ox, oy, std::abs(a.rho_f - cone_r) / vz);
        add(ox, oy, (a.rho_f + cone_r) / vz);

        std::array<Real, 2 * 12> rho_cand{};
        for (std::size_t k = 0; k < nk; ++k) {
            const Real d = std::hypot(kinks[k].x - a.cbx, kinks[k].y - a.cby);
            rho_cand[2 * k] = std::abs(d - kinks[k].r);
            rho_cand[2 * k + 1] = d + kinks[k].r;
        }
        std::array<Real, 2 * 12 + 2> rho_br{};
        const std::size_t n_rho = make_breaks<Real, 24>(rho_br, rho_cand, Real(0), a.support);

        Real inner_err_max = 0;  // largest absolute error of an angular integral
        const Real inner_tol = Real(2) * kPi<Real> * tol_ * Real(0.25);
        const auto f = [&](Real rho) {
            const auto g = [&](Real phi) {
                return fraction_with_cone(a, a.cbx + rho * std::cos(phi), a.cby + rho * std::sin(phi));
            };
            // Angular breakpoints on [0, 2 pi).
            std::array<Real, 2 * 12 + 1> ang{};
            std::size_t na = 0;
            for (std::size_t k = 0; k < nk; ++k) {
                const Real dx = kinks[k].x - a.cbx, dy = kinks[k].y - a.cby;
                const Real d = std::hypot(dx, dy);
                if (d == Real(0) || rho == Real(0)) continue;
                const Real c = ((rho - kinks[k].r) * (rho + kinks[k].r) + d * d) / (Real(2) * rho * d);
                if (!(c > Real(-1) && c < Real(1))) continue;
                const Real base = std::atan2(dy, dx);
                const Real half = std::acos(c);
                for (const Real t : {base - half, base + half}) {
                    Real u = std::fmod(t, Real(2) * kPi<Real>);
                    if (u < Real(0)) u += Real(2) * kPi<Real>;
                    ang[na++] = u;
                }
            }
            std::sort(ang.begin(), ang.begin() + static_cast<std::ptrdiff_t>(na));
            if (na == 0) ang[na++] = Real(0);
            Real total = 0;
            Real e_in = 0;
            const Real per = inner_tol / Real(na);
            for (std::size_t k = 0; k < na; ++k) {
                const Real lo = ang[k];
                const Real hi = k + 1 < na ? ang[k + 1] : ang[0] + Real(2) * kPi<Real>;
                if (!(hi > lo)) continue;
                const Quad<Real> qd = piece(g, lo, hi, per, out.evals);
                total += qd.value;
                e_in += qd.error;
            }
            inner_err_max = std::max(inner_err_max, e_in);
            return weight(a, rho) * rho * total;
        };
        Real sum = 0;
        Real err = 0;
        bool converged = true;
        for (std::size_t i = 0; i + 1 < n_rho; ++i) {
            const Quad<Real> qd =
                piece(f, rho_br[i], rho_br[i + 1], abs_tol / Real(n_rho), out.evals);
            sum += qd.value;
            err += qd.error;
            converged = converged && qd.converged;
        }
        out.eta = std::clamp(sum / a.norm, Real(0), Real(1));
        // Angular errors of at most inner_err_max per radius weigh at most
        // inner_err_max/(2 pi) in eta (the weight integrates to norm/(2 pi)).
        out.error += err / a.norm + inner_err_max / (Real(2) * kPi<Real>) + a.tail;
        out.path = Path::nested_2d;
        out.converged = converged && out.error <= tol_;
        return out;
    }

    const Scene& scene_;
    Real tol_;
    bool cone_enabled_;
};

void check_tolerance(double tol) {
    if (!(std::isfinite(tol) && tol >= 1e-14 && tol <= 0.1)) {
        throw ParameterError("tolerance", tol, "finite and in [1e-14, 0.1]");
    }
}

}  // namespace

double signal_strength(double eta, double z_m) noexcept {
    const double r = kReferenceAltitude_m / z_m;
    return eta * r * r;
}

std::string_view to_string(Path path) noexcept {
    switch (path) {
        case Path::closed_form: return "closed_form";
        case Path::radial_1d: return "radial_1d";
        case Path::offset_1d: return "offset_1d";
        case Path::nested_2d: return "nested_2d";
        case Path::interpolated: return "interpolated";
    }
    return "unknown";
}

ExactModel::ExactModel(const Scene& scene, ExactOptions options)
    : scene_(scene), options_(options) {
    check_tolerance(options_.tolerance);
}

EfficiencyResult ExactModel::at(double z_m) const {
    const Evaluator<double> ev(scene_, options_.tolerance, options_.acceptance_cone);
    const Evaluation<double> r = ev.at(z_m);
    return EfficiencyResult{r.eta, r.error, r.path, r.cone, r.converged, r.evals};
}

std::vector<EfficiencyResult> ExactModel::on_grid(std::span<const double> z_m) const {
    for (const double z : z_m) check_altitude(scene_, z);
    const Evaluator<double> ev(scene_, options_.tolerance, options_.acceptance_cone);
    const Evaluator<double> node(scene_, detail::node_tolerance(options_.tolerance),
                                 options_.acceptance_cone);
    const detail::EvaluateAt evaluate = [&](double z, bool at_node) {
        const Evaluation<double> r = (at_node ? node : ev).at(z);
        return EfficiencyResult{r.eta, r.error, r.path, r.cone, r.converged, r.evals};
    };
    return detail::interpolate_grid(z_m, options_.tolerance, evaluate);
}

ExtendedResult exact_efficiency_extended(const Scene& scene, double z_m, long double tolerance,
                                         bool acceptance_cone) {
    if (!(std::isfinite(tolerance) && tolerance >= 1e-17L && tolerance <= 0.1L)) {
        throw ParameterError("tolerance", static_cast<double>(tolerance),
                             "finite and in [1e-17, 0.1]");
    }
    const Evaluator<long double> ev(scene, tolerance, acceptance_cone);
    const Evaluation<long double> r = ev.at(z_m);
    return ExtendedResult{r.eta, r.error, r.path};
}

}  // namespace lidar::model
