// Monte Carlo ray trace of the capture efficiency: the paper's simulation (Sec. 5) with
// the geometry of docs/MODEL.md.
//
// Conventions (as in the header and docs/MODEL.md, "Conventions"): SI units; thin lens of focal
// length f at z = 0; fiber face in the plane w = f + q behind it, core radius d_f/2
// centred at (fiber_dx, fiber_dy); beam centre at altitude z at c_b = (offset + tilt*z),
// D_z = D_t + theta*z (Eq. 2). A ray from the scatterer at lateral position s through the
// pupil point p converges towards the image at v = z f/(z - f) (Eq. 6): it crosses the
// fiber plane at
//     x = p (1 - w/v) - s w/z
// with slope s/z + p/v (the marginal ray's slope R/v is Eq. 1 for z -> infinity).
//
// Method (Sec. 5): beam_points scatterers uniformly random over the beam's support disk
// (radius D_z/2, or truncation*D_z/2 for the Gaussian), each weighted by the profile,
// g = exp(-2 rho^2/(D_z/2)^2) or 1; from each, mirror_points pupil points uniformly
// random over the full mirror disk of radius R = D/2; points inside the obstruction
// (|p| < D_o/2) are dropped: they count as traced rays but not as light reaching the pupil
// annulus. Beam point i contributes its unobstructed rays n_i and captured rays c_i, and
//     eta = sum_i g_i c_i / sum_i g_i n_i,
// a ratio estimator whose clusters are the beam points. Its standard error is the delta
// method's, var = N/(N-1) sum_i (g_i c_i - eta g_i n_i)^2 / (sum_i g_i n_i)^2 (N = beam
// points), or the binomial sqrt(eta(1 - eta)/n_1) for N = 1.
//
// Reproducibility: xoshiro256** seeded by SplitMix64, uniform doubles from 53 random bits
// and our own exp for the Gaussian weight (all in random.hpp), points in a disk by
// rejection from the enclosing square (only +, *, comparisons). Nothing depends on the
// standard library's distributions or on libm's rounding of transcendental functions, so
// the result is bit-identical wherever doubles are IEEE-754 binary64 and the compiler does
// not contract a*b + c into fused multiply-adds (x86-64 without -mfma does not).
#include "lidar/model/monte_carlo.hpp"

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>

#include "random.hpp"

