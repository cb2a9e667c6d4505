// Reproducible random numbers for lidar::model (private): the generators and the samplers
// of the ray trace and the signal simulation.
//
// Reproducibility: every sampler here is built from the generator's 64-bit integers with
// +, -, *, /, comparisons, std::floor, std::sqrt (correctly rounded by IEEE-754),
// std::frexp and std::ldexp (exact). The transcendental functions they need (exp, log)
// are our own polynomial evaluations below, not libm's (whose rounding differs between
// libraries), and no std:: distribution is used (their algorithms differ between standard
// libraries). So a seed gives the same numbers wherever doubles are IEEE-754 binary64 and
// the compiler does not contract a*b + c into fused multiply-adds (lidar_model is built
// with -ffp-contract=off).
//
// Samplers:
// - uniform on [0, 1) in steps of 2^-53 (the top 53 bits), uniform on [-1, 1) in steps of
//   2^-52;
// - standard normal by the polar method (Marsaglia, Bray, SIAM Review 6 (1964) 260);
// - Poisson of any mean in [0, 1e12]: inversion by sequential search for mean < 10, and
//   for mean >= 10 the transformed rejection with squeeze PTRS (W. Hormann, "The
//   transformed rejection method for generating Poisson random variables", Insurance:
//   Mathematics and Economics 12 (1993) 39-45), whose acceptance test uses the
//   log-probability in the saddle-point form of C. Loader ("Fast and accurate computation
//   of binomial probabilities", 2000) so that it keeps full precision for means up to 1e12
//   (the textbook form -mu + k log mu - log k! cancels terms of size 3e13 there). Both are
//   exact methods: no normal approximation at any mean.
#pragma once

#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>

namespace lidar::model::detail {

// SplitMix64 (Steele, Lea, Flood 2014): expands the user's 64-bit seed into generator
// states; any seed, including 0, gives well-mixed non-zero states.
class SplitMix64 {
  public:
    explicit SplitMix64(std::uint64_t seed) noexcept : state_(seed) {}
    std::uint64_t next() noexcept {
        std::uint64_t z = (state_ += 0x9e3779b97f4a7c15ULL);
        z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
        z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
        return z ^ (z >> 31);
    }

  private:
    std::uint64_t state_;
};

// xoshiro256** 1.0 (Blackman, Vigna 2018). A plain value type: the hot loop copies it into
// locals so that the state lives in registers.
struct Xoshiro256StarStar {
    std::uint64_t s0, s1, s2, s3;

