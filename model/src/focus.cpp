// Focus estimator (lidar/model/focus.hpp; method in docs/CALIBRATION.md). The fit data and
// nuisances are in fit_data.hpp, the shape model and the information in shape_model.cpp.

#include "lidar/model/focus.hpp"

#include <algorithm>
#include <boost/math/special_functions/gamma.hpp>
#include <cmath>
#include <limits>
#include <memory>
#include <numeric>
#include <optional>
#include <string>
#include <utility>

#include "fit_data.hpp"
#include "focus_model.hpp"
#include "lidar/model/design.hpp"
#include "lidar/model/efficiency.hpp"
#include "validate.hpp"

namespace lidar::model {

std::string_view to_string(FocusVerdict verdict) noexcept {
    switch (verdict) {
        case FocusVerdict::ok:
            return "ok";
        case FocusVerdict::saturated:
            return "saturated";
        case FocusVerdict::not_constrained:
            return "not_constrained";
        case FocusVerdict::too_noisy:
            return "too_noisy";
        case FocusVerdict::model_mismatch:
            return "model_mismatch";
    }
    return "unknown";
}

FocusInstrument FocusInstrument::of(const SignalScene& scene, int sign) {
    const Scene& o = scene.optics();
    return FocusInstrument{Scene(o.receiver(), o.fiber(), o.beam(), Alignment{}), scene.detector(),
                           scene.laser().pulse_length_m(), scene.sampling().sample_interval_s(),
                           sign};
}

namespace {

using detail::FitData;
using detail::input_error;
using detail::Nuisances;
using detail::Response;
using detail::ShapeModel;

// "focus.<name> = <value> must be <allowed>", as FocusInputError.
[[noreturn]] void option_error(const char* name, double value, const std::string& allowed) {
    input_error(std::string("focus.") + name + " = " + detail::shortest(value) + " must be " +
                allowed);
}

}  // namespace

void FocusOptions::validate() const {
    for (const auto& [name, value] : {std::pair{"background_from_m", background_from_m},
                                      std::pair{"fit_min_range_m", fit_min_range_m},
                                      std::pair{"fit_max_range_m", fit_max_range_m}}) {
        if (!(std::isfinite(value) && value >= 0.0))
            option_error(name, value, "finite and >= 0 m (0: automatic)");
    }
    if (!std::isfinite(search_min_um)) option_error("search_min_um", search_min_um, "finite");
    if (!std::isfinite(search_max_um)) option_error("search_max_um", search_max_um, "finite");
    if ((search_min_um != 0.0 || search_max_um != 0.0) && !(search_max_um > search_min_um)) {
        option_error(
            "search_max_um", search_max_um,
            "> search_min_um = " + detail::shortest(search_min_um) + " um (or both 0: automatic)");
    }
    if (!(std::isfinite(search_margin_um) && search_margin_um >= 0.0))
        option_error("search_margin_um", search_margin_um, "finite and >= 0 um");
    if (!(std::isfinite(coarse_step_um) && coarse_step_um > 0.0))
        option_error("coarse_step_um", coarse_step_um, "finite and > 0 um");
    if (!(eta_tolerance == 0.0 || (eta_tolerance >= 1e-12 && eta_tolerance <= 1e-3)))
        option_error("eta_tolerance", eta_tolerance, "0 (automatic) or in [1e-12, 1e-3]");
    if (!(p_value_floor >= 0.0 && p_value_floor < 1.0))
        option_error("p_value_floor", p_value_floor, "in [0, 1)");
    if (!(dead_time_fraction_limit > 0.0 && dead_time_fraction_limit < 1.0))
        option_error("dead_time_fraction_limit", dead_time_fraction_limit, "in (0, 1)");
    if (!(max_sigma_um > 0.0)) option_error("max_sigma_um", max_sigma_um, "> 0 um");
}

// size-exception: one estimator (windows, grid search, refinement, sigma, verdict) that
// shares its state throughout; to be cut into stages with the lateral fit of focus.align.
FocusFit fit_focus(const FocusInstrument& inst, std::span<const Profile> profiles,
                   const FocusOptions& options) {
    detail::PreparedFit prep = detail::prepare_fit(inst, profiles, options, true);
    const std::size_t K = profiles.size();
    const bool poisson = prep.d.poisson;
    const FitData& d = prep.d;
    const std::vector<std::size_t>& bins = prep.bins;
    const std::size_t J = bins.size();
    const std::size_t saturated = prep.saturated;
    const double eta_tolerance = prep.eta_tolerance;
    FocusFit out;
    out.profiles = std::move(prep.profiles);

    // Two problems over the same data: the fine one on every fit bin, and a coarse one on
    // every eighth, for the scan that only has to find the basin.
    struct Problem {
        std::vector<std::size_t> bins;
        FitData data;
        std::optional<ShapeModel> model;
        std::optional<Nuisances> nuisances;
        std::vector<double> h;
    };
    const auto make_problem = [&](std::size_t stride) {
        auto pr = std::make_unique<Problem>();
        pr->data = detail::every_nth_bin(d, stride);
        const std::size_t n = pr->data.J;
        for (std::size_t j = 0; j < J; j += stride) pr->bins.push_back(bins[j]);
        pr->model.emplace(inst, profiles.front().bin_width_m, profiles.front().first_bin_range_m,
                          pr->bins);
        pr->nuisances.emplace(pr->data);
        pr->h.resize(K * n);
        return pr;
    };
    const auto fine_problem = make_problem(1);
    const auto coarse_problem = make_problem(8);
    Nuisances& nuisances = *fine_problem->nuisances;
    std::vector<double>& h = fine_problem->h;
    const ShapeModel& model = *fine_problem->model;
    const double sign = static_cast<double>(inst.sign);
    const auto q_of = [&](std::size_t k, double s0) {
        return sign * (profiles[k].stage_position_um - s0) * 1e-6;
    };
    const double inf = std::numeric_limits<double>::infinity();
    const auto evaluate = [&](Problem& pr, double s0, ShapeModel::Rule rule, double tol) {
        ++out.objective_evaluations;
        const std::size_t n = pr.bins.size();
        for (std::size_t k = 0; k < K; ++k) {
            if (!pr.model->shape(q_of(k, s0), rule, tol, std::span<double>(pr.h).subspan(k * n, n),
                                 out.eta_evaluations)) {
                return inf;
            }
        }
        return pr.nuisances->solve(pr.h);
    };
    const auto objective = [&](double s0, ShapeModel::Rule rule, double tol) {
        return evaluate(*fine_problem, s0, rule, tol);
    };

    // Search interval: the positions' span widened by the margin, and clipped so that
    // every profile's q stays inside the model's range.
    double pos_lo = profiles.front().stage_position_um;
    double pos_hi = pos_lo;
    for (const auto& p : profiles) {
        pos_lo = std::min(pos_lo, p.stage_position_um);
        pos_hi = std::max(pos_hi, p.stage_position_um);
    }
    double s_lo = options.search_min_um;
    double s_hi = options.search_max_um;
    if (s_lo == 0.0 && s_hi == 0.0) {
        s_lo = pos_lo - options.search_margin_um;
        s_hi = pos_hi + options.search_margin_um;
    }
    const double q_lim_um = model.max_abs_q_m() * 1e6 * (1.0 - 1e-6);
    s_lo = std::max(s_lo, pos_hi - q_lim_um);
    s_hi = std::min(s_hi, pos_lo + q_lim_um);
    if (!(s_hi > s_lo))
        input_error("search interval is empty once every q is kept inside |q| < f/2");

    // 1. Coarse scan: the centroid rule at a loose tolerance, only to find the basin; on a
    // grid of twice the coarse step, then the two points a coarse step either side of the
    // best one.
    const double coarse_tol = std::max(eta_tolerance, 1e-3);
    const auto coarse = [&](double s) {
        return evaluate(*coarse_problem, s, ShapeModel::Rule::centroid, coarse_tol);
    };
    const std::size_t steps = std::max<std::size_t>(
        2, static_cast<std::size_t>(std::ceil((s_hi - s_lo) / (2.0 * options.coarse_step_um))));
    const double wide = (s_hi - s_lo) / static_cast<double>(steps);
    std::vector<double> scan(steps + 1);
    std::size_t best = 0;
    for (std::size_t i = 0; i <= steps; ++i) {
        scan[i] = coarse(s_lo + wide * static_cast<double>(i));
        if (scan[i] < scan[best]) best = i;
    }
    const double step = 0.5 * wide;
    double s_best = s_lo + wide * static_cast<double>(best);
    double v_best = scan[best];
    double v_left = s_best - step >= s_lo ? coarse(s_best - step) : inf;
    double v_right = s_best + step <= s_hi ? coarse(s_best + step) : inf;
    // 2. The parabola through the best point and its neighbours a coarse step away: its
    // vertex starts the refinement, its curvature sets the first difference step.
    if (v_left < v_best || v_right < v_best) {
        // The minimum lies towards a neighbour: centre on it (its outer neighbour is a
        // grid point, or the search edge).
        const bool go_left = v_left < v_right;
        const double centre_s = s_best + (go_left ? -step : step);
        const double centre_v = go_left ? v_left : v_right;
        const double outer_s = centre_s + (go_left ? -step : step);
        const double outer_v =
            (outer_s >= s_lo && outer_s <= s_hi)
                ? (best > 0 && go_left ? scan[best - 1]
                                       : (!go_left && best < steps ? scan[best + 1] : inf))
                : inf;
        (go_left ? v_right : v_left) = v_best;
        (go_left ? v_left : v_right) = outer_v;
        s_best = centre_s;
        v_best = centre_v;
    }
    double s_hat = s_best;
    double hstep = 0.05 * step;
    if (std::isfinite(v_left) && std::isfinite(v_right)) {
        const double curv = (v_right - 2.0 * v_best + v_left) / (step * step);
        if (curv > 0.0) {
            s_hat += std::clamp(-0.5 * (v_right - v_left) / (step * curv), -step, step);
            hstep = std::sqrt(2.0 / curv);
        }
    }
    hstep = std::clamp(hstep, 0.05, 0.25 * step);

    // 3. Newton steps on the gate-integrated model: three-point derivatives with a step
    // of about one sigma (the step is re-set from the curvature), until the Newton move is
    // below a tenth of sigma with the step settled. The centre is evaluated last so that
    // the nuisances are those of the centre.
    const auto fine = [&](double s) { return objective(s, ShapeModel::Rule::gate, eta_tolerance); };
    std::vector<double> h_plus(K * J);
    std::vector<double> h_minus(K * J);
    std::vector<double> h_centre(K * J);
    double stencil_h = hstep;    // the step of the stencil in h_plus, h_minus
    bool minimum_found = false;  // the last stencil had positive curvature
    for (int it = 0; it < 8; ++it) {
        const double dp = fine(s_hat + hstep);
        h_plus = h;
        const double dm = fine(s_hat - hstep);
        h_minus = h;
        const double d0 = fine(s_hat);
        h_centre = h;
        stencil_h = hstep;
        const double curv = (dp - 2.0 * d0 + dm) / (hstep * hstep);
        const double slope = (dp - dm) / (2.0 * hstep);
        minimum_found = curv > 0.0 && std::isfinite(curv);
        if (!minimum_found) {
            hstep *= 4.0;  // flat or noisy at this scale: look wider
            if (hstep > step) break;
            continue;
        }
        const double sigma_obs = std::sqrt(2.0 / curv);
        const double move = std::clamp(-slope / curv, -2.0 * step, 2.0 * step);
        const double next_h = std::clamp(sigma_obs, 0.01, step);
        // A difference step within a factor 3 of sigma gives the curvature well enough.
        const bool settled = next_h <= 3.0 * hstep && next_h >= hstep / 3.0;
        if (std::abs(move) <= 0.1 * sigma_obs && settled) break;
        if (settled && std::abs(move) <= 4.0 * sigma_obs) {
            // Within four sigma the objective is quadratic to far better than its noise:
            // take the Newton point and evaluate only the centre there (the derivative of H
            // from the stencil just used changes negligibly over that move).
            s_hat = std::clamp(s_hat + move, s_lo, s_hi);
            fine(s_hat);
            h_centre = h;
            break;
        }
        s_hat = std::clamp(s_hat + move, s_lo, s_hi);
        hstep = next_h;
        if (it == 7) {  // out of iterations: leave the state at the final point
            fine(s_hat + hstep);
            h_plus = h;
            fine(s_hat - hstep);
            h_minus = h;
            fine(s_hat);
            h_centre = h;
            stencil_h = hstep;
        }
    }
    const std::vector<double> g_fit = nuisances.g();
    const std::vector<double> a_fit = nuisances.a();
    std::vector<double> dh(K * J);
    for (std::size_t i = 0; i < K * J; ++i) dh[i] = (h_plus[i] - h_minus[i]) / (2.0 * stencil_h);

    detail::FisherInputs fi;
    fi.profiles = K;
    fi.bins = J;
    fi.h = h_centre;
    fi.dh_ds = dh;
    fi.g = g_fit;
    fi.a = a_fit;
    fi.b = d.b;
    if (!poisson) fi.variance = d.variance;
    fi.use = d.use;
    fi.response = d.response;
    const double info = detail::effective_information_s0(fi);

    // Lateral check: a score test of the aligned model against a small lateral misalignment
    // (a beam tilt of a fifth of the core radius over f, which is also a fiber decentre of
    // a fifth of the core radius, docs/CALIBRATION.md). Its direction in the data space is
    // v = a G (H_probe - H_base), both with the centroid rule; its efficient score, with s0,
    // G and a eliminated, is N(0, 1) under the aligned model. Misalignment only ever costs
    // capture in this direction, so the test is one-sided.
    // The probe's beam is the same Gaussian untruncated (truncation 6: its edge holds 1e-31
    // of the power), for which the off-axis arc weight is a Bessel closed form: any fixed
    // direction gives a valid test, and this one costs a 1-D integral per bin instead of a
    // nested 2-D one.
    {
        const Scene& o = inst.optics;
        const double t_probe =
            0.2 * 0.5 * o.fiber().core_diameter_m() / o.receiver().focal_length_m();
        const bool gaussian = o.beam().profile() == BeamProfile::gaussian;
        const Beam beam(o.beam().initial_diameter_m(), o.beam().divergence_rad(),
                        o.beam().profile(), gaussian ? 6.0 : o.beam().truncation());
        FocusInstrument aligned_probe = inst;
        aligned_probe.optics = Scene(o.receiver(), o.fiber(), beam, Alignment{});
        FocusInstrument probe = inst;
        probe.optics =
            Scene(o.receiver(), o.fiber(), beam, Alignment(AlignmentValues{.tilt_x_rad = t_probe}));
        const ShapeModel probe_model(probe, profiles.front().bin_width_m,
                                     profiles.front().first_bin_range_m, bins);
        const ShapeModel base_model(aligned_probe, profiles.front().bin_width_m,
                                    profiles.front().first_bin_range_m, bins);
        std::vector<double> hp(K * J);
        std::vector<double> hc(K * J);
        bool ok = true;
        for (std::size_t k = 0; k < K && ok; ++k) {
            ok = probe_model.shape(q_of(k, s_hat), ShapeModel::Rule::centroid, 1e-4,
                                   std::span<double>(hp).subspan(k * J, J), out.eta_evaluations) &&
                 base_model.shape(q_of(k, s_hat), ShapeModel::Rule::centroid, 1e-4,
                                  std::span<double>(hc).subspan(k * J, J), out.eta_evaluations);
        }
        if (ok) {
            std::vector<double> v(K * J);
            double score = 0.0;
            for (std::size_t k = 0; k < K; ++k) {
                for (std::size_t j = 0; j < J; ++j) {
                    const std::size_t idx = k * J + j;
                    v[idx] = a_fit[k] * g_fit[j] * (hp[idx] - hc[idx]);
                    if (d.use[idx] == 0) continue;
                    const double mu = a_fit[k] * h_centre[idx] * g_fit[j] + d.b[k];
                    const double lambda = std::max(d.response[k].phi(mu), 1e-300);
                    const double var = poisson ? lambda : d.variance[idx];
                    score += (d.y[idx] - lambda) / var * d.response[k].phi_prime(mu) * v[idx];
                }
            }
            const detail::Information2 i2 = detail::effective_information(fi, v);
            const double i_eff = i2.ss > 0.0 ? i2.cc - i2.sc * i2.sc / i2.ss : i2.cc;
            if (i_eff > 0.0) out.lateral_score_z = score / std::sqrt(i_eff);
        }
    }

    const detail::Pearson gof = detail::pearson(d, nuisances, h_centre);
    const double chi2 = gof.chi2;
    const double gof_points = gof.points;
    const double gof_bins = gof.bins;
    out.s0_um = s_hat;
    out.fit_bins = J;
    out.chi2 = chi2;
    out.dof = gof_points - gof_bins - static_cast<double>(K);
    out.chi2_dof = out.dof > 0.0 ? chi2 / out.dof : 0.0;
    out.p_value = out.dof > 0.0 ? boost::math::gamma_q(0.5 * out.dof, 0.5 * chi2) : 0.0;
    out.crb_sigma_um = info > 0.0 ? 1.0 / std::sqrt(info) : inf;
    out.sigma_um = out.crb_sigma_um * std::sqrt(std::max(1.0, out.chi2_dof));
    out.window_bins = bins;
    for (std::size_t k = 0; k < K; ++k) {
        out.profiles[k].q_m = q_of(k, s_hat);
        out.profiles[k].scale = a_fit[k];
        std::vector<double>& e = out.profiles[k].expected;
        e.resize(J);
        for (std::size_t j = 0; j < J; ++j)
            e[j] = nuisances.lambda_at(h_centre, k, j);
    }

    // Verdicts, the most fundamental first.
    const double edge = step;  // one coarse step (250 um by default) from either end
    out.at_search_edge = s_hat - s_lo < edge || s_hi - s_hat < edge;
    if (saturated > 0) {
        out.verdict = FocusVerdict::saturated;
        out.reason = std::to_string(saturated) +
                     " bins in the fit window are beyond the detector's linear range";
    } else if (!(out.dof > 0.0) || !std::isfinite(out.crb_sigma_um)) {
        out.verdict = FocusVerdict::not_constrained;
        out.reason = "the data do not constrain s0 (no degrees of freedom or zero information)";
    } else if (!minimum_found) {
        out.verdict = FocusVerdict::not_constrained;
        out.reason = "no minimum of the objective found near s0 = " + std::to_string(s_hat) + " um";
    } else if (out.at_search_edge) {
        out.verdict = FocusVerdict::not_constrained;
        out.reason = "s0 lies at the edge of the search interval [" + std::to_string(s_lo) + ", " +
                     std::to_string(s_hi) + "] um";
    } else if (0.5 * std::erfc(out.lateral_score_z / std::sqrt(2.0)) < options.p_value_floor) {
        out.verdict = FocusVerdict::model_mismatch;
        out.reason =
            "lateral misalignment suspected: the data lose capture the way a decentred fiber or a "
            "tilted beam does (score z = " +
            std::to_string(out.lateral_score_z) + ")";
    } else if (out.p_value < options.p_value_floor) {
        out.verdict = FocusVerdict::model_mismatch;
        out.reason = "the aligned model does not explain the data: chi2/dof = " +
                     std::to_string(out.chi2_dof) + ", p = " + std::to_string(out.p_value);
    } else if (out.sigma_um > options.max_sigma_um) {
        out.verdict = FocusVerdict::too_noisy;
        out.reason = "sigma = " + std::to_string(out.sigma_um) + " um exceeds the limit of " +
                     std::to_string(options.max_sigma_um) + " um";
    }
    if (!std::isfinite(out.sigma_um)) {
        out.sigma_um = 0.0;
        out.crb_sigma_um = 0.0;
    }
    return out;
}

}  // namespace lidar::model
