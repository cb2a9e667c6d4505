// Experiment design (Cramer-Rao bound of the focus estimator) and operating points
// (lidar/model/plan.hpp, lidar/model/focus.hpp).

#include "lidar/model/plan.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "focus_model.hpp"
#include "lidar/model/design.hpp"
#include "lidar/model/efficiency.hpp"
#include "lidar/model/focus.hpp"
#include "validate.hpp"

namespace lidar::model {

std::string_view to_string(TargetMode mode) noexcept {
    switch (mode) {
        case TargetMode::infinity:
            return "infinity";
        case TargetMode::max_capture:
            return "max-capture";
        case TargetMode::dynamic_range:
            return "dynamic-range";
        case TargetMode::given_q:
            return "given-q";
    }
    return "unknown";
}

std::optional<TargetMode> parse_target_mode(std::string_view name) noexcept {
    for (const TargetMode mode : kTargetModes) {
        if (to_string(mode) == name) return mode;
    }
    return std::nullopt;
}

namespace {

using detail::Response;
using detail::ShapeModel;

// The estimator's model evaluated on a scene's truth: per-shot signal without the capture
// efficiency G1_j, background, detector; H and dH/ds0 per candidate offset q.
class ExpectedFisher {
  public:
    ExpectedFisher(const SignalScene& scene, int sign) : scene_(scene), sign_(sign) {
        if (sign != 1 && sign != -1) throw FocusInputError("sign must be +1 or -1");
        const FocusInstrument inst = FocusInstrument::of(scene, sign);
        const Sampling& smp = scene.sampling();
        const std::size_t n = smp.bins();
        const double f = scene.optics().receiver().focal_length_m();
        for (std::size_t i = 0; i < n - n / 8; ++i) {
            if (smp.bin_start_m(i) > f * (1.0 + 1e-6) + inst.pulse_length_m) bins_.push_back(i);
        }
        model_.emplace(inst, smp.bin_width_m(), smp.first_bin_range_m(), bins_);
        poisson_ = scene.detector_kind() == DetectorKind::photon_counting;
        const double eff = poisson_ ? std::get<PhotonCountingDetector>(scene.detector()).efficiency
                                    : std::get<AnalogDetector>(scene.detector()).efficiency;
        const double c = scene.laser().photons_per_pulse() * eff * scene.collecting_area_m2();
        const Atmosphere& atm = scene.atmosphere();
        g1_.resize(bins_.size());
        for (std::size_t j = 0; j < bins_.size(); ++j) {
            // beta T^2 at the kernel centroid (smooth across a bin) times the integral of
            // K/z^2, both from the estimator's own shape model.
            const double mass = model_->inverse_square_mass(j);
            const double z = model_->kernel_centroid_m(j);
            g1_[j] = c * atm.backscatter_per_m_sr(z) * atm.two_way_transmission(z) * mass;
        }
        bg_pe_ = scene.background_rate_hz() * smp.sample_interval_s();
    }

    struct Shape {
        std::vector<double> h;
        std::vector<double> dh_ds;  // per micrometre of s0
    };

    // H at offset q and its derivative with respect to s0 (dq/ds0 = -sign 1e-6).
    [[nodiscard]] Shape shape(double q_m) const {
        const std::size_t J = bins_.size();
        Shape s{std::vector<double>(J), std::vector<double>(J)};
        std::vector<double> hp(J);
        std::vector<double> hm(J);
        const double delta_um = 0.5;
        const double dq = sign_ * delta_um * 1e-6;
        std::uint64_t evals = 0;
        if (!model_->shape(q_m, ShapeModel::Rule::gate, kTolerance, s.h, evals) ||
            !model_->shape(q_m + dq, ShapeModel::Rule::gate, kTolerance, hp, evals) ||
            !model_->shape(q_m - dq, ShapeModel::Rule::gate, kTolerance, hm, evals)) {
            throw FocusInputError(
                "a position puts the fiber outside |q| < f/2 (q = " + std::to_string(q_m) + " m)");
        }
        for (std::size_t j = 0; j < J; ++j) s.dh_ds[j] = (hm[j] - hp[j]) / (2.0 * delta_um);
        return s;
    }

