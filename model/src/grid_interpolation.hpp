// Dense altitude grids through verified Chebyshev interpolation in u = 1/z. Private to
// lidar::model; used by ExactModel::on_grid (exact.cpp).
//
// Where eta is expensive (every bin of a misaligned scene integrates) and the grid is dense
// (4096 bins of 3.75 m), most altitudes lie on stretches where eta is an analytic function
// of u = 1/z: the far field's geometry (the blur annulus, the beam's image, its offset
// from the core) is linear in u there. Such a stretch is sampled at Chebyshev points of
// the second kind, 9, 17, 33 then 65 of them (each set contains the last), and accepted
// once the interpolant of the previous set agrees with the new samples to half the
// tolerance; a stretch that does not settle by 65 points is halved in u, and one with too
// few grid points to gain is evaluated point by point. Kinks of eta (a circle's tangency
// entering or leaving the integration range) therefore end up in short stretches that are
// evaluated directly.
//
// Error of an interpolated altitude: Lambda * (largest node error estimate) + the
// discrepancy above, Lambda <= 1 + (2/pi) ln(n + 1) the Lebesgue constant of the points.
// Nodes are evaluated to tolerance / 4 (their estimates mostly land far below it), and a
// stretch is accepted only when the sum fits in the tolerance. The
// discrepancy of the coarser interpolant bounds the error of the finer one for analytic
// functions (their error falls geometrically with the degree); the tests hold the estimate
// against long-double references on every altitude of dense grids.
#pragma once

#include <cstddef>
#include <functional>
#include <span>
#include <vector>

#include "lidar/model/efficiency.hpp"

namespace lidar::model::detail {

// eta at one altitude, to the grid's tolerance (node = false) or to the nodes' tighter one.
using EvaluateAt = std::function<EfficiencyResult(double z_m, bool node)>;

// Results for z_m (any order, repeats allowed; every altitude already checked), each with
// its error estimate against `tolerance` (converged = error_estimate <= tolerance).
// Interpolated altitudes report Path::interpolated and an equal share of their stretch's
// node evaluations; the nodes of stretches that were cut again are not attributed to any
// altitude. Grids of fewer than kInterpolateFrom altitudes are evaluated directly.
inline constexpr std::size_t kInterpolateFrom = 64;
[[nodiscard]] std::vector<EfficiencyResult> interpolate_grid(std::span<const double> z_m,
                                                             double tolerance,
                                                             const EvaluateAt& evaluate);

// The tolerance at which interpolate_grid asks for its nodes.
[[nodiscard]] constexpr double node_tolerance(double tolerance) noexcept { return tolerance / 4.0; }

}  // namespace lidar::model::detail
