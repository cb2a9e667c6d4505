// Lateral alignment: how far, and which way, the image of the beam sits from the fiber's
// centre, from profiles (docs/CALIBRATION.md, "Lateral alignment").
//
// The offset. A fiber decentred by d and a beam tilted by a put the image of the beam at
// altitude z at a distance e = d + a w (w = f + q, the fiber plane) from the fiber's centre,
// the same at every altitude (a biaxial offset b adds b w / z, which vanishes in the far
// field). The capture efficiency of a coaxial, circular receiver depends on |e| only. So the
// profiles see one decentre-equivalent offset e (micrometres in the fiber plane), and
// cannot tell a decentre from a tilt: a decentre and a tilt with d = -a w cancel, and the
// receiver is then aligned.
//
// Actuators. A fiber stage (x and y axes carrying the fiber, micrometres) moves e by its
// own travel; a beam-steering mirror (tip and tilt, microradians of mirror angle) turns the
// beam by twice its angle and moves e by 2 theta w. Profile k, taken with the actuator at
// p_k, sees e_k = e_0 + D(p_k); the fit finds e_0, the offset at the actuator's zero, and
// the centring position p* with e_0 + D(p*) = 0.
//
// Fits. The focus estimator's model (focus.hpp) with the offset added: per-bin nuisances
// G_j and per-profile scales a_k absorb the atmosphere and the laser energy, so only the
// change of each profile's shape with range carries the offset.
// - fit_lateral: profiles at two or more actuator positions: e_0 (x and y) and s0 jointly,
//   by Fisher scoring on the profiled likelihood from the best point of a coarse grid;
//   sigmas from the Fisher information with every nuisance eliminated.
// - estimate_lateral_magnitude: profiles of a z scan (no lateral actuator): |e| and s0,
//   since the direction is not observable; the sigma is that of |e|^2 mapped through the
//   square root, so that an offset too small to see reports 0 with an honest width.
// - plan_lateral_scan: positions and shots of a lateral scan for a shot budget, with the
//   expected sigma (the estimator's own Cramer-Rao bound at the planned truth).
//
// Threads: reentrant. Errors: FocusInputError for invalid input, naming what is wrong;
// a fit that fails statistically is a verdict.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "lidar/model/focus.hpp"
#include "lidar/model/signal.hpp"

