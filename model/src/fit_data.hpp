// The data of a fit over profiles (fit window, backgrounds, saturation, the eta tolerance)
// and the per-bin nuisances (G_j, a_k) solved for a given shape H. Private to
// lidar::model; shared by the focus fit (focus.cpp) and the lateral fit (lateral.cpp).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <span>
#include <string>
#include <vector>

#include "focus_model.hpp"
#include "lidar/model/focus.hpp"

namespace lidar::model::detail {

/// Throws FocusInputError(what).
[[noreturn]] void input_error(const std::string& what);

// Data of one fit: K profiles over the fit bins, and the nuisance state.
struct FitData {
    std::size_t K = 0;
    std::size_t J = 0;
    bool poisson = true;
    std::vector<double> y;           // K x J recorded values
    std::vector<unsigned char> use;  // K x J
    std::vector<double> variance;    // K x J (analog only)
    std::vector<double> b;           // K backgrounds, true-count domain
    std::vector<Response> response;  // K
};

// Profiled objective: for H (K x J), solves G_j and a_k by Fisher scoring, warm-started
// from the previous call, and returns -2 log L up to a constant (Poisson deviance, or the
// Gaussian chi-square).
class Nuisances {
  public:
    explicit Nuisances(const FitData& d) : d_(d), g_(d.J, 0.0), a_(d.K, 1.0) {}

    // Block Newton: every G_j exactly for the current a (one-dimensional Newton per bin),
    // then a Fisher-scoring step in a on the profiled objective (G eliminated by its Schur
    // complement), until a settles.
    double solve(std::span<const double> h) {
        if (!started_) initialise(h);
        const std::size_t K = d_.K;
        const std::size_t J = d_.J;
        std::vector<double> score(K, 0.0);
        std::vector<double> info(K * K, 0.0);
        std::vector<double> c(K);
        for (int outer = 0; outer < 40; ++outer) {
            update_g(h);
            if (K < 2) break;
            std::fill(score.begin(), score.end(), 0.0);
            std::fill(info.begin(), info.end(), 0.0);
            for (std::size_t j = 0; j < J; ++j) {
                double igg = 0.0;
                std::fill(c.begin(), c.end(), 0.0);
                for (std::size_t k = 0; k < K; ++k) {
                    const std::size_t idx = k * J + j;
                    if (d_.use[idx] == 0) continue;
                    const double dg = a_[k] * h[idx];
                    const double da = h[idx] * g_[j];
                    const double mu = dg * g_[j] + d_.b[k];
                    const Response& r = d_.response[k];
                    const double lambda = r.phi(mu);
                    const double var = d_.poisson ? lambda : d_.variance[idx];
                    const double dphi = r.phi_prime(mu);
                    const double w = dphi * dphi / var;
                    igg += w * dg * dg;
                    if (k == 0) continue;
                    score[k] += (d_.y[idx] - lambda) / var * dphi * da;
                    info[k * K + k] += w * da * da;
                    c[k] = w * dg * da;
                }
                if (igg > 0.0) {
                    for (std::size_t k = 1; k < K; ++k) {
                        if (c[k] == 0.0) continue;
                        for (std::size_t l = 1; l < K; ++l) info[k * K + l] -= c[k] * c[l] / igg;
                    }
                }
            }
            // Solve info * step = score on indices 1..K-1 (symmetric positive definite).
            std::vector<double> step(score);
            for (std::size_t p = 1; p < K; ++p) {
                const double pivot = info[p * K + p];
                if (!(pivot > 0.0)) {
                    step[p] = 0.0;
                    continue;
                }
                for (std::size_t r = p + 1; r < K; ++r) {
                    const double fac = info[r * K + p] / pivot;
                    for (std::size_t col = p; col < K; ++col)
                        info[r * K + col] -= fac * info[p * K + col];
                    step[r] -= fac * step[p];
                }
            }
            for (std::size_t p = K; p-- > 1;) {
                const double pivot = info[p * K + p];
                if (!(pivot > 0.0)) {
                    step[p] = 0.0;
                    continue;
                }
                double v = step[p];
                for (std::size_t col = p + 1; col < K; ++col) v -= info[p * K + col] * step[col];
                step[p] = v / pivot;
            }
            double largest = 0.0;
            for (std::size_t k = 1; k < K; ++k) {
                const double next = std::max(0.1 * a_[k], a_[k] + step[k]);
                largest = std::max(largest, std::abs(next - a_[k]) / a_[k]);
                a_[k] = next;
            }
            if (largest < 1e-9) break;
        }
        update_g(h);  // G for the final a, whichever way the loop ended
        return objective(h);
    }

    [[nodiscard]] const std::vector<double>& g() const noexcept { return g_; }
    [[nodiscard]] const std::vector<double>& a() const noexcept { return a_; }

    [[nodiscard]] double lambda_at(std::span<const double> h, std::size_t k, std::size_t j) const {
        const double mu = a_[k] * h[k * d_.J + j] * g_[j] + d_.b[k];
        return std::max(d_.response[k].phi(mu), 1e-300);
    }

  private:
    template <class F>
    void for_each_used(F&& f) const {
        for (std::size_t k = 0; k < d_.K; ++k) {
            for (std::size_t j = 0; j < d_.J; ++j) {
                const std::size_t idx = k * d_.J + j;
                if (d_.use[idx] != 0) f(k, j, idx);
            }
        }
    }

