// The range-gate kernel of a digitizer bin and quadrature against it. Private to
// lidar::model; shared by the signal simulation and the focus estimator so that both
// integrate a bin the same way.
//
// Bin i records ranges [r, r + dz]; a rectangular pulse of length L = c tau/2 smears
// that box over [r - L, r + dz]: the kernel is the box convolved with the pulse box of
// unit area, a trapezoid whose integral is dz (unit plateau when L <= dz). The trapezoid
// is symmetric about its centre r + (dz - L)/2, which is therefore its centroid (L/2 below
// the gate's own centre r + dz/2).
//
// A return g(z) that is smooth over the bin is integrated by Gauss rules for the kernel's
// own weight, built from the kernel's moments: the 2-node rule (exact for cubic g) and the
// 3-node rule (exact for quintic g; its middle node is the centroid). Their difference
// estimates the error of the 2-node rule; where it is within the tolerance the 3-node value
// is returned (5 evaluations). Elsewhere each linear piece of the kernel is integrated
// adaptively: Simpson's rule on K g with Richardson's correction, bisecting until the
// halves agree with the whole.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>

namespace lidar::model::detail {

struct QuadratureNodes2 {
    std::array<double, 2> x;
    std::array<double, 2> w;
};

// 2-node Gauss rule for a weight with moments m0..m3 about the origin (in any scaled
// coordinate): roots of the monic orthogonal quadratic.
inline QuadratureNodes2 gauss2_from_moments(double m0, double m1, double m2, double m3) {
    // x^2 + alpha x + beta orthogonal to 1 and x.
    const double det = m1 * m1 - m0 * m2;  // < 0 for a positive weight
    const double alpha = (m0 * m3 - m1 * m2) / det;
    const double beta = (m2 * m2 - m1 * m3) / det;
    const double disc = std::sqrt(std::max(0.0, 0.25 * alpha * alpha - beta));
    const double x1 = -0.5 * alpha - disc;
    const double x2 = -0.5 * alpha + disc;
    if (!(x2 > x1)) {  // degenerate weight (a point mass): one node carries it all
        return {{x1, x1}, {m0, 0.0}};
    }
    const double w1 = (m1 - x2 * m0) / (x1 - x2);
    return {{x1, x2}, {w1, m0 - w1}};
}

// Moments integral_a^b x^k (p + s x) dx, k = 0..K-1, of the linear weight p + s x.
template <std::size_t K = 4>
std::array<double, K> linear_moments(double a, double b, double p, double s) {
    std::array<double, K> m{};
    double ak = 1.0;  // a^k
    double bk = 1.0;
    for (std::size_t k = 0; k < K; ++k) {
        const double a1 = ak * a;  // a^(k+1)
        const double b1 = bk * b;
        m[k] = p * (b1 - a1) / static_cast<double>(k + 1) +
               s * (b1 * b - a1 * a) / static_cast<double>(k + 2);
        ak = a1;
        bk = b1;
    }
    return m;
}

// Moments integral_a^b x^k w(x) dx, k = 0..K-1, of the weight that goes linearly from wa at
// x = a to wb at x = b, written without dividing by b - a: with P_n = sum_{i=0}^n a^i b^(n-i)
// = (b^(n+1) - a^(n+1))/(b - a),
//     m_k = (b - a) wa P_k/(k + 1) + (wb - wa) [P_(k+1)/(k + 2) - a P_k/(k + 1)].
// No slope (wb - wa)/(b - a) appears, so a ramp however short (a pulse far shorter than the
// bin, or one whose ends round to the same scaled coordinate) has finite moments, with an
// absolute error of a few ulp of max(|a|, |b|)^k max(wa, wb).
template <std::size_t K>
std::array<double, K> ramp_moments(double a, double b, double wa, double wb) {
    // P_n for n = 0..K by P_n = b P_(n-1) + a^n.
    std::array<double, K + 1> P{};
    double an = 1.0;
    P[0] = 1.0;
    for (std::size_t n = 1; n <= K; ++n) {
        an *= a;
        P[n] = b * P[n - 1] + an;
    }
    std::array<double, K> m{};
    for (std::size_t k = 0; k < K; ++k) {
        const double pk = P[k] / static_cast<double>(k + 1);
        m[k] = (b - a) * wa * pk + (wb - wa) * (P[k + 1] / static_cast<double>(k + 2) - a * pk);
    }
    return m;
}

class GateKernel {
  public:
    GateKernel(double bin_start_m, double bin_width_m, double pulse_length_m) noexcept
        : x0_(bin_start_m - pulse_length_m), x3_(bin_start_m + bin_width_m), width_(bin_width_m) {
        const double rise = std::min(bin_width_m, pulse_length_m);
        x1_ = x0_ + rise;
        x2_ = x3_ - rise;
        height_ = pulse_length_m > 0.0 ? rise / pulse_length_m : 1.0;
        centre_ = 0.5 * (x0_ + x3_);
        half_ = 0.5 * (x3_ - x0_);
        // Even moments in t = (z - centre)/half, summed over the three linear pieces (the
        // odd ones vanish: the trapezoid is symmetric about its centre).
        std::array<double, 6> m{};
        for (const Piece& p : pieces()) {
            if (!(p.b > p.a)) continue;
            const double ta = (p.a - centre_) / half_;
            const double tb = (p.b - centre_) / half_;
            const auto mk = ramp_moments<6>(ta, tb, p.wa, p.wb);
            for (std::size_t k = 0; k < 6; ++k) m[k] += mk[k] * half_;
        }
        // 2-node rule: t = -+sqrt(m2/m0), each weight m0/2.
        const double t2 = std::sqrt(m[2] / m[0]);
        node_ = {centre_ - half_ * t2, centre_ + half_ * t2};
        weight_ = {0.5 * m[0], 0.5 * m[0]};
        // 3-node rule: t = 0, -+sqrt(m4/m2); outer weights m2^2/(2 m4), centre the rest.
        const double t3 = std::sqrt(m[4] / m[2]);
        const double outer = 0.5 * m[2] * m[2] / m[4];
        node3_ = {centre_ - half_ * t3, centre_, centre_ + half_ * t3};
        weight3_ = {outer, m[0] - 2.0 * outer, outer};
        centroid_ = centre_;
    }

