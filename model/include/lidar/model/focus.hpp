// Focus estimator: from profiles taken at two or more stage positions, the stage
// coordinate s0 of the infinity focus (docs/CALIBRATION.md).
//
// Model. Profile k was taken with the stage at s_k (micrometres, the stage's own
// coordinate); the fiber then sat at q_k = sign * (s_k - s0) * 1e-6 m. Its expected
// recorded counts in range bin i are
//     lambda_ki = phi_k( a_k * H_i(q_k) * G_i + b_k ),
// H_i(q) the capture efficiency eta averaged over bin i's gate kernel with the 1/z^2
// weight (the exact model of an aligned receiver), G_i one free value per bin shared by
// all profiles (beta T^2 and the instrument constants: the atmosphere cancels, it is never
// modelled), a_k the profile's relative laser energy (a_1 = 1), b_k its background, and
// phi_k the detector's response (non-paralysable dead time for photon counting; identity
// for analog). The background b_k comes from the profile's far bins (the background
// window), where the signal is assumed negligible.
// Fit. Photon counting: Poisson likelihood (deviance); analog: Gaussian with the variance
// law of the detector (electronic part measured in the background window). For each trial
// s0 the nuisances (G_i, a_k) are solved by Fisher scoring; s0 minimises the profiled
// objective: a coarse scan over the search interval, then Newton steps. sigma is the
// Cramer-Rao bound at the fit (Fisher information with every nuisance eliminated),
// scaled by sqrt(chi2/dof) when that exceeds 1.
// Verdicts say when the number must not be used: saturated data, a fit that the model
// cannot explain (p-value below the floor: a moving cloud, a wrong sign), a lateral
// misalignment (a one-sided score test against a small beam tilt / fiber decentre), s0 on
// the edge of the search interval, or an uncertainty too large to be useful.
//
// Threads: reentrant. Errors: fit_focus throws FocusInputError for inconsistent or
// invalid input (naming the profile and the problem); a fit that fails statistically is a
// verdict, not an exception.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "lidar/model/parameters.hpp"
#include "lidar/model/signal.hpp"

namespace lidar::model {

class FocusInputError : public std::invalid_argument {
  public:
    using std::invalid_argument::invalid_argument;
};

/// What the estimator knows of the instrument: the receiver, fiber and beam (alignment is
/// what it assumes: coaxial), the gate kernel and the detector's response and noise law.
struct FocusInstrument {
    Scene optics;  ///< the alignment's q is ignored; decentre and tilt are assumed 0
    Detector detector;
    double pulse_length_m = 0.0;
    double sample_interval_s = 25e-9;
    int sign = +1;  ///< q = sign * (s - s0) * 1e-6 m; +1 or -1

    /// The instrument of a signal scene (its optics with the alignment reset).
    [[nodiscard]] static FocusInstrument of(const SignalScene& scene, int sign = +1);
};

struct FocusOptions {
    /// Ranges whose gates start at or beyond this belong to the background window;
    /// 0: the last eighth of the record.
    double background_from_m = 0.0;
    /// Fit window [min, max) in range; 0: from the first gate beyond f, and up to eight times
    /// the full-capture altitude of the infinity focus (Eq. 15) or the background window.
    double fit_min_range_m = 0.0;
    double fit_max_range_m = 0.0;
    /// Search interval for s0, micrometres; both 0: the positions' span widened by
    /// `search_margin_um` on each side.
    double search_min_um = 0.0;
    double search_max_um = 0.0;
    double search_margin_um = 1000.0;
    double coarse_step_um = 250.0;
    /// Absolute tolerance of the capture efficiency in the fit; 0: a twentieth of the
    /// relative noise of the best bin, within [1e-8, 1e-4].
    double eta_tolerance = 0.0;
    /// p-value of the goodness of fit below which the verdict is model_mismatch.
    double p_value_floor = 1e-3;
    /// Photon counting: dead-time fraction n tau/t_bin above which a bin is saturated.
    double dead_time_fraction_limit = 0.1;
    /// sigma above which the verdict is too_noisy (micrometres).
    double max_sigma_um = 200.0;