namespace lidar::model {
namespace {

constexpr std::uint64_t kMaxBeamPoints = 10'000'000;
constexpr std::uint64_t kMaxMirrorPoints = 1'000'000'000;
constexpr std::uint64_t kMaxRays = 100'000'000'000;

void check_options(const MonteCarloOptions& options) {
    const auto as_double = [](std::uint64_t n) { return static_cast<double>(n); };
    if (options.beam_points < 1 || options.beam_points > kMaxBeamPoints) {
        throw ParameterError("beam_points", as_double(options.beam_points),
                             "an integer in [1, 10000000]");
    }
    if (options.mirror_points < 1 || options.mirror_points > kMaxMirrorPoints) {
        throw ParameterError("mirror_points", as_double(options.mirror_points),
                             "an integer in [1, 1000000000]");
    }
    // Both factors are bounded above, so the product cannot overflow 64 bits.
    const std::uint64_t rays = options.beam_points * options.mirror_points;
    if (rays > kMaxRays) {
        throw ParameterError("beam_points*mirror_points", as_double(rays),
                             "at most 1e11 rays per altitude");
    }
}

using detail::SplitMix64;
using detail::Xoshiro256StarStar;

struct UnitDiskPoint {
    double x;
    double y;
    double r2;  ///< x^2 + y^2
};

// Uniform in the closed unit disk by rejection from the square [-1, 1)^2: 4/pi (about
// 1.27) tries per point on average. Chosen over sqrt-radius and angle because it needs no
// sin/cos (whose rounding differs between libms) and is faster.
inline UnitDiskPoint unit_disk_point(Xoshiro256StarStar& rng) noexcept {
    for (;;) {
        const double x = rng.symmetric_unit();
        const double y = rng.symmetric_unit();
        const double r2 = x * x + y * y;
        if (r2 <= 1.0) return {x, y, r2};
    }
}

using detail::exp_nonpositive;

// Everything the ray loop needs for one beam point, in the pupil coordinate p = R*u with u
// in the unit disk. Obstruction, core and cone tests are all on squared lengths.
struct BeamPointFrame {
    double fan_scale_m;  ///< R (1 - w/v): the fiber-plane position per unit u
    double centre_x_m;   ///< fiber-plane position of u = 0 relative to the core centre
    double centre_y_m;
    double core_radius2_m2;  ///< (d_f/2)^2
    double obstruction2;     ///< (D_o/D)^2: u is dropped when |u|^2 < this
    double slope_scale;      ///< R/v: the slope per unit u
    double slope_x;          ///< s/z: the slope of the ray through the lens centre
    double slope_y;
    double cone_tan2;  ///< tan^2(asin A_n)
};

struct RayCounts {
    std::uint64_t unobstructed = 0;
    std::uint64_t captured = 0;
};

// The hot loop: mirror_points rays of one beam point. The cone test is a template
// parameter so that the per-ray work has no branch but the rejection sampling's.
template <bool kCone>
RayCounts trace_beam_point(Xoshiro256StarStar& rng_in_out, std::uint64_t mirror_points,
                           const BeamPointFrame& frame) noexcept {
    Xoshiro256StarStar rng = rng_in_out;
    const BeamPointFrame fr = frame;
    std::uint64_t unobstructed = 0;
    std::uint64_t captured = 0;
    for (std::uint64_t j = 0; j < mirror_points; ++j) {
        const UnitDiskPoint u = unit_disk_point(rng);
        const bool kept = u.r2 >= fr.obstruction2;
        const double x = fr.fan_scale_m * u.x + fr.centre_x_m;
        const double y = fr.fan_scale_m * u.y + fr.centre_y_m;
        bool hit = x * x + y * y <= fr.core_radius2_m2;
        if constexpr (kCone) {
            const double sx = fr.slope_scale * u.x + fr.slope_x;
            const double sy = fr.slope_scale * u.y + fr.slope_y;
            hit = hit & (sx * sx + sy * sy <= fr.cone_tan2);
        }
        unobstructed += static_cast<std::uint64_t>(kept);
        captured += static_cast<std::uint64_t>(kept) & static_cast<std::uint64_t>(hit);
    }
    rng_in_out = rng;
    return {unobstructed, captured};
}

// Accumulates the ratio estimator over beam points (clusters) without storing them. With
// x_i = g_i c_i, y_i = g_i n_i and r_i = c_i/n_i the delta method needs
//     sum_i (x_i - eta y_i)^2 = sum_i y_i^2 (r_i - eta)^2 = S + W (m - eta)^2,
// where m, W and S are the y^2-weighted mean of r, the total weight and the weighted sum
// of squared deviations from m. West's (1979) update keeps m and S stable; both terms are
// non-negative, so nothing cancels even when every r_i is almost eta.
class RatioAccumulator {
  public:
    void add(double g, const RayCounts& counts) noexcept {
        ++clusters_;
        if (counts.unobstructed == 0 || !(g > 0.0)) return;
        const double n = static_cast<double>(counts.unobstructed);
        const double c = static_cast<double>(counts.captured);
        sum_x_ += g * c;
        sum_y_ += g * n;
        unobstructed_ += counts.unobstructed;
        const double y = g * n;
        const double w = y * y;
        if (!(w > 0.0)) return;  // a weight below 1e-154 of the largest: negligible here
        const double r = c / n;
        weight_ += w;
        const double delta = r - mean_;
        mean_ += (w / weight_) * delta;
        squares_ += w * delta * (r - mean_);
    }

    [[nodiscard]] MonteCarloResult result(std::uint64_t rays) const noexcept {
        MonteCarloResult out;
        out.rays = rays;
        if (!(sum_y_ > 0.0)) return out;  // no light reached the pupil annulus: eta 0, SE 0
        out.eta = sum_x_ / sum_y_;        // <= 1: c_i <= n_i and rounding is monotone
        if (clusters_ == 1) {
            const double n = static_cast<double>(unobstructed_);
            out.standard_error = std::sqrt(out.eta * (1.0 - out.eta) / n);
            return out;
        }
        const double spread = squares_ + weight_ * (mean_ - out.eta) * (mean_ - out.eta);
        const double N = static_cast<double>(clusters_);
        const double variance_times_y2 = N / (N - 1.0) * (spread > 0.0 ? spread : 0.0);
        out.standard_error = std::sqrt(variance_times_y2) / sum_y_;
        return out;
    }