    // Bound (micrometres) for profiles with the given shapes and shots.
    [[nodiscard]] double sigma_um(const std::vector<const Shape*>& shapes,
                                  const std::vector<std::uint64_t>& shots) const {
        const std::size_t K = shapes.size();
        const std::size_t J = bins_.size();
        std::vector<double> h(K * J);
        std::vector<double> dh(K * J);
        std::vector<double> a(K);
        std::vector<double> b(K);
        std::vector<double> g(J);
        std::vector<double> variance;
        std::vector<Response> resp(K);
        for (std::size_t k = 0; k < K; ++k) {
            std::copy(shapes[k]->h.begin(), shapes[k]->h.end(),
                      h.begin() + static_cast<std::ptrdiff_t>(k * J));
            std::copy(shapes[k]->dh_ds.begin(), shapes[k]->dh_ds.end(),
                      dh.begin() + static_cast<std::ptrdiff_t>(k * J));
        }
        if (poisson_) {
            // Recorded: N-shot count sums. G_j = G1_j N_0; a_k = N_k/N_0 folds unequal shots in.
            const auto& det = std::get<PhotonCountingDetector>(scene_.detector());
            const double n0 = static_cast<double>(shots[0]);
            for (std::size_t j = 0; j < J; ++j) g[j] = g1_[j] * n0;
            for (std::size_t k = 0; k < K; ++k) {
                const double nk = static_cast<double>(shots[k]);
                a[k] = nk / n0;
                b[k] = bg_pe_ * nk;
                resp[k].dead_time_c =
                    det.dead_time_s / (nk * scene_.sampling().sample_interval_s());
            }
        } else {
            // Recorded: mean mV per shot, variance (sigma_e^2 + LSB^2/12 + kappa^2 F pe)/N_k.
            const auto& det = std::get<AnalogDetector>(scene_.detector());
            const double lsb = det.input_range_mV / std::ldexp(1.0, static_cast<int>(det.adc_bits));
            variance.resize(K * J);
            for (std::size_t j = 0; j < J; ++j) g[j] = g1_[j] * det.mV_per_photoelectron;
            for (std::size_t k = 0; k < K; ++k) {
                const double nk = static_cast<double>(shots[k]);
                a[k] = 1.0;
                b[k] = det.offset_mV + det.mV_per_photoelectron * bg_pe_;
                for (std::size_t j = 0; j < J; ++j) {
                    const double pe = h[k * J + j] * g1_[j] + bg_pe_;
                    variance[k * J + j] = (det.noise_rms_mV * det.noise_rms_mV + lsb * lsb / 12.0 +
                                           det.mV_per_photoelectron * det.mV_per_photoelectron *
                                               det.excess_noise_factor * pe) /
                                          nk;
                }
            }
        }
        detail::FisherInputs fi;
        fi.profiles = K;
        fi.bins = J;
        fi.h = h;
        fi.dh_ds = dh;
        fi.g = g;
        fi.a = a;
        fi.b = b;
        fi.variance = variance;
        fi.response = resp;
        const double info = detail::effective_information_s0(fi);
        return info > 0.0 ? 1.0 / std::sqrt(info) : std::numeric_limits<double>::infinity();
    }

    // One candidate's share of the information at one shot count per position (the
    // planner's designs): per bin, the terms that couple it with the other positions
    // through the eliminated G_j (w H^2, w H dmu/ds0, w H dmu/da), and its own sums.
    struct Terms {
        std::vector<double> w_hh;  // enters the G_j pivot
        std::vector<double> w_hs;  // couples G_j with s0
        std::vector<double> w_ha;  // couples G_j with this position's a_k
        double ss = 0.0;           // sum_j w (dmu/ds0)^2
        double sa = 0.0;           // sum_j w (dmu/ds0)(dmu/da)
        double aa = 0.0;           // sum_j w (dmu/da)^2
    };