    [[nodiscard]] double lo() const noexcept { return x0_; }
    [[nodiscard]] double hi() const noexcept { return x3_; }
    [[nodiscard]] double integral() const noexcept { return width_; }
    /// The kernel's centre of mass r + (dz - L)/2 (the trapezoid is symmetric about it).
    [[nodiscard]] double centroid() const noexcept { return centroid_; }
    /// 2-node Gauss rule for the kernel weight (exact for cubics).
    [[nodiscard]] const std::array<double, 2>& nodes() const noexcept { return node_; }
    [[nodiscard]] const std::array<double, 2>& weights() const noexcept { return weight_; }
    /// 3-node Gauss rule for the kernel weight (exact for quintics); node 1 is the centroid.
    [[nodiscard]] const std::array<double, 3>& nodes3() const noexcept { return node3_; }
    [[nodiscard]] const std::array<double, 3>& weights3() const noexcept { return weight3_; }
    /// K(z): 0 outside [lo, hi], linear on the ramps, the plateau height between.
    [[nodiscard]] double operator()(double z) const noexcept {
        if (!(z > x0_) || !(z < x3_)) return 0.0;
        if (z < x1_) return height_ * (z - x0_) / (x1_ - x0_);
        if (z > x2_) return height_ * (x3_ - z) / (x3_ - x2_);
        return height_;
    }

    struct Piece {
        double a, b, wa, wb;
    };
    [[nodiscard]] std::array<Piece, 3> pieces() const noexcept {
        return {Piece{x0_, x1_, 0.0, height_}, Piece{x1_, x2_, height_, height_},
                Piece{x2_, x3_, height_, 0.0}};
    }

