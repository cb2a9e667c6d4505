// Geometric capture efficiency eta(z) of a fiber behind the receiver.
//
// Definition (docs/MODEL.md, "The exact capture efficiency"): eta(z) is the fraction of the return
// power from altitude z that reaches the pupil annulus (outer diameter D, obstruction D_o) and
// lands inside the fiber core (optionally also inside the acceptance cone asin(A_n)). A scatterer
// at (xs, ys, z) lights the pupil uniformly; its rays cross the fiber plane w = f + q as an annulus
// centred at -(xs, ys)*w/z with radii |1 - w/v|*D/2 and |1 - w/v|*D_o/2, v = z f/(z - f) (Eq. 6).
// The per-scatterer fraction is the overlap of the core disk with that annulus over the annulus
// area; eta is its average over the beam cross-section weighted by the beam profile.
//
// Relative signal strength S(z) = eta(z) * (z_ref/z)^2 with z_ref = 1000 m (Fig. 6).
//
// Threads: every function here is reentrant and may be called concurrently on distinct
// or shared const objects. Errors: constructors and check functions throw
// ParameterError; evaluation never throws for a validated altitude and never returns NaN.
#pragma once

#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "lidar/model/parameters.hpp"

namespace lidar::model {

inline constexpr double kReferenceAltitude_m = 1000.0;

/// S(z) = eta * (1000 m / z)^2, the paper's relative signal strength.
[[nodiscard]] double signal_strength(double eta, double z_m) noexcept;

/// How an altitude was evaluated: the cheapest route that the scene allows.
enum class Path : std::uint8_t {
    closed_form,   ///< the answer is known without quadrature (eta = 0, eta = 1, a point beam, an in-focus image)
    radial_1d,     ///< axially symmetric scene: one integral over the beam radius
    offset_1d,     ///< misaligned, but the angular weight is known in closed form: one integral
    nested_2d,     ///< misaligned and truncated Gaussian or acceptance cone: nested 2-D quadrature
    interpolated,  ///< on_grid only: a dense stretch of altitudes where eta is analytic in 1/z,
                   ///< from a verified Chebyshev interpolant of quadrature nodes
};
[[nodiscard]] std::string_view to_string(Path path) noexcept;

struct EfficiencyResult {
    double eta = 0.0;             ///< capture efficiency in [0, 1]
    double error_estimate = 0.0;  ///< bound on |eta - true eta| (quadrature + truncation + rounding)
    Path path = Path::closed_form;
    bool cone_applied = false;    ///< the acceptance-cone cut could matter and was evaluated
    bool converged = true;        ///< error_estimate <= requested tolerance
    std::uint32_t evaluations = 0;  ///< per-scatterer fraction evaluations (integrand calls)
};

struct ExactOptions {
    /// Requested absolute tolerance on eta; 1e-14 <= tolerance <= 0.1.
    double tolerance = 1e-10;
    /// Apply the acceptance-cone cut where it can change the answer. When false the cut is
    /// never applied (the paper's simulation ignores it).
    bool acceptance_cone = true;
};

/// Exact geometric capture efficiency of one scene. Evaluation allocates nothing.
class ExactModel {
public:
    /// Throws ParameterError if options.tolerance is outside [1e-14, 0.1].
    explicit ExactModel(const Scene& scene, ExactOptions options = {});

    /// eta at altitude z. Throws ParameterError unless f < z <= 1e12 m.
    [[nodiscard]] EfficiencyResult at(double z_m) const;

    /// eta at every altitude of a grid (any order); same conditions as at(). A grid of 64
    /// altitudes or more is evaluated where it is dense and eta analytic in 1/z by a
    /// Chebyshev interpolant of quadrature nodes in 1/z, verified against nodes it did not
    /// use (Path::interpolated, its error estimate included); elsewhere altitude by
    /// altitude, as at() does (docs/MODEL.md, "Dense grids").
    [[nodiscard]] std::vector<EfficiencyResult> on_grid(std::span<const double> z_m) const;

    [[nodiscard]] const Scene& scene() const noexcept { return scene_; }
    [[nodiscard]] const ExactOptions& options() const noexcept { return options_; }

private:
    Scene scene_;
    ExactOptions options_;
};

/// The same computation in extended precision (long double) for validation: used by the
/// tests as the "far tighter" reference. Slower; not for production paths.
struct ExtendedResult {
    long double eta = 0.0L;
    long double error_estimate = 0.0L;
    Path path = Path::closed_form;
};
[[nodiscard]] ExtendedResult exact_efficiency_extended(const Scene& scene, double z_m,
                                                      long double tolerance,
                                                      bool acceptance_cone = true);

/// The paper's uniformly illuminated blur-disk estimate, Eq. (33): eta = min(1,
/// (d_f/d_b)^2) with the blur-disk diameter d_b = |z(f - w) + w f| D/(z f) of Eq. (31)
/// (Eq. (32), d_b = f D/z, when q = 0). Ignores the obstruction, the beam size and any
/// misalignment, as the paper does. Throws ParameterError unless f < z <= 1e12 m.
[[nodiscard]] double blur_disk_efficiency(const Scene& scene, double z_m);

}  // namespace lidar::model
