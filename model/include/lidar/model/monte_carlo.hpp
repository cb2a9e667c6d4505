// Monte Carlo ray trace of the capture efficiency, following the paper's simulation
// (Sec. 5): rays from beam points distributed over the beam cross-section, each carrying
// the beam profile's weight (Gaussian or uniform), to points spread uniformly over the
// mirror; rays that hit the central obstruction are dropped; a ray counts when it crosses
// the fiber plane inside the core (and, where the acceptance cone can matter, inside the
// cone). The paper used 200 beam points x 1e5 mirror points = 2e7 rays per altitude.
//
// Reproducible: the same scene, altitude, options and seed give bit-identical results on
// every platform (the generator and all distributions are the project's own; IEEE-754
// doubles without fused multiply-add contraction). The seed alone fixes the random
// streams, so one seed at many altitudes uses common random numbers: a smooth curve.
// Threads: reentrant; no shared state. Throws ParameterError for bad options or altitude.
#pragma once

#include <cstdint>

#include "lidar/model/parameters.hpp"

namespace lidar::model {

struct MonteCarloOptions {
    std::uint64_t beam_points = 200;      ///< 1 <= beam_points <= 1e7
    std::uint64_t mirror_points = 100000; ///< 1 <= mirror_points <= 1e9, per beam point
    std::uint64_t seed = 1;
    bool acceptance_cone = true;          ///< apply the cone cut where it can matter
};

struct MonteCarloResult {
    /// sum_i g_i c_i / sum_i g_i n_i over beam points i (profile weight g_i, captured rays
    /// c_i, unobstructed rays n_i). 0 (with standard_error 0) when no weighted ray reached
    /// the pupil annulus: in practice, when the obstruction dropped every ray.
    double eta = 0.0;
    /// 1-sigma statistical error of eta: the ratio estimator's delta-method error with the
    /// beam points as clusters; the binomial sqrt(eta (1 - eta)/n) for one beam point. 0 when
    /// every ray of every beam point was captured, or none was.
    double standard_error = 0.0;
    std::uint64_t rays = 0;  ///< rays traced (including those the obstruction dropped)
};

/// Ray-traced eta at altitude z. Throws ParameterError unless f < z <= 1e12 m and the
/// options are in range.
[[nodiscard]] MonteCarloResult trace_efficiency(const Scene& scene, double z_m,
                                                const MonteCarloOptions& options = {});

}  // namespace lidar::model