    // The terms of `shape` when every position takes `shots` shots: the same model, weights
    // and skipped bins as sigma_um() with equal shots (G_j = G1_j N, a_k = 1).
    [[nodiscard]] Terms terms(const Shape& shape, std::uint64_t shots) const {
        const std::size_t J = bins_.size();
        Terms t{std::vector<double>(J, 0.0), std::vector<double>(J, 0.0),
                std::vector<double>(J, 0.0)};
        const double n = static_cast<double>(shots);
        Response resp;
        double b = 0.0;
        double scale = 0.0;      // G_j / G1_j
        double var_fixed = 0.0;  // analog: the variance's part without photoelectrons
        double var_pe = 0.0;     // analog: its factor of the photoelectrons
        if (poisson_) {
            const auto& det = std::get<PhotonCountingDetector>(scene_.detector());
            scale = n;
            b = bg_pe_ * n;
            resp.dead_time_c = det.dead_time_s / (n * scene_.sampling().sample_interval_s());
        } else {
            const auto& det = std::get<AnalogDetector>(scene_.detector());
            const double lsb = det.input_range_mV / std::ldexp(1.0, static_cast<int>(det.adc_bits));
            scale = det.mV_per_photoelectron;
            b = det.offset_mV + det.mV_per_photoelectron * bg_pe_;
            var_fixed = (det.noise_rms_mV * det.noise_rms_mV + lsb * lsb / 12.0) / n;
            var_pe = det.mV_per_photoelectron * det.mV_per_photoelectron *
                     det.excess_noise_factor / n;
        }
        for (std::size_t j = 0; j < J; ++j) {
            const double h = shape.h[j];
            const double g = g1_[j] * scale;
            const double mu = h * g + b;
            const double var =
                poisson_ ? resp.phi(mu) : var_fixed + var_pe * (h * g1_[j] + bg_pe_);
            if (!(var > 1e-12)) continue;  // as in the general elimination: carries nothing
            const double dphi = resp.phi_prime(mu);
            const double w = dphi * dphi / var;
            const double ds = g * shape.dh_ds[j];  // dmu/ds0
            const double da = h * g;               // dmu/da_k
            t.w_hh[j] = w * h * h;
            t.w_hs[j] = w * h * ds;
            t.w_ha[j] = w * h * da;
            t.ss += w * ds * ds;
            t.sa += w * ds * da;
            t.aa += w * da * da;
        }
        return t;
    }

    // Bound (micrometres) of the design whose positions have the terms `picked` (the
    // first one is the reference of the a_k), all at the shot count the terms were made
    // for. Equals sigma_um() of the same design to rounding; O(J K^2), no allocation
    // beyond `work` (resized to K^2 once).
    [[nodiscard]] static double sigma_um(const std::vector<const Terms*>& picked,
                                         std::vector<double>& work) {
        const std::size_t K = picked.size();
        const std::size_t J = picked.front()->w_hh.size();
        // info over (s0, a_1 .. a_{K-1}), row major K x K.
        work.assign(K * K, 0.0);
        double* info = work.data();
        for (std::size_t k = 0; k < K; ++k) {
            info[0] += picked[k]->ss;
            if (k == 0) continue;
            info[k] += picked[k]->sa;
            info[k * K] += picked[k]->sa;
            info[k * K + k] += picked[k]->aa;
        }
        for (std::size_t j = 0; j < J; ++j) {
            double igg = 0.0;
            double cs = 0.0;
            for (std::size_t k = 0; k < K; ++k) {
                igg += picked[k]->w_hh[j];
                cs += picked[k]->w_hs[j];
            }
            if (!(igg > 0.0)) continue;
            const double inv = 1.0 / igg;
            info[0] -= cs * cs * inv;
            for (std::size_t k = 1; k < K; ++k) {
                const double ck = picked[k]->w_ha[j] * inv;
                if (ck == 0.0) continue;
                info[k] -= cs * ck;
                info[k * K] -= cs * ck;
                for (std::size_t l = 1; l < K; ++l) info[k * K + l] -= ck * picked[l]->w_ha[j];
            }
        }
        // The a_k eliminated as in the general path (trailing block, last first).
        for (std::size_t p = K; p-- > 1;) {
            const double pivot = info[p * K + p];
            if (!(pivot > 1e-300)) continue;
            for (std::size_t r = 0; r < p; ++r) {
                const double factor = info[r * K + p] / pivot;
                for (std::size_t col = 0; col < p; ++col) info[r * K + col] -= factor * info[p * K + col];
            }
        }
        const double s_info = std::max(0.0, info[0]);
        return s_info > 0.0 ? 1.0 / std::sqrt(s_info) : std::numeric_limits<double>::infinity();
    }