namespace lidar::model {

enum class LateralActuator : std::uint8_t {
    fiber_stage,      ///< x and y axes carry the fiber; coordinates in micrometres
    steering_mirror,  ///< tip and tilt of a beam-steering mirror; coordinates in microradians
};
/// "fiber-stage", "steering-mirror".
[[nodiscard]] std::string_view to_string(LateralActuator actuator) noexcept;

/// Actuator coordinates of one profile: micrometres (fiber stage) or microradians (mirror).
struct LateralPosition {
    double x = 0.0;
    double y = 0.0;
};

/// The decentre-equivalent offset (metres) that one actuator coordinate makes with the
/// fiber plane at w metres behind the lens: 1e-6 c for the fiber stage, 2e-6 c w for the
/// mirror.
[[nodiscard]] double decentre_equivalent_m(LateralActuator actuator, double coordinate,
                                           double w_m) noexcept;
/// Its inverse: the coordinate that makes the offset `offset_m`.
[[nodiscard]] double actuator_coordinate(LateralActuator actuator, double offset_m,
                                         double w_m) noexcept;

struct LateralOptions {
    FocusOptions focus;  ///< windows, eta tolerance, p-value floor, saturation limit
    double s0_guess_um = 0.0;
    /// > 0: a Gaussian prior on s0 with this sigma around s0_guess_um (a previous focus
    /// calibration); 0: none, s0 is fitted from the profiles alone.
    double s0_prior_sigma_um = 0.0;
    /// Radius of the search for e_0 (decentre-equivalent micrometres).
    double max_offset_um = 1500.0;
    /// Throws FocusInputError naming "lateral.<field>" unless the focus options are valid,
    /// s0_guess_um is finite, s0_prior_sigma_um is finite and >= 0, and max_offset_um is in
    /// (0, 1e5].
    void validate() const;
};

enum class LateralVerdict : std::uint8_t {
    ok,
    saturated,        ///< bins in the fit window beyond the detector's linear range
    not_constrained,  ///< the data do not fix the offset (no light, positions too close, at the search edge)
    model_mismatch,   ///< the model cannot explain the data (p-value below the floor)
};
[[nodiscard]] std::string_view to_string(LateralVerdict verdict) noexcept;

struct LateralFit {
    double s0_um = 0.0;
    double s0_sigma_um = 0.0;
    /// e_0: the fiber's centre minus the image's centre at the actuator's zero, micrometres
    /// in the fiber plane (decentre-equivalent).
    double offset_x_um = 0.0;
    double offset_y_um = 0.0;
    double sigma_x_um = 0.0;
    double sigma_y_um = 0.0;
    double correlation = 0.0;  ///< of the x and y errors
    double offset_um = 0.0;    ///< |e_0|
    double offset_sigma_um = 0.0;
    /// The actuator position that centres the image on the fiber (e_0 + D(p) = 0).
    LateralPosition centre;
    double chi2 = 0.0;
    double dof = 0.0;
    double chi2_dof = 0.0;
    double p_value = 1.0;
    LateralVerdict verdict = LateralVerdict::ok;
    std::string reason;  ///< why, for any verdict other than ok
    std::vector<FocusProfileFit> profiles;
    std::vector<double> profile_offset_um;  ///< |e_k| of each profile at the fit
    std::size_t fit_bins = 0;
    std::size_t objective_evaluations = 0;
    std::uint64_t eta_evaluations = 0;
};

/// Fits e_0 and s0. Throws FocusInputError unless the profiles meet fit_focus's rules
/// (except distinct stage positions), `positions` has one entry per profile with finite
/// coordinates, at least two positions differ, and the options are valid.
[[nodiscard]] LateralFit fit_lateral(const FocusInstrument& instrument, LateralActuator actuator,
                                     std::span<const Profile> profiles,
                                     std::span<const LateralPosition> positions,
                                     const LateralOptions& options);

/// What z scans alone say of the lateral offset.
struct LateralMagnitude {
    double offset_um = 0.0;  ///< |e|, decentre-equivalent micrometres
    double sigma_um = 0.0;   ///< 1-sigma interval of |e|^2 mapped through the square root, halved
    double upper_um = 0.0;   ///< one-sided 95 % upper bound of |e|
    double s0_um = 0.0;      ///< s0 fitted jointly with |e|
    std::size_t objective_evaluations = 0;
    /// What the data cannot separate, for the operator.
    std::string note;
};

/// Fits |e| and s0 from profiles at two or more stage positions, starting from s0_um (a
/// focus fit's). Throws FocusInputError as fit_focus does.
[[nodiscard]] LateralMagnitude estimate_lateral_magnitude(const FocusInstrument& instrument,
                                                          std::span<const Profile> profiles,
                                                          double s0_um,
                                                          const FocusOptions& options = {});

struct LateralPlanOptions {
    std::uint64_t budget_shots = 200'000;  ///< over all positions
    std::uint64_t min_shots = 100;         ///< per position
    double s0_um = 0.0;                    ///< the focus, from a calibration
    double s0_sigma_um = 0.0;              ///< its sigma (the lateral fit's prior); 0: none
    int sign = +1;
    LateralPosition centre;  ///< the actuator position the scan is centred on
    /// The actuator's soft limits: every planned position lies inside them.
    double x_min = -1e9;
    double x_max = 1e9;
    double y_min = -1e9;
    double y_max = 1e9;
    /// Candidate fiber offsets q (stage z = s0 + sign q) for the scan, metres.
    std::vector<double> q_m{0.0, 1e-3, 2e-3};
    /// Candidate steps of the cross, decentre-equivalent micrometres.
    std::vector<double> step_um{100.0, 200.0, 300.0, 450.0};
    /// Throws FocusInputError naming "lateral_plan.<field>" unless budget_shots >= 5 *
    /// min_shots >= 5, sign is +-1, s0 and the limits are finite with the centre inside
    /// them, and the candidates are non-empty, finite, |q| < 0.1 m and steps in (0, 1e4] um.
    void validate() const;
};

struct LateralPlan {
    double z_um = 0.0;  ///< every position at this stage z
    std::vector<LateralPosition> positions;
    std::vector<std::uint64_t> shots;
    double step_um = 0.0;            ///< the cross's step, decentre-equivalent
    double expected_sigma_um = 0.0;  ///< rms of the x and y Cramer-Rao bounds of e_0
    double instrument_time_s = 0.0;
};

/// Chooses a five-position cross (centre and +-step in x and y) at one z from the
/// candidates, minimising the expected sigma of e_0 for `scene` (its alignment is ignored:
/// the truth is taken at the centre). Steps that would leave the limits are clipped to
/// them. Throws FocusInputError for invalid options or when no candidate fits the limits.
[[nodiscard]] LateralPlan plan_lateral_scan(const SignalScene& scene, LateralActuator actuator,
                                            const LateralPlanOptions& options);

}  // namespace lidar::model