    void initialise(std::span<const double> h) {
        started_ = true;
        // a_k from the ratio of total net signal where every profile is used.
        std::vector<double> net(d_.K, 0.0);
        for (std::size_t j = 0; j < d_.J; ++j) {
            bool all = true;
            for (std::size_t k = 0; k < d_.K; ++k) all = all && d_.use[k * d_.J + j] != 0;
            if (!all) continue;
            for (std::size_t k = 0; k < d_.K; ++k) net[k] += d_.y[k * d_.J + j] - d_.b[k];
        }
        for (std::size_t k = 0; k < d_.K; ++k) {
            a_[k] = (net[0] > 0.0 && net[k] > 0.0) ? net[k] / net[0] : 1.0;
        }
        for (std::size_t j = 0; j < d_.J; ++j) {
            double num = 0.0;
            double den = 0.0;
            for (std::size_t k = 0; k < d_.K; ++k) {
                const std::size_t idx = k * d_.J + j;
                if (d_.use[idx] == 0) continue;
                num += d_.y[idx] - d_.b[k];
                den += a_[k] * h[idx];
            }
            g_[j] = den > 0.0 ? std::max(0.0, num / den) : 0.0;
        }
    }

    double objective(std::span<const double> h) const {
        double sum = 0.0;
        for_each_used([&](std::size_t k, std::size_t j, std::size_t idx) {
            const double lambda = lambda_at(h, k, j);
            const double y = d_.y[idx];
            if (d_.poisson) {
                sum += 2.0 * (lambda - y + (y > 0.0 ? y * std::log(y / lambda) : 0.0));
            } else {
                const double r = y - lambda;
                sum += r * r / d_.variance[idx];
            }
        });
        return sum;
    }

    // G_j for the current a: Fisher scoring per bin, bounded below by 0 (a return is never
    // negative). At the bound the bin carries no information on s0 or a (their derivatives
    // are proportional to G_j), so the eliminations need no special case, and every true
    // count stays at or above the background.
    void update_g(std::span<const double> h) {
        for (std::size_t j = 0; j < d_.J; ++j) {
            const double lower = 0.0;
            g_[j] = std::max(g_[j], lower);
            for (int it = 0; it < 30; ++it) {
                double score = 0.0;
                double info = 0.0;
                for (std::size_t k = 0; k < d_.K; ++k) {
                    const std::size_t idx = k * d_.J + j;
                    if (d_.use[idx] == 0) continue;
                    const double dg = a_[k] * h[idx];
                    if (dg <= 0.0) continue;
                    const double mu = dg * g_[j] + d_.b[k];
                    const Response& r = d_.response[k];
                    const double lambda = r.phi(mu);
                    const double var = d_.poisson ? lambda : d_.variance[idx];
                    const double dphi = r.phi_prime(mu);
                    score += (d_.y[idx] - lambda) / var * dphi * dg;
                    info += dphi * dphi * dg * dg / var;
                }
                if (!(info > 0.0)) break;
                double next = g_[j] + score / info;
                if (next < lower) next = lower;
                const bool small = std::abs(next - g_[j]) <= 1e-10 * std::max(1.0, std::abs(next));
                g_[j] = next;
                if (small) break;
            }
        }
    }

    const FitData& d_;
    std::vector<double> g_;
    std::vector<double> a_;
    bool started_ = false;
};


struct Windows {
    std::size_t fit_begin = 0;
    std::size_t fit_end = 0;
    std::size_t background_begin = 0;
};

/// The fit and background windows of profiles like `p` (throws FocusInputError when the
/// record leaves fewer than 16 background or 8 fit bins).
Windows choose_windows(const FocusInstrument& inst, const Profile& p, const FocusOptions& o);

/// The input rules of a fit: the instrument, the options and the profiles (>= 2, one
/// detector kind, equal geometry, finite values, shots >= 1); at least two distinct stage
/// positions when `distinct_positions`. Throws FocusInputError naming the problem.
void validate_fit_input(const FocusInstrument& inst, std::span<const Profile> profiles,
                        const FocusOptions& o, bool distinct_positions);

/// Everything a fit needs from its profiles before any shape is computed.
struct PreparedFit {
    Windows win;
    FitData d;
    std::vector<std::size_t> bins;  ///< the fit bins (indices into the records)
    double eta_tolerance = 0.0;     ///< the option's, or chosen from the best bin's noise
    std::size_t saturated = 0;      ///< bins marked unusable (beyond the linear range)
    std::vector<FocusProfileFit> profiles;  ///< position, background and saturation filled
};

/// Validates (as validate_fit_input) and prepares the data of a fit.
PreparedFit prepare_fit(const FocusInstrument& inst, std::span<const Profile> profiles,
                        const FocusOptions& o, bool distinct_positions);

/// Pearson's chi-square at the nuisances' current state for shapes h, over the bins whose
/// expected net signal is at least 5 counts in every profile (photon counting; every bin
/// for analog), where it follows its chi-square law. Background-dominated bins would not:
/// their G sits at or near its bound of 0 (a return is never negative), and few counts make
/// the Pearson terms wider than chi-square. Each bin has points - 1 degrees of freedom (its
/// G); the fit's global parameters and scales take more.
struct Pearson {
    double chi2 = 0.0;
    double points = 0.0;  ///< (profile, bin) pairs counted
    double bins = 0.0;    ///< bins counted
};
[[nodiscard]] Pearson pearson(const FitData& d, const Nuisances& nuisances,
                              std::span<const double> h);

/// The same data on every `stride`-th fit bin (the coarse problems of the searches).
FitData every_nth_bin(const FitData& d, std::size_t stride);

}  // namespace lidar::model::detail