  private:
    // The shapes' tolerance (of H, absolute). The bound is a second-order quantity of H's
    // derivative over 1 um; at 1e-7 the reference plan's bound differs from its 1e-10
    // value by 3e-8 relative (1e-9 gives 3e-7: the adaptive rules' errors do not fall
    // monotonically), and the 75 shapes of a plan cost a quarter of what 1e-9 costs.
    static constexpr double kTolerance = 1e-7;
    const SignalScene& scene_;
    double sign_;
    std::vector<std::size_t> bins_;
    std::optional<ShapeModel> model_;
    bool poisson_ = true;
    std::vector<double> g1_;
    double bg_pe_ = 0.0;
};

void require(bool ok, const char* name, double value, const std::string& allowed) {
    if (!ok) throw ParameterError(name, value, allowed);
}

}  // namespace

double focus_cramer_rao_um(const SignalScene& scene, int sign, double s0_um,
                           std::span<const double> positions_um,
                           std::span<const std::uint64_t> shots) {
    if (positions_um.size() != shots.size())
        throw FocusInputError("positions and shots differ in length");
    if (positions_um.size() < 2) throw FocusInputError("at least two positions are needed");
    const ExpectedFisher fisher(scene, sign);
    std::vector<ExpectedFisher::Shape> shapes;
    shapes.reserve(positions_um.size());
    for (const double s : positions_um) shapes.push_back(fisher.shape(sign * (s - s0_um) * 1e-6));
    std::vector<const ExpectedFisher::Shape*> ptrs;
    for (const auto& s : shapes) ptrs.push_back(&s);
    return fisher.sigma_um(ptrs, std::vector<std::uint64_t>(shots.begin(), shots.end()));
}

namespace {
constexpr double kMaxPlanCandidates = 10000.0;
}  // namespace

void PlanOptions::validate() const {
    require(sign == 1 || sign == -1, "plan.sign", sign, "+1 or -1");
    require(std::isfinite(s0_guess_um), "plan.s0_guess_um", s0_guess_um, "finite");
    require(max_positions >= 2 && max_positions <= 10, "plan.max_positions",
            static_cast<double>(max_positions), "2 .. 10");
    require(min_shots >= 1, "plan.min_shots", static_cast<double>(min_shots), ">= 1");
    // min_shots <= 5e11 first, so that 2 * min_shots cannot wrap around.
    require(min_shots <= 500'000'000'000ULL && budget_shots >= 2 * min_shots &&
                budget_shots <= 1'000'000'000'000ULL,
            "plan.budget_shots", static_cast<double>(budget_shots),
            ">= 2 * min_shots (= " + detail::shortest(2.0 * static_cast<double>(min_shots)) +
                ") and <= 1e12");
    require(std::isfinite(q_min_m), "plan.q_min_m", q_min_m, "finite");
    require(std::isfinite(q_max_m) && q_max_m > q_min_m, "plan.q_max_m", q_max_m,
            "finite and > q_min");
    const double span = q_max_m - q_min_m;
    // The planner's cost grows with the candidates; the configuration allows at most 200,
    // the command line more for studies.
    require(std::isfinite(q_step_m) && q_step_m > 0.0 &&
                span / q_step_m <= kMaxPlanCandidates * (1.0 + 1e-9) && q_step_m <= span + 1e-12,
            "plan.q_step_m", q_step_m,
            "in [" + detail::shortest(span / kMaxPlanCandidates) + ", " + detail::shortest(span) +
                "] m (2 to " + std::to_string(static_cast<int>(kMaxPlanCandidates) + 1) +
                " candidates in [q_min_m, q_max_m])");
}

FocusPlan plan_focus_scan(const SignalScene& scene, const PlanOptions& o) {
    const double f = scene.optics().receiver().focal_length_m();
    o.validate();
    require(std::abs(o.q_min_m) < 0.5 * f, "plan.q_min_m", o.q_min_m,
            "|q| < f/2");
    require(std::abs(o.q_max_m) < 0.5 * f, "plan.q_max_m", o.q_max_m,
            "|q| < f/2");

    const ExpectedFisher fisher(scene, o.sign);
    std::vector<double> cand_q;
    for (double q = o.q_min_m; q <= o.q_max_m + 1e-12; q += o.q_step_m) cand_q.push_back(q);
    std::vector<ExpectedFisher::Shape> shapes;
    shapes.reserve(cand_q.size());
    for (const double q : cand_q) shapes.push_back(fisher.shape(q));
    const std::size_t C = cand_q.size();
    require(C >= 2, "plan.q_step_m", o.q_step_m,
            "small enough for at least two candidates in [q_min, q_max]");

    FocusPlan best;
    best.expected_sigma_um = std::numeric_limits<double>::infinity();
    const std::size_t max_n = std::min<std::size_t>(
        o.max_positions, static_cast<std::size_t>(o.budget_shots / o.min_shots));
    std::vector<ExpectedFisher::Terms> terms(C);
    std::vector<const ExpectedFisher::Terms*> picked;
    std::vector<double> work;
    for (std::size_t n = 2; n <= max_n; ++n) {
        const std::vector<std::uint64_t> shots(n, o.budget_shots / n);
        for (std::size_t c = 0; c < C; ++c) terms[c] = fisher.terms(shapes[c], shots[0]);
        // Start spread over the candidates; exchange one position at a time.
        std::vector<std::size_t> pick(n);
        for (std::size_t i = 0; i < n; ++i) pick[i] = (i * (C - 1)) / (n - 1);
        const auto eval = [&](const std::vector<std::size_t>& p) {
            picked.clear();
            for (const std::size_t c : p) picked.push_back(&terms[c]);
            return ExpectedFisher::sigma_um(picked, work);
        };
        double current = eval(pick);
        for (int round = 0; round < 20; ++round) {
            bool improved = false;
            for (std::size_t slot = 0; slot < n; ++slot) {
                std::size_t best_c = pick[slot];
                for (std::size_t c = 0; c < C; ++c) {
                    if (c == pick[slot]) continue;
                    auto trial = pick;
                    trial[slot] = c;
                    const double v = eval(trial);
                    if (v < current * (1.0 - 1e-9)) {
                        current = v;
                        best_c = c;
                        improved = true;
                    }
                }
                pick[slot] = best_c;
            }
            if (!improved) break;
        }
        best.sigma_by_positions_um.push_back(current);
        if (current < best.expected_sigma_um) {
            std::sort(pick.begin(), pick.end());
            best.expected_sigma_um = current;
            best.q_m.clear();
            best.positions_um.clear();
            for (const std::size_t c : pick) {
                best.q_m.push_back(cand_q[c]);
                best.positions_um.push_back(o.s0_guess_um + o.sign * cand_q[c] * 1e6);
            }
            best.shots = shots;
        }
    }
    std::uint64_t total = 0;
    for (const auto s : best.shots) total += s;
    best.instrument_time_s = static_cast<double>(total) / scene.laser().repetition_rate_hz();
    return best;
}

namespace {

// S = eta (1000/z)^2 over a log-spaced window: max S / min S.
double dynamic_range(const Scene& aligned, double q, double z_lo, double z_hi) {
    const ExactModel m(aligned.with_q(q), ExactOptions{1e-9, true});
    double s_min = std::numeric_limits<double>::infinity();
    double s_max = 0.0;
    constexpr int kPoints = 128;
    for (int i = 0; i <= kPoints; ++i) {
        const double z = z_lo * std::pow(z_hi / z_lo, static_cast<double>(i) / kPoints);
        const double s = signal_strength(m.at(z).eta, z);
        s_min = std::min(s_min, s);
        s_max = std::max(s_max, s);
    }
    return s_min > 0.0 ? s_max / s_min : std::numeric_limits<double>::infinity();
}

}  // namespace

void TargetRequest::validate() const {
    switch (mode) {
        case TargetMode::infinity:
        case TargetMode::max_capture:
            return;
        case TargetMode::given_q:
            require(std::isfinite(q_m), "target.q_m", q_m, "finite");
            return;
        case TargetMode::dynamic_range:
            require(std::isfinite(window_min_m) && window_min_m > 0.0, "target.window_min_m",
                    window_min_m, "finite and > 0 (and above f)");
            require(
                std::isfinite(window_max_m) && window_max_m > window_min_m && window_max_m <= 1e6,
                "target.window_max_m", window_max_m,
                "> window_min_m = " + detail::shortest(window_min_m) + " and <= 1e6 m");
            require(std::isfinite(max_dynamic_range) && max_dynamic_range > 1.0,
                    "target.max_dynamic_range", max_dynamic_range, "finite and > 1");
            return;
    }
    throw ParameterError("target.mode", static_cast<double>(mode),
                         "infinity (0), max_capture (1), dynamic_range (2) or given_q (3)");
}

OperatingPoint operating_point(const Scene& optics, double s0_um, int sign,
                               const TargetRequest& r) {
    if (sign != 1 && sign != -1) throw FocusInputError("sign must be +1 or -1");
    require(std::isfinite(s0_um), "s0_um", s0_um, "finite");
    r.validate();
    const Scene aligned(optics.receiver(), optics.fiber(), optics.beam(), Alignment{});
    const double f = aligned.receiver().focal_length_m();
    OperatingPoint out;
    out.mode = r.mode;
    const auto q_maxcap = design::exact_max_capture_q_m(aligned);
    switch (r.mode) {
        case TargetMode::infinity:
            out.q_m = 0.0;
            break;
        case TargetMode::given_q:
            require(std::abs(r.q_m) < 0.5 * f, "target.q_m", r.q_m,
                    "|q| < f/2");
            out.q_m = r.q_m;
            break;
        case TargetMode::max_capture: {
            if (!q_maxcap) {
                throw ParameterError(
                    "target.mode", 0.0,
                    "a receiver whose far-field image fits the core (no maximum-capture q exists)");
            }
            out.q_m = *q_maxcap;
            const auto& rc = aligned.receiver();
            const auto zt =
                design::z_t_m(rc.mirror_diameter_m(), f, aligned.beam().initial_diameter_m(),
                              aligned.beam().divergence_rad(), aligned.fiber().core_diameter_m());
            if (zt)
                out.paper_q_m = design::q_max_capture_m(rc.mirror_diameter_m(), f,
                                                        aligned.beam().initial_diameter_m(), *zt);
            break;
        }
        case TargetMode::dynamic_range: {
            require(r.window_min_m > f, "target.window_min_m", r.window_min_m,
                    "> f = " + detail::shortest(f) + " m");
            const double q_top = q_maxcap.value_or(0.0);
            const auto dr = [&](double q) {
                return dynamic_range(aligned, q, r.window_min_m, r.window_max_m);
            };
            const double dr0 = dr(0.0);
            if (!(dr0 <= r.max_dynamic_range) && q_top <= 0.0) {
                throw ParameterError("target.max_dynamic_range", r.max_dynamic_range,
                                     ">= " + std::to_string(dr0) +
                                         ", the smallest dynamic range reachable over the window");
            }
            // Largest feasible q on a grid from 0 to the maximum-capture q, then bisection.
            constexpr int kGrid = 48;
            double feasible = -1.0;
            double infeasible = -1.0;
            double min_seen = dr0;
            for (int i = 0; i <= kGrid; ++i) {
                const double q = q_top * static_cast<double>(i) / kGrid;
                const double v = i == 0 ? dr0 : dr(q);
                min_seen = std::min(min_seen, v);
                if (v <= r.max_dynamic_range) {
                    feasible = q;
                    infeasible = -1.0;
                } else if (feasible >= 0.0 && infeasible < 0.0) {
                    infeasible = q;
                }
            }
            if (feasible < 0.0) {
                throw ParameterError("target.max_dynamic_range", r.max_dynamic_range,
                                     ">= " + std::to_string(min_seen) +
                                         ", the smallest dynamic range reachable over the window");
            }
            if (infeasible > feasible) {
                double lo = feasible;
                double hi = infeasible;
                for (int i = 0; i < 30; ++i) {
                    const double mid = 0.5 * (lo + hi);
                    (dr(mid) <= r.max_dynamic_range ? lo : hi) = mid;
                }
                feasible = lo;
            }
            out.q_m = feasible;
            out.dynamic_range = dr(feasible);
            break;
        }
    }
    double zl = 0.0;
    double zh = 0.0;
    if (detail::aligned_full_capture_interval(aligned.with_q(out.q_m), zl, zh) && zl > f)
        out.full_capture_m = zl;
    out.stage_position_um = s0_um + sign * out.q_m * 1e6;
    return out;
}

}  // namespace lidar::model