    static Xoshiro256StarStar seeded(SplitMix64& seeder) noexcept {
        return {seeder.next(), seeder.next(), seeder.next(), seeder.next()};
    }
    static constexpr std::uint64_t rotl(std::uint64_t x, int k) noexcept {
        return (x << k) | (x >> (64 - k));
    }
    std::uint64_t next() noexcept {
        const std::uint64_t result = rotl(s1 * 5, 7) * 9;
        const std::uint64_t t = s1 << 17;
        s2 ^= s0;
        s3 ^= s1;
        s1 ^= s2;
        s0 ^= s3;
        s2 ^= t;
        s3 = rotl(s3, 45);
        return result;
    }
    // Uniform on [-1, 1) in steps of 2^-52: the top 53 bits as an integer k, 2^-52 k - 1
    // (both operations exact).
    double symmetric_unit() noexcept { return static_cast<double>(next() >> 11) * 0x1.0p-52 - 1.0; }
    // Uniform on [0, 1) in steps of 2^-53: the top 53 bits as an integer times 2^-53 (exact).
    double uniform01() noexcept { return static_cast<double>(next() >> 11) * 0x1.0p-53; }
};

// 1/k! for k = 0..13, the Taylor coefficients of exp.
inline constexpr std::array<double, 14> kInverseFactorials = [] {
    std::array<double, 14> c{};
    double factorial = 1.0;
    for (std::size_t k = 0; k < c.size(); ++k) {
        if (k > 0) factorial *= static_cast<double>(k);
        c[k] = 1.0 / factorial;
    }
    return c;
}();

// e^x for x <= 0 from +, * and the exact std::ldexp, so that the results are the same on
// every platform (libm's exp is not correctly rounded everywhere). Cody-Waite reduction
// x = n ln2 + r, |r| <= ln2/2, with fdlibm's split of ln2 (n ln2_hi is exact for
// |n| < 2^11), then the Taylor polynomial of degree 13 (truncation below 5e-18 relative).
// Within 1 ulp of std::exp over [-745, 0] (checked on 2e6 random arguments); 0 below the
// smallest subnormal.
inline double exp_nonpositive(double x) noexcept {
    if (x < -745.2) return 0.0;
    constexpr double kInvLn2 = 1.44269504088896338700e+00;
    constexpr double kLn2Hi = 6.93147180369123816490e-01;
    constexpr double kLn2Lo = 1.90821492927058770002e-10;
    const double n = std::floor(x * kInvLn2 + 0.5);
    const double r = (x - n * kLn2Hi) - n * kLn2Lo;
    // Horner from 1/13! down to 1/0!; k! is exact in double for k <= 18.
    double p = kInverseFactorials[13];
    for (std::size_t k = 13; k-- > 0;) p = p * r + kInverseFactorials[k];
    return std::ldexp(p, static_cast<int>(n));
}

// Natural logarithm of a finite x > 0 from +, -, *, / and the exact std::frexp. With
// x = 2^e m, m in [sqrt(1/2), sqrt(2)), log x = e ln2 + 2 atanh(s), s = (m - 1)/(m + 1),
// |s| <= 0.1716; the atanh series 2 s sum_j s^(2j)/(2j + 1) is summed to j = 11
// (truncation below 3e-19 relative). m - 1 is exact (Sterbenz), e ln2_hi is exact
// (fdlibm's split), so the result is within 2 ulp of the true logarithm (checked against
// std::log in the tests). Subnormal arguments are fine; 0, negative, NaN and infinite
// arguments are not allowed (the callers never pass them).
inline double log_positive(double x) noexcept {
    constexpr double kLn2Hi = 6.93147180369123816490e-01;
    constexpr double kLn2Lo = 1.90821492927058770002e-10;
    constexpr double kSqrtHalf = 0.70710678118654752440;
    int e = 0;
    double m = std::frexp(x, &e);  // x = m 2^e, m in [0.5, 1)
    if (m < kSqrtHalf) {
        m *= 2.0;
        --e;
    }
    const double s = (m - 1.0) / (m + 1.0);
    const double s2 = s * s;
    // sum_{j=0}^{11} s2^j/(2j + 1) by Horner, smallest term first.
    double p = 1.0 / 23.0;
    for (int j = 10; j >= 0; --j) p = p * s2 + 1.0 / static_cast<double>(2 * j + 1);
    const double de = static_cast<double>(e);
    return de * kLn2Hi + (2.0 * s * p + de * kLn2Lo);
}

// Standard normal deviate by the polar method: (u, v) uniform in the unit disk (rejection
// from [-1, 1)^2, 4/pi tries on average), x = u sqrt(-2 ln s / s), s = u^2 + v^2. The
// second deviate v sqrt(...) is discarded, so each call is independent of the previous
// one (a sampler without hidden state).
inline double standard_normal(Xoshiro256StarStar& rng) noexcept {
    for (;;) {
        const double u = rng.symmetric_unit();
        const double v = rng.symmetric_unit();
        const double s = u * u + v * v;
        if (s < 1.0 && s > 0.0) return u * std::sqrt(-2.0 * log_positive(s) / s);
    }
}

namespace poisson_detail {

// 0.5 ln(2 pi).
inline constexpr double kHalfLog2Pi = 0.91893853320467274178;

// Deviance term bd0(x, np) = x ln(x/np) + np - x >= 0 (Loader 2000), for x > 0, np > 0.
// Near x = np it is summed as (x - np) v + 2x sum_{j>=1} v^(2j+1)/(2j+1), v = (x - np)/(x + np),
// every term of the same size as the result or smaller: no cancellation. x - np is exact
// there (Sterbenz) when x and np are doubles.
inline double bd0(double x, double np) noexcept {
    const double d = x - np;
    if (std::abs(d) < 0.1 * (x + np)) {
        double v = d / (x + np);
        double s = d * v;
        double ej = 2.0 * x * v;
        v *= v;  // < 0.01: a term gains two digits
        for (int j = 1; j < 40; ++j) {
            ej *= v;
            const double s1 = s + ej / static_cast<double>(2 * j + 1);
            if (s1 == s) return s1;
            s = s1;
        }
        return s;
    }
    // |x/np - 1| >= 0.18: the two terms differ by at least 1.5 % of their size.
    return x * log_positive(x / np) + np - x;
}

// ln k! - [k ln k - k + 0.5 ln(2 pi k)] for k >= 16 by Stirling's series to the k^-9
// term; the first omitted term, 691/(360360 k^11), is below 1.1e-16.
inline double stirling_error(double k) noexcept {
    const double k2 = 1.0 / (k * k);
    return (1.0 / 12.0 -
            (1.0 / 360.0 - (1.0 / 1260.0 - (1.0 / 1680.0 - (1.0 / 1188.0) * k2) * k2) * k2) * k2) /
           k;
}

// ln P(X = k) for X ~ Poisson(mu), mu > 0, integer-valued k >= 0. For k <= 15 the direct form
// with k! exact in double (15! < 2^53): where PTRS can accept such a k (mu < 30) the terms
// are below 100 and the absolute error stays near 1e-14; for larger mu the result is so
// negative that the draw is rejected anyway. For k >= 16 Loader's saddle-point form
//     ln P = -bd0(k, mu) - 0.5 ln(2 pi k) - stirling_error(k),
// accurate to a few ulp of its result even for mu = 1e12.
inline double log_probability(double k, double mu) noexcept {
    if (k == 0.0) return -mu;
    if (k <= 15.0) {
        double factorial = 1.0;
        for (double i = 2.0; i <= k; i += 1.0) factorial *= i;
        return -mu + k * log_positive(mu) - log_positive(factorial);
    }
    return -bd0(k, mu) - kHalfLog2Pi - 0.5 * log_positive(k) - stirling_error(k);
}

}  // namespace poisson_detail

/// Poisson deviate of mean `mean` (intended range [0, 1e12]; 0 for mean <= 0 or NaN).
/// One call, one deviate, whatever the mean: a sum of N Poisson counts is itself drawn in
/// one call. Returned as a double holding an integer (exact below 2^53).
inline double poisson(Xoshiro256StarStar& rng, double mean) noexcept {
    if (!(mean > 0.0)) return 0.0;
    if (mean < 10.0) {
        // Inversion by sequential search: the smallest k with u < F(k). P(X = 0) =
        // e^-mean exactly up to the rounding of p (u is a multiple of 2^-53). The search
        // stops where the terms underflow (F is then 1 to rounding; reached with
        // probability < 1e-15).
        const double u = rng.uniform01();
        double p = exp_nonpositive(-mean);
        double cdf = p;
        double k = 0.0;
        while (u >= cdf) {
            k += 1.0;
            p *= mean / k;
            if (!(p > 0x1p-1000)) break;
            cdf += p;
        }
        return k;
    }
    // PTRS (Hormann 1993), constants as published.
    const double smu = std::sqrt(mean);
    const double b = 0.931 + 2.53 * smu;
    const double a = -0.059 + 0.02483 * b;
    const double inv_alpha = 1.1239 + 1.1328 / (b - 3.4);
    const double v_r = 0.9277 - 3.6224 / (b - 2.0);
    for (;;) {
        const double u = rng.uniform01() - 0.5;  // exact
        const double v = rng.uniform01();
        const double us = 0.5 - std::abs(u);
        if (!(us > 0.0)) continue;  // u = -0.5: k would be -infinity
        const double k = std::floor((2.0 * a / us + b) * u + mean + 0.43);
        if (us >= 0.07 && v <= v_r) return k;  // squeeze: accepted without the density
        if (k < 0.0 || (us < 0.013 && v > us)) continue;
        if (v == 0.0) return k;  // ln v = -infinity: accepted
        const double lhs = log_positive(v * inv_alpha / (a / (us * us) + b));
        if (lhs <= poisson_detail::log_probability(k, mean)) return k;
    }
}

}  // namespace lidar::model::detail
