// Tests of the range-gate kernel and its quadrature (model/src/gate_kernel.hpp, private).
//
// References are computed independently of the kernel's moment code: the kernel is written
// as its three linear pieces and each piece is integrated in long double, by a 10-point
// Gauss-Legendre rule (exact for the polynomial integrands, degree <= 19) or by adaptive
// Gauss-Kronrod split at every kink of the integrand (accurate to ~1e-17 relative).
//
// Tolerances: "exact" rules are checked to 1e-13 relative, a few hundred ulp: the moments
// are sums of terms of the size of the result, and the node positions carry the rounding
// of a square root and of the kernel's corner coordinates. Adaptive results are checked
// against the tolerance they were asked for.
#include "gate_kernel.hpp"

#include <gtest/gtest.h>

#include <array>
#include <bit>
#include <boost/math/quadrature/gauss.hpp>
#include <boost/math/quadrature/gauss_kronrod.hpp>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <vector>

namespace lidar::model::detail {
namespace {

using LongFn = std::function<long double(long double)>;

// integral K(z) f(z) dz in long double, split at the kernel's corners and at `splits`.
long double reference_integral(const GateKernel& k, const LongFn& f,
                               std::vector<double> splits = {}, bool polynomial = false) {
    long double total = 0.0L;
    for (const auto& p : k.pieces()) {
        if (!(p.b > p.a)) continue;
        const long double a = p.a;
        const long double b = p.b;
        const long double wa = p.wa;
        const long double wb = p.wb;
        const auto weighted = [&](long double z) {
            return (wa + (wb - wa) * (z - a) / (b - a)) * f(z);
        };
        std::vector<long double> edges{a};
        for (double s : splits) {
            if (s > p.a && s < p.b) edges.push_back(s);
        }
        edges.push_back(b);
        for (std::size_t i = 0; i + 1 < edges.size(); ++i) {
            if (polynomial) {
                total += boost::math::quadrature::gauss<long double, 10>::integrate(
                    weighted, edges[i], edges[i + 1]);
            } else {
                total += boost::math::quadrature::gauss_kronrod<long double, 31>::integrate(
                    weighted, edges[i], edges[i + 1], 15, 1e-17L);
            }
        }
    }
    return total;
}

// Kernels with the pulse shorter than, equal to, longer than the bin, and none.
struct KernelCase {
    double start, width, pulse;
};
constexpr std::array<KernelCase, 5> kKernels = {{
    {1000.0, 3.7474, 0.0},
    {1000.0, 3.7474, 1.499},
    {1000.0, 3.7474, 3.7474},
    {250.0, 1.5, 4.2},
    {12.0, 0.15, 30.0},
}};

double rel_err(double value, long double ref) {
    return static_cast<double>(std::abs(static_cast<long double>(value) - ref) / std::abs(ref));
}

// ---------------------------------------------------------------------------------------
// The kernel itself

TEST(GateKernel, TrapezoidShapeSupportAndUnitMass) {
    for (const KernelCase& c : kKernels) {
        const GateKernel k(c.start, c.width, c.pulse);
        EXPECT_DOUBLE_EQ(k.lo(), c.start - c.pulse);
        EXPECT_DOUBLE_EQ(k.hi(), c.start + c.width);
        EXPECT_EQ(k.integral(), c.width);
        // Plateau height min(1, dz/L); centroid r + (dz - L)/2.
        const double plateau = c.pulse > c.width ? c.width / c.pulse : 1.0;
        EXPECT_NEAR(k(k.centroid()), plateau, 1e-12);
        EXPECT_NEAR(k.centroid(), c.start + 0.5 * (c.width - c.pulse), 1e-12);
        EXPECT_EQ(k(k.lo() - 1e-9), 0.0);
        EXPECT_EQ(k(k.hi() + 1e-9), 0.0);
        // Both rules carry the kernel's mass dz, with positive weights inside the support.
        EXPECT_NEAR(k.weights()[0] + k.weights()[1], c.width, 1e-13 * c.width);
        EXPECT_NEAR(k.weights3()[0] + k.weights3()[1] + k.weights3()[2], c.width, 1e-13 * c.width);
        for (std::size_t j = 0; j < 2; ++j) {
            EXPECT_GT(k.weights()[j], 0.0);
            EXPECT_GT(k.nodes()[j], k.lo());
            EXPECT_LT(k.nodes()[j], k.hi());
        }
        for (std::size_t j = 0; j < 3; ++j) {
            EXPECT_GT(k.weights3()[j], 0.0);
            EXPECT_GT(k.nodes3()[j], k.lo());
            EXPECT_LT(k.nodes3()[j], k.hi());
        }
        EXPECT_EQ(k.nodes3()[1], k.centroid());
        // Mass from an independent quadrature of the pieces.
        const long double mass = reference_integral(
            k, [](long double) { return 1.0L; }, {}, true);
        EXPECT_LT(rel_err(c.width, mass), 1e-14);
        // integrate_gate of 1 is the bin width, with the base rules only.
        const GateIntegral one = integrate_gate(
            k, [](double) { return 1.0; }, 1e-12, 0.0);
        EXPECT_FALSE(one.refined);
        EXPECT_EQ(one.evaluations, 5U);
        EXPECT_NEAR(one.value, c.width, 1e-13 * c.width);
    }
}

// The moments behind the rules: integral_a^b x^k (p + s x) dx, checked in closed form. (An
// earlier version started the power sequence at a instead of 1 and returned the moments of
// x (p + s x): the 2-node rules of the refinement were then wrong, with weights of either
// sign.)
TEST(GateKernel, LinearAndRampMomentsAreThoseOfTheWeight) {
    const auto m = linear_moments<6>(-0.5, 2.0, 1.5, -0.25);
    for (std::size_t k = 0; k < 6; ++k) {
        const double n = static_cast<double>(k);
        const double expect = 1.5 * (std::pow(2.0, n + 1) - std::pow(-0.5, n + 1)) / (n + 1) -
                              0.25 * (std::pow(2.0, n + 2) - std::pow(-0.5, n + 2)) / (n + 2);
        EXPECT_NEAR(m[k], expect, 1e-14 * std::max(1.0, std::abs(expect))) << "k = " << k;
    }
    // The ramp from wa at a to wb at b is the linear weight p + s x with s = (wb - wa)/(b - a).
    const double a = -0.3;
    const double b = 0.9;
    const double wa = 0.2;
    const double wb = 1.0;
    const double s = (wb - wa) / (b - a);
    const auto lin = linear_moments<6>(a, b, wa - s * a, s);
    const auto ramp = ramp_moments<6>(a, b, wa, wb);
    for (std::size_t k = 0; k < 6; ++k) EXPECT_NEAR(ramp[k], lin[k], 1e-15) << "k = " << k;
    // A ramp of width 1e-300 has moments of that size, not NaN.
    const auto tiny = ramp_moments<6>(1e-300, 2e-300, 0.0, 1.0);
    EXPECT_NEAR(tiny[0], 0.5e-300, 1e-312);
    for (double v : tiny) EXPECT_TRUE(std::isfinite(v));
    // And a ramp whose ends round to the same scaled coordinate contributes nothing.
    for (double v : ramp_moments<6>(-1.0, -1.0, 0.0, 1.0)) EXPECT_EQ(v, 0.0);
}

// A pulse far shorter than the bin (down to subnormal) gives the box's rules. At range 0
// the ramp [-L, 0] is representable but maps to a zero-width piece in the scaled
// coordinate: its moments must vanish, not divide by zero.
TEST(GateKernel, VanishingPulseLengthGivesTheBoxRules) {
    const GateKernel box(0.0, 3.0, 0.0);
    for (double pulse : {1e-300, 5e-320}) {
        const GateKernel k(0.0, 3.0, pulse);
        for (std::size_t j = 0; j < 2; ++j) {
            ASSERT_TRUE(std::isfinite(k.nodes()[j]) && std::isfinite(k.weights()[j]));
            EXPECT_NEAR(k.nodes()[j], box.nodes()[j], 1e-15);
            EXPECT_NEAR(k.weights()[j], box.weights()[j], 1e-15);
        }
        const GateIntegral r = integrate_gate(
            k, [](double z) { return z * z; }, 1e-12, 0.0);
        EXPECT_FALSE(r.refined);
        EXPECT_NEAR(r.value, 9.0, 1e-14);
    }
}

// ---------------------------------------------------------------------------------------
// Exactness of the base rules

TEST(GateKernel, TwoNodeRuleIsExactForCubicsThreeNodeForQuintics) {
    for (const KernelCase& c : kKernels) {
        const GateKernel k(c.start, c.width, c.pulse);
        const double z0 = k.centroid() - 0.3 * c.width;  // polynomial centred off the kernel
        const double u = 1.0 / (k.hi() - k.lo());
        const auto poly = [&](auto z, int degree) {
            using T = decltype(z);
            const T x = (z - static_cast<T>(z0)) * static_cast<T>(u);
            T p = 0;
            const std::array<double, 6> coef = {1.0, -0.7, 2.3, 1.9, -3.1, 0.8};
            for (int i = degree; i >= 0; --i)
                p = p * x + static_cast<T>(coef[static_cast<std::size_t>(i)]);
            return p;
        };
        for (int degree = 0; degree <= 5; ++degree) {
            const long double ref = reference_integral(
                k, [&](long double z) { return poly(z, degree); }, {}, true);
            const auto f = [&](double z) { return poly(z, degree); };
            const double g2 = k.weights()[0] * f(k.nodes()[0]) + k.weights()[1] * f(k.nodes()[1]);
            const double g3 = k.weights3()[0] * f(k.nodes3()[0]) +
                              k.weights3()[1] * f(k.nodes3()[1]) +
                              k.weights3()[2] * f(k.nodes3()[2]);
            if (degree <= 3) {
                EXPECT_LT(rel_err(g2, ref), 1e-13) << "degree " << degree << ", L = " << c.pulse;
                // Both rules agree, so integrate_gate keeps the base rules.
                const GateIntegral r = integrate_gate(k, f, 1e-12, 0.0);
                EXPECT_FALSE(r.refined) << "degree " << degree << ", L = " << c.pulse;
                EXPECT_LT(rel_err(r.value, ref), 1e-13);
            } else {
                // The 2-node rule is not exact beyond cubics (this kernel is no point mass).
                EXPECT_GT(rel_err(g2, ref), 1e-9) << "degree " << degree;
            }
            EXPECT_LT(rel_err(g3, ref), 1e-13) << "degree " << degree << ", L = " << c.pulse;
        }
    }
}

// ---------------------------------------------------------------------------------------
// When the quadrature refines

// A lidar-like return, smooth over a bin: the base rules suffice at 1e-9 in the far field,
// and their value is far better than that.
TEST(GateKernel, SmoothFarFieldReturnIsNotRefined) {
    const auto g = [](auto z) { return std::exp(-z / decltype(z)(8000)) / (z * z); };
    for (double start : {500.0, 1000.0, 3000.0, 15000.0, 60000.0}) {
        const GateKernel k(start, 3.7474, 1.499);
        const GateIntegral r = integrate_gate(
            k, [&](double z) { return g(z); }, 1e-9, 0.0);
        const long double ref = reference_integral(k, [&](long double z) { return g(z); });
        EXPECT_FALSE(r.refined) << "start " << start;
        EXPECT_EQ(r.evaluations, 5U);
        EXPECT_LT(rel_err(r.value, ref), 1e-11) << "start " << start;
    }
}

// In the near field 1/z^2 curves within a bin beyond what 1e-9 allows the 2-node rule, so
// the bin is refined, and the refinement meets the tolerance. (1e-11 is the tightest
// tolerance the evaluation budget reaches for the bin starting at 3 m, where the kernel
// spans z = 1.5 to 6.7 m.)
TEST(GateKernel, NearFieldCurvatureIsRefinedToTheTolerance) {
    const auto g = [](auto z) { return 1 / (z * z); };
    for (double start : {3.0, 8.0, 15.0}) {
        const GateKernel k(start, 3.7474, 1.499);
        const long double ref = reference_integral(k, [&](long double z) { return g(z); });
        for (double tol : {1e-6, 1e-9, 1e-11}) {
            const GateIntegral r = integrate_gate(
                k, [&](double z) { return g(z); }, tol, 0.0);
            EXPECT_TRUE(r.refined) << "start " << start << " tol " << tol;
            EXPECT_TRUE(r.converged);
            EXPECT_LT(rel_err(r.value, ref), tol) << "start " << start << " tol " << tol;
        }
    }
}

// A kink (a layer's corner, eta reaching 1) inside a bin: the two rules disagree, the
// refinement converges to the analytic integral at each tolerance. (With 2-point Gauss
// rules in the bisection, this kink at 0.37 of the support fell into the unsampled outer
// tenth of an interval after three bisections, and the result stopped at 5e-5 relative
// whatever the tolerance.)
TEST(GateKernel, KinkInsideABinIsRefinedAndConverges) {
    for (const KernelCase& c : kKernels) {
        const GateKernel k(c.start, c.width, c.pulse);
        const double kink = k.lo() + 0.37 * (k.hi() - k.lo());
        const auto g = [&](auto z) {
            using T = decltype(z);
            return T(1) + T(40) * std::max(T(0), (z - T(kink)) / T(c.width));
        };
        const long double ref = reference_integral(k, [&](long double z) { return g(z); }, {kink});
        for (double tol : {1e-6, 1e-9, 1e-12}) {
            const GateIntegral r = integrate_gate(
                k, [&](double z) { return g(z); }, tol, 0.0);
            EXPECT_TRUE(r.refined);
            EXPECT_TRUE(r.converged);
            EXPECT_LT(rel_err(r.value, ref), tol) << "L = " << c.pulse << " tol " << tol;
        }
    }
}

// A jump (a sharp cloud edge) inside a bin never passes the halving test: its interval is
// bisected to the depth limit, which leaves |jump| (piece width) 2^-32 < 1e-9 of this
// integral. The cost stays bounded: about 2 evaluations per level.
TEST(GateKernel, StepInsideABinIsRefinedAndConverges) {
    for (const KernelCase& c : kKernels) {
        const GateKernel k(c.start, c.width, c.pulse);
        const double step = k.lo() + 0.61 * (k.hi() - k.lo());
        const auto g = [&](auto z) {
            return z < decltype(z)(step) ? decltype(z)(1) : decltype(z)(3);
        };
        const long double ref = reference_integral(k, [&](long double z) { return g(z); }, {step});
        const GateIntegral r = integrate_gate(
            k, [&](double z) { return g(z); }, 1e-9, 0.0);
        EXPECT_TRUE(r.refined);
        EXPECT_TRUE(r.converged);
        EXPECT_LT(rel_err(r.value, ref), 1e-9) << "L = " << c.pulse;
        EXPECT_LT(r.evaluations, 400U);
    }
}

// Noise above the tolerance everywhere (an integrand that cannot meet it): the evaluation
// budget stops the refinement and says so.
TEST(GateKernel, NoiseAboveTheToleranceExhaustsTheBudget) {
    const GateKernel k(100.0, 3.7474, 1.499);
    const auto noisy = [](double z) {  // 1 + 1e-6 u, u uniform in [0, 1) hashed from z
        std::uint64_t h = std::bit_cast<std::uint64_t>(z);
        h = (h ^ (h >> 30)) * 0xbf58476d1ce4e5b9ULL;
        h = (h ^ (h >> 27)) * 0x94d049bb133111ebULL;
        h ^= h >> 31;
        return 1.0 + 1e-6 * static_cast<double>(h >> 11) * 0x1.0p-53;
    };
    const GateIntegral r = integrate_gate(k, noisy, 1e-12, 0.0);
    EXPECT_TRUE(r.refined);
    EXPECT_FALSE(r.converged);
    // The budget, plus one last pair of evaluations for every interval pending on the stack
    // and the start of the remaining pieces.
    EXPECT_LE(r.evaluations,
              gate_detail::kMaxEvaluations + 3U * 2U * (gate_detail::kMaxDepth + 2U));
    EXPECT_NEAR(r.value, k.integral(), 2e-6 * k.integral());
}

// ---------------------------------------------------------------------------------------
// The kernel cut at the focal length

TEST(GateKernel, CutKernelIntegratesOnlyAboveTheCut) {
    // Smooth on every kernel's support (some reach below z = 0).
    const auto g = [](auto z) {
        using T = decltype(z);
        return T(1) / (T(1) + z * z / T(100)) + T(0.25);
    };
    for (const KernelCase& c : kKernels) {
        const GateKernel k(c.start, c.width, c.pulse);
        // Cuts in every piece, below the support and above it.
        for (double fraction : {-0.1, 0.05, 0.3, 0.5, 0.7, 0.97, 1.2}) {
            const double cut = k.lo() + fraction * (k.hi() - k.lo());
            bool evaluated_below = false;
            const auto f = [&](double z) {
                if (!(z > cut)) evaluated_below = true;
                return g(z);
            };
            const GateIntegral r = integrate_gate_above(k, cut, f, 1e-10, 0.0);
            EXPECT_FALSE(evaluated_below) << "cut fraction " << fraction;
            const auto cut_g = [&](long double z) { return z > cut ? g(z) : 0.0L; };
            const long double ref = reference_integral(k, cut_g, {cut});
            if (fraction >= 1.0) {
                EXPECT_EQ(r.value, 0.0);
                EXPECT_EQ(r.evaluations, 0U);
                continue;
            }
            EXPECT_LT(rel_err(r.value, ref), 1e-10) << "cut fraction " << fraction;
            EXPECT_EQ(r.refined, fraction > 0.0 || integrate_gate(k, g, 1e-10, 0.0).refined);
        }
    }
}

}  // namespace
}  // namespace lidar::model::detail
