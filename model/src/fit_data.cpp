// Fit data and windows (fit_data.hpp).

#include "fit_data.hpp"

#include <limits>
#include <numeric>
#include <variant>

#include "lidar/model/design.hpp"
#include "validate.hpp"

namespace lidar::model::detail {

void input_error(const std::string& what) {
    throw FocusInputError(what);
}

namespace {

// The near field of the receiver, where the profiles' shapes differ: eight times the
// full-capture altitude of the infinity focus (Eq. 15). Beyond it every profile's capture
// efficiency is at its far-field value to within the slow approach of a blurred image, and
// the bins carry almost no information on s0 (docs/CALIBRATION.md: 0.03 % of the
// information for the reference scene) while they would cost most of the fit's time.
double auto_fit_max_range_m(const FocusInstrument& inst) {
    const auto& r = inst.optics.receiver();
    const auto& b = inst.optics.beam();
    const auto z_m = design::z_m_infinity_focus_m(r.mirror_diameter_m(), r.focal_length_m(),
                                                  b.initial_diameter_m(), b.divergence_rad(),
                                                  inst.optics.fiber().core_diameter_m());
    return z_m ? 8.0 * *z_m : std::numeric_limits<double>::infinity();
}

}  // namespace

Windows choose_windows(const FocusInstrument& inst, const Profile& p, const FocusOptions& o) {
    const std::size_t n = p.values.size();
    const double dz = p.bin_width_m;
    const double r0 = p.first_bin_range_m;
    const auto bin_at = [&](double range) {
        const double x = std::ceil((range - r0) / dz - 1e-9);
        return static_cast<std::size_t>(std::clamp(x, 0.0, static_cast<double>(n)));
    };
    Windows w;
    w.background_begin = o.background_from_m > 0.0 ? bin_at(o.background_from_m) : n - n / 8;
    if (w.background_begin + 16 > n) {
        input_error("background window: it must hold at least 16 bins (background_from_m = " +
                    std::to_string(o.background_from_m) + " m leaves " +
                    std::to_string(n - std::min(n, w.background_begin)) + ")");
    }
    const double f = inst.optics.receiver().focal_length_m();
    const double first_valid = f * (1.0 + 1e-6) + inst.pulse_length_m;
    w.fit_begin = bin_at(std::max(first_valid, o.fit_min_range_m));
    w.fit_end =
        std::min(bin_at(o.fit_max_range_m > 0.0 ? o.fit_max_range_m : auto_fit_max_range_m(inst)),
                 w.background_begin);
    if (w.fit_end <= w.fit_begin + 8) {
        input_error(
            "fit window: it must hold at least 8 bins between the first gate beyond f and "
            "the background window");
    }
    return w;
}

void validate_fit_input(const FocusInstrument& inst, std::span<const Profile> profiles,
                        const FocusOptions& o, bool distinct_positions) {
    if (inst.sign != 1 && inst.sign != -1) input_error("sign must be +1 or -1");
    if (!(std::isfinite(inst.sample_interval_s) && inst.sample_interval_s > 0.0)) {
        input_error("instrument: sample_interval_s must be finite and > 0");
    }
    if (!(std::isfinite(inst.pulse_length_m) && inst.pulse_length_m >= 0.0)) {
        input_error("instrument: pulse_length_m must be finite and >= 0");
    }
    o.validate();
    if (profiles.size() < 2)
        input_error("at least two profiles are needed, got " + std::to_string(profiles.size()));
    const DetectorKind kind = std::holds_alternative<PhotonCountingDetector>(inst.detector)
                                  ? DetectorKind::photon_counting
                                  : DetectorKind::analog;
    const Profile& first = profiles.front();
    const double expected_dz = 0.5 * kSpeedOfLight_m_per_s * inst.sample_interval_s;
    if (!(std::abs(first.bin_width_m - expected_dz) <= 1e-6 * expected_dz)) {
        input_error("profile 0: bin width " + std::to_string(first.bin_width_m) +
                    " m differs from c dt/2 = " + std::to_string(expected_dz) +
                    " m of the instrument's sample interval");
    }
    for (std::size_t k = 0; k < profiles.size(); ++k) {
        const Profile& p = profiles[k];
        const std::string name = "profile " + std::to_string(k);
        if (p.kind != kind) input_error(name + ": detector kind differs from the instrument's");
        if (p.values.size() < 64)
            input_error(name + ": " + std::to_string(p.values.size()) +
                        " bins, at least 64 are needed");
        if (p.values.size() != first.values.size())
            input_error(name + ": bin count differs from profile 0");
        if (!(p.bin_width_m > 0.0) || p.bin_width_m != first.bin_width_m)
            input_error(name + ": bin width must be positive and equal to profile 0's");
        if (!std::isfinite(p.first_bin_range_m) || p.first_bin_range_m < 0.0 ||
            p.first_bin_range_m != first.first_bin_range_m) {
            input_error(name + ": first-bin range must be finite, >= 0 and equal to profile 0's");
        }
        if (p.shots < 1) input_error(name + ": shots must be >= 1");
        if (!std::isfinite(p.stage_position_um))
            input_error(name + ": stage position is not finite");
        for (std::size_t i = 0; i < p.values.size(); ++i) {
            const double v = p.values[i];
            if (!std::isfinite(v) || (kind == DetectorKind::photon_counting && v < 0.0)) {
                input_error(name + ": value of bin " + std::to_string(i) + " is " +
                            (std::isfinite(v) ? "negative" : "not finite"));
            }
        }
    }
    if (!distinct_positions) return;
    double lo = profiles.front().stage_position_um;
    double hi = lo;
    for (const auto& p : profiles) {
        lo = std::min(lo, p.stage_position_um);
        hi = std::max(hi, p.stage_position_um);
    }
    if (!(hi > lo))
        input_error("the profiles must come from at least two distinct stage positions");
}

PreparedFit prepare_fit(const FocusInstrument& inst, std::span<const Profile> profiles,
                        const FocusOptions& options, bool distinct_positions) {
    validate_fit_input(inst, profiles, options, distinct_positions);
    PreparedFit out;
    out.win = choose_windows(inst, profiles.front(), options);
    const Windows& win = out.win;
    const std::size_t K = profiles.size();
    const bool poisson = std::holds_alternative<PhotonCountingDetector>(inst.detector);
    const double dt = inst.sample_interval_s;

    FitData& d = out.d;
    d.K = K;
    d.poisson = poisson;
    d.response.resize(K);
    d.b.resize(K);
    out.profiles.resize(K);

    // Background per profile from its window; the detector's response.
    std::vector<double> c0(K, 0.0);  // analog: electronic variance of a recorded value
    for (std::size_t k = 0; k < K; ++k) {
        const Profile& p = profiles[k];
        const auto first = p.values.begin() + static_cast<std::ptrdiff_t>(win.background_begin);
        const double n_bg = static_cast<double>(p.values.end() - first);
        const double mean = std::accumulate(first, p.values.end(), 0.0) / n_bg;
        double ss = 0.0;
        for (auto it = first; it != p.values.end(); ++it) ss += (*it - mean) * (*it - mean);
        const double sample_var = ss / (n_bg - 1.0);
        auto& pf = out.profiles[k];
        pf.stage_position_um = p.stage_position_um;
        if (poisson) {
            const auto& det = std::get<PhotonCountingDetector>(inst.detector);
            d.response[k].dead_time_c = det.dead_time_s / (static_cast<double>(p.shots) * dt);
            const double x = d.response[k].dead_time_c * mean;
            d.b[k] = x < 1.0 ? mean / (1.0 - x) : mean;
            pf.background = mean;
            pf.background_sigma = std::sqrt(std::max(mean, 1.0) / n_bg);
        } else {
            d.b[k] = mean;
            c0[k] = sample_var;
            pf.background = mean;
            pf.background_sigma = std::sqrt(sample_var / n_bg);
        }
    }

    // Fit bins and saturation.
    std::vector<std::size_t>& bins = out.bins;
    for (std::size_t i = win.fit_begin; i < win.fit_end; ++i) bins.push_back(i);
    const std::size_t J = bins.size();
    d.J = J;
    d.y.resize(K * J);
    d.use.assign(K * J, 1);
    if (!poisson) d.variance.resize(K * J);
    std::size_t& saturated = out.saturated;
    for (std::size_t k = 0; k < K; ++k) {
        const Profile& p = profiles[k];
        for (std::size_t j = 0; j < J; ++j) {
            const double v = p.values[bins[j]];
            const std::size_t idx = k * J + j;
            d.y[idx] = v;
            bool bad = false;
            if (poisson) {
                const double x = d.response[k].dead_time_c * v;
                bad = !(x < 1.0) || x / (1.0 - x) > options.dead_time_fraction_limit;
            } else {
                const auto& det = std::get<AnalogDetector>(inst.detector);
                const double lsb =
                    det.input_range_mV / std::ldexp(1.0, static_cast<int>(det.adc_bits));
                bad = v >= det.input_range_mV - 2.0 * lsb;
                const double gain_var = det.mV_per_photoelectron * det.excess_noise_factor *
                                        std::max(v - d.b[k], 0.0) / static_cast<double>(p.shots);
                d.variance[idx] = std::max(c0[k] + gain_var, 1e-30);
            }
            if (bad) {
                d.use[idx] = 0;
                ++out.profiles[k].saturated_bins;
                ++saturated;
            }
        }
    }

    // Tolerance of the capture efficiency: a twentieth of the relative noise of the best
    // bin (a model error that small cannot move s0 by a visible fraction of sigma: the
    // noise-free fits of tests/model/focus_test.cpp bound the bias), within [1e-8, 1e-4].
    double& eta_tolerance = out.eta_tolerance;
    eta_tolerance = options.eta_tolerance;
    if (eta_tolerance == 0.0) {
        double best_rel = 1.0;
        for (std::size_t k = 0; k < K; ++k) {
            for (std::size_t j = 0; j < J; ++j) {
                const std::size_t idx = k * J + j;
                const double net = d.y[idx] - d.b[k];
                if (d.use[idx] == 0 || !(net > 0.0)) continue;
                const double var = poisson ? std::max(d.y[idx], 1.0) : d.variance[idx];
                best_rel = std::min(best_rel, std::sqrt(var) / net);
            }
        }
        eta_tolerance = std::clamp(0.05 * best_rel, 1e-8, 1e-4);
    }
    return out;
}

Pearson pearson(const FitData& d, const Nuisances& nuisances, std::span<const double> h) {
    Pearson out;
    for (std::size_t j = 0; j < d.J; ++j) {
        double c = 0.0;
        double m = 0.0;
        bool enough = true;
        for (std::size_t k = 0; k < d.K; ++k) {
            const std::size_t idx = k * d.J + j;
            if (d.use[idx] == 0) continue;
            const double lambda = nuisances.lambda_at(h, k, j);
            if (d.poisson && lambda - d.response[k].phi(d.b[k]) < 5.0) enough = false;
            const double var = d.poisson ? lambda : d.variance[idx];
            c += (d.y[idx] - lambda) * (d.y[idx] - lambda) / var;
            m += 1.0;
        }
        if (!enough || m < 2.0) continue;
        out.chi2 += c;
        out.points += m;
        out.bins += 1.0;
    }
    return out;
}

FitData every_nth_bin(const FitData& d, std::size_t stride) {
    FitData c = d;
    std::vector<std::size_t> pick;
    for (std::size_t j = 0; j < d.J; j += stride) pick.push_back(j);
    const std::size_t n = pick.size();
    c.J = n;
    c.y.resize(d.K * n);
    c.use.resize(d.K * n);
    if (!d.poisson) c.variance.resize(d.K * n);
    for (std::size_t k = 0; k < d.K; ++k) {
        for (std::size_t t = 0; t < n; ++t) {
            c.y[k * n + t] = d.y[k * d.J + pick[t]];
            c.use[k * n + t] = d.use[k * d.J + pick[t]];
            if (!d.poisson) c.variance[k * n + t] = d.variance[k * d.J + pick[t]];
        }
    }
    return c;
}

}  // namespace lidar::model::detail
