// Experiment design for focus calibration, and the operating point that follows from a
// found s0 (docs/CALIBRATION.md).
//
// Design: before anything is measured, choose the stage positions and shots per position
// that minimise the Cramer-Rao bound of s0 for a scene (the expected atmosphere and
// instrument) and a time budget, around a guess of s0. Candidate offsets q lie on a grid;
// for each number of positions the design is improved by exchange (one position at a
// time replaced by the best candidate) until no exchange lowers the bound; shots are
// split equally. The bound is the estimator's own (focus_cramer_rao_um), so it is what
// the estimator reaches when the truth is as planned.
//
// Operating point: q for a target mode, and the stage position s = s0 + sign * q * 1e6.
//
// Threads: reentrant. Errors: ParameterError / FocusInputError for invalid requests.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string_view>
#include <vector>

#include "lidar/model/parameters.hpp"
#include "lidar/model/signal.hpp"

namespace lidar::model {

struct PlanOptions {
    std::uint64_t budget_shots = 200'000;  ///< total over all positions, >= 2 * min_shots
    double s0_guess_um = 0.0;
    int sign = +1;
    double q_min_m = -2e-3;  ///< candidate offsets [q_min, q_max] step q_step
    double q_max_m = 4e-3;
    double q_step_m = 0.25e-3;
    std::size_t max_positions = 5;  ///< designs with 2 .. max_positions positions
    std::uint64_t min_shots = 100;  ///< per position

    /// The rules plan_focus_scan relies on that need no scene. Throws ParameterError (a
    /// std::invalid_argument) named "plan.<field>", with the allowed range, unless
    /// sign is +1 or -1; s0_guess_um is finite; 2 <= max_positions <= 10; min_shots >= 1;
    /// 2 * min_shots <= budget_shots <= 1e12; q_min_m and q_max_m are finite with
    /// q_max_m > q_min_m; q_step_m > 0 gives 2 to 201 candidates: q_step_m <= q_max_m -
    /// q_min_m and (q_max_m - q_min_m) / q_step_m <= 200. plan_focus_scan also needs
    /// |q_min_m|, |q_max_m| < f/2 for the scene's focal length f.
    void validate() const;
};

struct FocusPlan {
    std::vector<double> positions_um;
    std::vector<std::uint64_t> shots;
    std::vector<double> q_m;  ///< the offsets the positions put the fiber at, if s0 is the guess
    double expected_sigma_um = 0.0;  ///< Cramer-Rao bound of the design
    double instrument_time_s = 0.0;  ///< shots / repetition rate
    /// Best bound found with exactly n positions, n = 2 .. max_positions (index n - 2).
    std::vector<double> sigma_by_positions_um;
};

/// Throws ParameterError for options out of range (named "plan.<field>").
[[nodiscard]] FocusPlan plan_focus_scan(const SignalScene& scene, const PlanOptions& options);

enum class TargetMode : std::uint8_t {
    infinity,       ///< q = 0
    max_capture,    ///< the q that minimises the altitude of full capture (exact; Eq. 21 beside)
    dynamic_range,  ///< the largest q <= max-capture q whose signal dynamic range over a window
                    ///< stays below a limit
    given_q,        ///< a q the user gives
};

/// Every target mode, in the order the documentation and the tools list them.
inline constexpr std::array<TargetMode, 4> kTargetModes{
    TargetMode::infinity, TargetMode::max_capture, TargetMode::dynamic_range, TargetMode::given_q};

/// The one spelling of each target mode wherever people type or read it (the lidar-model
/// targets, the configuration's calibration.target, the API's target parameters and
/// results, the state file): "infinity", "max-capture", "dynamic-range", "given-q"
/// (docs/GLOSSARY.md).
[[nodiscard]] std::string_view to_string(TargetMode mode) noexcept;
/// The mode spelt `name` by to_string, or nullopt for any other text (no other spelling,
/// no case folding).
[[nodiscard]] std::optional<TargetMode> parse_target_mode(std::string_view name) noexcept;

struct TargetRequest {
    TargetMode mode = TargetMode::infinity;
    double q_m = 0.0;             ///< given_q
    double window_min_m = 100.0;  ///< dynamic_range: altitude window
    double window_max_m = 5000.0;
    double max_dynamic_range = 1e3;  ///< max S / min S over the window, S = eta (1000/z)^2

    /// The rules operating_point relies on that need no optics, for the fields the mode
    /// uses. Throws ParameterError named "target.<field>", with the allowed range, unless
    /// the mode is one of TargetMode's; given_q: q_m is finite; dynamic_range: window_min_m
    /// is finite and > 0, window_min_m < window_max_m <= 1e6 m, and max_dynamic_range is
    /// finite and > 1. operating_point also needs |q_m| < f/2 (given_q) and window_min_m > f
    /// (dynamic_range) for the receiver's focal length f.
    void validate() const;
};

struct OperatingPoint {
    TargetMode mode = TargetMode::infinity;
    double q_m = 0.0;
    double stage_position_um = 0.0;
    std::optional<double> paper_q_m;       ///< Eq. (21) for max_capture
    std::optional<double> full_capture_m;  ///< lowest altitude with eta = 1 at this q
    std::optional<double> dynamic_range;   ///< over the request's window (dynamic_range mode)
};

/// Throws ParameterError for an invalid request (for example no q meets the dynamic-range
/// limit: the message says the smallest range reachable) and FocusInputError when sign is
/// not +-1.
[[nodiscard]] OperatingPoint operating_point(const Scene& optics, double s0_um, int sign,
                                             const TargetRequest& request);

}  // namespace lidar::model
