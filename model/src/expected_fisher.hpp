// The focus estimator's model evaluated on a scene's truth, for experiment design: what
// the estimator expects to see (G_j, a_k, b_k, variances) for given capture efficiencies
// and shots, and the Cramer-Rao bound of s0. Private to lidar::model; used by plan.cpp
// (focus scans) and lateral.cpp (lateral scans).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <variant>
#include <vector>

#include "focus_model.hpp"
#include "lidar/model/focus.hpp"
#include "lidar/model/signal.hpp"

namespace lidar::model::detail {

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

    /// What the estimator's model expects for K profiles with capture efficiencies h
    /// (K x J, row major) and the given shots: G_j, a_k, b_k, the variances (analog) and
    /// the detector responses, as FisherInputs wants them.
    struct Expected {
        std::vector<double> g;
        std::vector<double> a;
        std::vector<double> b;
        std::vector<double> variance;  // empty for photon counting (Poisson)
        std::vector<Response> response;
    };
    [[nodiscard]] Expected expected(std::span<const double> h,
                                    const std::vector<std::uint64_t>& shots) const {
        const std::size_t K = shots.size();
        const std::size_t J = bins_.size();
        Expected e{std::vector<double>(J), std::vector<double>(K), std::vector<double>(K), {},
                   std::vector<Response>(K)};
        if (poisson_) {
            // Recorded: N-shot count sums. G_j = G1_j N_0; a_k = N_k/N_0 folds unequal shots in.
            const auto& det = std::get<PhotonCountingDetector>(scene_.detector());
            const double n0 = static_cast<double>(shots[0]);
            for (std::size_t j = 0; j < J; ++j) e.g[j] = g1_[j] * n0;
            for (std::size_t k = 0; k < K; ++k) {
                const double nk = static_cast<double>(shots[k]);
                e.a[k] = nk / n0;
                e.b[k] = bg_pe_ * nk;
                e.response[k].dead_time_c =
                    det.dead_time_s / (nk * scene_.sampling().sample_interval_s());
            }
        } else {
            // Recorded: mean mV per shot, variance (sigma_e^2 + LSB^2/12 + kappa^2 F pe)/N_k.
            const auto& det = std::get<AnalogDetector>(scene_.detector());
            const double lsb = det.input_range_mV / std::ldexp(1.0, static_cast<int>(det.adc_bits));
            e.variance.resize(K * J);
            for (std::size_t j = 0; j < J; ++j) e.g[j] = g1_[j] * det.mV_per_photoelectron;
            for (std::size_t k = 0; k < K; ++k) {
                const double nk = static_cast<double>(shots[k]);
                e.a[k] = 1.0;
                e.b[k] = det.offset_mV + det.mV_per_photoelectron * bg_pe_;
                for (std::size_t j = 0; j < J; ++j) {
                    const double pe = h[k * J + j] * g1_[j] + bg_pe_;
                    e.variance[k * J + j] = (det.noise_rms_mV * det.noise_rms_mV + lsb * lsb / 12.0 +
                                             det.mV_per_photoelectron * det.mV_per_photoelectron *
                                                 det.excess_noise_factor * pe) /
                                            nk;
                }
            }
        }
        return e;
    }

    // Bound (micrometres) for profiles with the given shapes and shots.
    [[nodiscard]] double sigma_um(const std::vector<const Shape*>& shapes,
                                  const std::vector<std::uint64_t>& shots) const {
        const std::size_t K = shapes.size();
        const std::size_t J = bins_.size();
        std::vector<double> h(K * J);
        std::vector<double> dh(K * J);
        for (std::size_t k = 0; k < K; ++k) {
            std::copy(shapes[k]->h.begin(), shapes[k]->h.end(),
                      h.begin() + static_cast<std::ptrdiff_t>(k * J));
            std::copy(shapes[k]->dh_ds.begin(), shapes[k]->dh_ds.end(),
                      dh.begin() + static_cast<std::ptrdiff_t>(k * J));
        }
        const Expected e = expected(h, shots);
        detail::FisherInputs fi;
        fi.profiles = K;
        fi.bins = J;
        fi.h = h;
        fi.dh_ds = dh;
        fi.g = e.g;
        fi.a = e.a;
        fi.b = e.b;
        fi.variance = e.variance;
        fi.response = e.response;
        const double info = detail::effective_information_s0(fi);
        return info > 0.0 ? 1.0 / std::sqrt(info) : std::numeric_limits<double>::infinity();
    }

    [[nodiscard]] const ShapeModel& model() const noexcept { return *model_; }
    /// Misaligned shapes from ExactModel::on_grid (the lateral planner's).
    void use_grid_centroids() noexcept { model_->use_grid_centroids(true); }
    [[nodiscard]] const std::vector<std::size_t>& bins() const noexcept { return bins_; }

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

}  // namespace lidar::model::detail