  private:
    double x0_, x1_, x2_, x3_;
    double width_;
    double height_ = 1.0;
    double centre_ = 0.0;
    double half_ = 1.0;
    double centroid_ = 0.0;
    std::array<double, 2> node_{};
    std::array<double, 2> weight_{};
    std::array<double, 3> node3_{};
    std::array<double, 3> weight3_{};
};

struct GateIntegral {
    double value = 0.0;
    bool refined = false;  ///< more than the base rules were needed
    std::uint32_t evaluations = 0;
    /// false when the evaluation budget ran out before every interval met its tolerance
    /// (an integrand noisier than the tolerance asked of it).
    bool converged = true;
};

namespace gate_detail {

// Bisection depth limit of the adaptive pieces. A jump of g (a sharp layer edge) never
// passes the halving test, so its interval is bisected to this depth: the error left is at
// most |jump| * (piece width) * 2^-32, below 1e-9 of the bin's integral for a jump no larger
// than the return itself; a kink converges long before.
inline constexpr int kMaxDepth = 32;
// Evaluation budget of one gate integral. The halving test also keeps failing where g
// carries noise above the tolerance (an eta computed to a looser tolerance than the gate
// integral asks): without a budget the bisection tree would grow to 2^kMaxDepth leaves.
// A jump costs about 2 kMaxDepth evaluations; the budget allows many of them per bin.
inline constexpr std::uint32_t kMaxEvaluations = 2000;

// Adaptive Simpson on [a, b] for h = K f (K linear there, so h is as smooth as f), with
// h(a), h(m), h(b) and the Simpson value `whole` already known. The halves' Simpson sum S2
// is accepted with Richardson's correction, S2 + (S2 - S1)/15 (Boole's rule, exact for
// quintic h), when |S2 - S1| <= 15 tol; tol halves with each bisection, so the leaves'
// errors sum to at most the piece's tolerance. The endpoints are sampled at every level,
// so a kink anywhere inside an interval shows in S2 - S1 (a 2-point Gauss rule never
// samples the outer 10 % of its interval, and bisection would eventually hide a kink
// there).
template <class H>
double adaptive_simpson(const H& h, double a, double b, double ha, double hm, double hb,
                        double whole, double tol, int depth, std::uint32_t& evals) {
    const double m = 0.5 * (a + b);
    const double hl = h(0.5 * (a + m));
    const double hr = h(0.5 * (m + b));
    evals += 2;
    const double left = (m - a) / 6.0 * (ha + 4.0 * hl + hm);
    const double right = (b - m) / 6.0 * (hm + 4.0 * hr + hb);
    const double delta = left + right - whole;
    if (std::abs(delta) <= 15.0 * tol || depth >= kMaxDepth || evals >= kMaxEvaluations) {
        return left + right + delta / 15.0;
    }
    return adaptive_simpson(h, a, m, ha, hl, hm, left, 0.5 * tol, depth + 1, evals) +
           adaptive_simpson(h, m, b, hm, hr, hb, right, 0.5 * tol, depth + 1, evals);
}

// integral_a^b w(z) f(z) dz, w linear from wa to wb, to tol. fa = f(a) (or its limit from
// above) is given; f(b) is returned in fb for the next piece.
template <class F>
double linear_piece(const F& f, double a, double b, double wa, double wb, double fa, double tol,
                    double& fb, std::uint32_t& evals) {
    const double m = 0.5 * (a + b);
    const double fm = f(m);
    fb = f(b);
    evals += 2;
    const double slope = (wb - wa) / (b - a);
    const auto h = [&](double z) { return (wa + slope * (z - a)) * f(z); };
    const double ha = wa * fa;
    const double hm = 0.5 * (wa + wb) * fm;
    const double hb = wb * fb;
    const double whole = (b - a) / 6.0 * (ha + 4.0 * hm + hb);
    return adaptive_simpson(h, a, b, ha, hm, hb, whole, tol, 0, evals);
}

}  // namespace gate_detail

/// integral f(z) K(z) dz to max(rel_tol |value|, abs_tol). f must be finite on the
/// kernel's closed support. abs_tol must not be below the noise of f times the bin's
/// kernel mass (f computed by a quadrature of its own: its absolute tolerance), or the
/// refinement chases that noise until the evaluation budget runs out (converged = false).
/// The base rules see g only between their outer nodes (the inner 78 % of the support for
/// a box kernel): a kink closer to the support's ends than that is not detected there.
template <class F>
GateIntegral integrate_gate(const GateKernel& k, const F& f, double rel_tol, double abs_tol) {
    GateIntegral out;
    const auto& n2 = k.nodes();
    const auto& w2 = k.weights();
    const auto& n3 = k.nodes3();
    const auto& w3 = k.weights3();
    const double g2 = w2[0] * f(n2[0]) + w2[1] * f(n2[1]);
    const double g3 = w3[0] * f(n3[0]) + w3[1] * f(n3[1]) + w3[2] * f(n3[2]);
    out.evaluations = 5;
    const double tol = std::max(rel_tol * std::abs(g3), abs_tol);
    if (std::abs(g3 - g2) <= tol) {
        out.value = g3;
        return out;
    }
    out.refined = true;
    double sum = 0.0;
    double fa = f(k.lo());
    out.evaluations += 1;
    for (const auto& p : k.pieces()) {
        if (!(p.b > p.a)) continue;
        sum +=
            gate_detail::linear_piece(f, p.a, p.b, p.wa, p.wb, fa, tol / 3.0, fa, out.evaluations);
    }
    out.value = sum;
    out.converged = out.evaluations < gate_detail::kMaxEvaluations;
    return out;
}

/// integral over z > z_cut of f(z) K(z) dz: the kernel cut at z_cut, where g is known to
/// jump (no real image at or below the focal length). f is evaluated only above z_cut (at
/// the cut itself, one ulp above it). A kernel wholly above the cut takes integrate_gate;
/// wholly at or below it, 0 with no evaluation; a kernel that straddles it is integrated
/// piece by piece from the cut (refined = true).
template <class F>
GateIntegral integrate_gate_above(const GateKernel& k, double z_cut, const F& f, double rel_tol,
                                  double abs_tol) {
    if (!(z_cut > k.lo())) return integrate_gate(k, f, rel_tol, abs_tol);
    GateIntegral out;
    if (!(z_cut < k.hi())) return out;
    out.refined = true;
    // Scale of the result for the relative tolerance: the centroid rule on the part above
    // the cut.
    const double z_above = std::nextafter(z_cut, k.hi());
    const double scale = std::abs(f(std::max(z_above, k.centroid()))) * k.integral();
    out.evaluations = 1;
    const double tol = std::max(rel_tol * scale, abs_tol);
    double sum = 0.0;
    double fa = f(z_above);
    out.evaluations += 1;
    for (const auto& p : k.pieces()) {
        if (!(p.b > z_cut) || !(p.b > p.a)) continue;
        double a = p.a;
        double wa = p.wa;
        if (z_cut >= p.a) {
            wa = p.wa + (p.wb - p.wa) * ((z_cut - p.a) / (p.b - p.a));
            a = z_cut;
        }
        sum += gate_detail::linear_piece(f, a, p.b, wa, p.wb, fa, tol / 3.0, fa, out.evaluations);
    }
    out.value = sum;
    out.converged = out.evaluations < gate_detail::kMaxEvaluations;
    return out;
}

}  // namespace lidar::model::detail