  private:
    std::uint64_t clusters_ = 0;
    std::uint64_t unobstructed_ = 0;
    double sum_x_ = 0.0;
    double sum_y_ = 0.0;
    double weight_ = 0.0;
    double mean_ = 0.0;
    double squares_ = 0.0;
};

}  // namespace

MonteCarloResult trace_efficiency(const Scene& scene, double z_m,
                                  const MonteCarloOptions& options) {
    check_options(options);
    check_altitude(scene, z_m);

    // Per-altitude constants (docs/MODEL.md geometry).
    const AlignmentValues& al = scene.alignment().values();
    const double f = scene.receiver().focal_length_m();
    const double R = 0.5 * scene.receiver().mirror_diameter_m();
    const double R_o = 0.5 * scene.receiver().obstruction_diameter_m();
    const double r_f = 0.5 * scene.fiber().core_diameter_m();
    const double A_n = scene.fiber().numerical_aperture();
    const double w = f + al.q_m;
    const double inverse_v = (z_m - f) / (z_m * f);  // Eq. (6): 1/v = 1/f - 1/z
    const double image_scale = w / z_m;              // x moves by -s w/z with the scatterer
    const double centre_x = al.offset_x_m + al.tilt_x_rad * z_m;
    const double centre_y = al.offset_y_m + al.tilt_y_rad * z_m;

    const Beam& beam = scene.beam();
    const double D_z = beam.diameter_at_m(z_m);                   // Eq. (2)
    const double support_radius = beam.truncation() * 0.5 * D_z;  // k D_z/2; k = 1 for top-hat
    // g = exp(-2 rho^2/(D_z/2)^2) = exp(-2 k^2 |u|^2) at rho = support_radius |u|: no
    // division by D_z, so a vanishing beam is no special case. A point beam (D_z = 0) puts
    // every scatterer at c_b with weight 1.
    const bool weighted = beam.profile() == BeamProfile::gaussian && support_radius > 0.0;
    const double exponent_per_u2 = -2.0 * beam.truncation() * beam.truncation();

    // Acceptance cone: the slope |s/z + p/v| is at most |s|/z + R/v; the per-ray test can
    // change the count only where that bound exceeds tan(asin A_n).
    const double cone_tan = A_n / std::sqrt(1.0 - A_n * A_n);
    const double marginal_slope = R * inverse_v;
    const double centre_distance = std::sqrt(centre_x * centre_x + centre_y * centre_y);
    const bool cone_possible = options.acceptance_cone &&
                               (centre_distance + support_radius) / z_m + marginal_slope > cone_tan;

    BeamPointFrame frame{};
    frame.fan_scale_m = R * (1.0 - w * inverse_v);
    frame.core_radius2_m2 = r_f * r_f;
    frame.obstruction2 = (R_o / R) * (R_o / R);
    frame.slope_scale = marginal_slope;
    frame.cone_tan2 = cone_tan * cone_tan;

    // Two independent streams: beam points and mirror points, so the scatterer positions do
    // not depend on mirror_points. The same seed gives the same streams at every altitude
    // (common random numbers: a curve eta(z) traced with one seed is smooth).
    SplitMix64 seeder(options.seed);
    const Xoshiro256StarStar beam_stream = Xoshiro256StarStar::seeded(seeder);
    Xoshiro256StarStar mirror_stream = Xoshiro256StarStar::seeded(seeder);

    // Gaussian weights are taken relative to the point nearest the centre (its weight is 1),
    // which leaves eta unchanged and keeps a narrow Gaussian under a wide truncation from
    // underflowing every weight. This costs one extra pass over the beam points' positions.
    double largest_exponent = 0.0;
    if (weighted) {
        Xoshiro256StarStar rng = beam_stream;
        double smallest_u2 = 1.0;
        for (std::uint64_t i = 0; i < options.beam_points; ++i) {
            const double u2 = unit_disk_point(rng).r2;
            smallest_u2 = u2 < smallest_u2 ? u2 : smallest_u2;
        }
        largest_exponent = exponent_per_u2 * smallest_u2;
    }

    RatioAccumulator accumulator;
    Xoshiro256StarStar beam_rng = beam_stream;
    for (std::uint64_t i = 0; i < options.beam_points; ++i) {
        const UnitDiskPoint u = unit_disk_point(beam_rng);
        const double s_x = centre_x + support_radius * u.x;
        const double s_y = centre_y + support_radius * u.y;
        const double g =
            weighted ? exp_nonpositive(exponent_per_u2 * u.r2 - largest_exponent) : 1.0;

        frame.centre_x_m = -image_scale * s_x - al.fiber_dx_m;
        frame.centre_y_m = -image_scale * s_y - al.fiber_dy_m;
        frame.slope_x = s_x / z_m;
        frame.slope_y = s_y / z_m;
        const bool cone_here =
            cone_possible && std::sqrt(s_x * s_x + s_y * s_y) / z_m + marginal_slope > cone_tan;

        const RayCounts counts =
            cone_here ? trace_beam_point<true>(mirror_stream, options.mirror_points, frame)
                      : trace_beam_point<false>(mirror_stream, options.mirror_points, frame);
        accumulator.add(g, counts);
    }
    return accumulator.result(options.beam_points * options.mirror_points);
}

}  // namespace lidar::model