    /// The rules fit_focus relies on that need no profiles. Throws FocusInputError (a
    /// std::invalid_argument) whose message names "focus.<field>" and the allowed range,
    /// unless background_from_m, fit_min_range_m and fit_max_range_m are finite and >= 0;
    /// search_min_um and search_max_um are finite, and search_max_um > search_min_um unless
    /// both are 0; search_margin_um is finite and >= 0; coarse_step_um is finite and > 0;
    /// eta_tolerance is 0 or in [1e-12, 1e-3]; p_value_floor is in [0, 1);
    /// dead_time_fraction_limit is in (0, 1); max_sigma_um is > 0. fit_focus calls it.
    void validate() const;
};

enum class FocusVerdict : std::uint8_t {
    ok,
    saturated,        ///< bins in the fit window beyond the detector's linear range
    not_constrained,  ///< s0 at the edge of the search interval, or no degrees of freedom left
    too_noisy,        ///< sigma above the limit
    model_mismatch,   ///< the aligned model cannot explain the data (p-value below the floor)
};
[[nodiscard]] std::string_view to_string(FocusVerdict verdict) noexcept;

struct FocusProfileFit {
    double stage_position_um = 0.0;
    double q_m = 0.0;         ///< at the fitted s0
    double scale = 1.0;       ///< a_k (relative laser energy; 1 for the first profile)
    double background = 0.0;  ///< b_k per bin, in the profile's units
    double background_sigma = 0.0;
    std::size_t saturated_bins = 0;
    /// The fitted model's expected recorded value (the profile's units, background and
    /// detector response included) in each bin of the fit window (FocusFit::window_bins),
    /// with the per-bin nuisances solved at the fitted s0: what to plot beside the data.
    std::vector<double> expected;
};

struct FocusFit {
    double s0_um = 0.0;
    double sigma_um = 0.0;      ///< reported 1-sigma: crb_sigma_um * max(1, sqrt(chi2_dof))
    double crb_sigma_um = 0.0;  ///< Fisher information at the fit, nuisances eliminated
    double chi2 = 0.0;          ///< Pearson chi-square at the fit
    double dof = 0.0;
    double chi2_dof = 0.0;
    double p_value = 1.0;
    FocusVerdict verdict = FocusVerdict::ok;
    /// s0 lies within one coarse step of the search interval's end: the truth may lie beyond.
    bool at_search_edge = false;
    std::string reason;  ///< why, for any verdict other than ok
    /// Score test of the aligned model against a small lateral misalignment (N(0, 1) when
    /// aligned; large and positive when the data lose capture as a decentred fiber or a
    /// tilted beam makes them). model_mismatch when its one-sided p-value is below the floor.
    double lateral_score_z = 0.0;
    std::vector<FocusProfileFit> profiles;
    std::size_t fit_bins = 0;  ///< range bins in the fit window
    /// The record's bin index of each bin in the fit window, increasing.
    std::vector<std::size_t> window_bins;
    std::size_t objective_evaluations = 0;
    std::uint64_t eta_evaluations = 0;
};

/// Fits s0. Throws FocusInputError unless there are >= 2 profiles at >= 2 distinct stage
/// positions, all of the instrument's detector kind with equal bin counts (>= 64), bin
/// widths and first-bin ranges, finite values (non-negative for photon counting) and
/// shots >= 1, and unless the options are consistent (windows inside the record, search
/// interval non-empty).
[[nodiscard]] FocusFit fit_focus(const FocusInstrument& instrument,
                                 std::span<const Profile> profiles,
                                 const FocusOptions& options = {});

/// Expected uncertainty (Cramer-Rao bound, micrometres) of s0 for profiles at the given
/// stage positions with the given shots each, if the truth is `scene` with the infinity
/// focus at s0_um: the estimator's own model and nuisances, the scene's expected counts.
/// Throws FocusInputError for mismatched spans or fewer than two positions.
[[nodiscard]] double focus_cramer_rao_um(const SignalScene& scene, int sign, double s0_um,
                                         std::span<const double> positions_um,
                                         std::span<const std::uint64_t> shots);

}  // namespace lidar::model
