// Focus estimator (lidar/model/focus.hpp; method in docs/CALIBRATION.md).
// size-exception: the estimator and its shape model in one file until the lateral fit of
// focus.align (the next issue) takes the shared parts (windows, shapes, nuisance) out.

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

namespace detail {

bool aligned_full_capture_interval(const Scene& scene, double& z_lo, double& z_hi) {
    // full(u) = w rho0 u + w alpha + |w u - q/f| R <= rho_f, u = 1/z in (0, 1/f): convex and
    // piecewise linear, so the set is an interval [u_a, u_b] found piece by piece.
    const double f = scene.receiver().focal_length_m();
    const double q = scene.alignment().q_m();
    const double w = f + q;
    const double R = 0.5 * scene.receiver().mirror_diameter_m();
    const double rho_f = 0.5 * scene.fiber().core_diameter_m();
    const double rho0 = 0.5 * scene.beam().truncation() * scene.beam().initial_diameter_m();
    const double alpha = 0.5 * scene.beam().truncation() * scene.beam().divergence_rad();
    const double u_max = 1.0 / f;
    const double u_star = std::clamp(q / (f * w), 0.0, u_max);  // m(u) = 0
    double lo = std::numeric_limits<double>::infinity();
    double hi = -std::numeric_limits<double>::infinity();
    // Piece with slope s and value v0 at u = 0 on [a, b]: {u : v0 + s u <= rho_f}.
    const auto piece = [&](double a, double b, double v0, double s) {
        if (!(b >= a)) return;
        double pa = a;
        double pb = b;
        if (s > 0.0) {
            pb = std::min(b, (rho_f - v0) / s);
        } else if (s < 0.0) {
            pa = std::max(a, (rho_f - v0) / s);
        } else if (v0 > rho_f) {
            return;
        }
        if (pb >= pa) {
            lo = std::min(lo, pa);
            hi = std::max(hi, pb);
        }
    };
    // m < 0 for u < u_star: |m| R = (q/f - w u) R.
    piece(0.0, u_star, w * alpha + q / f * R, w * rho0 - w * R);
    // m >= 0 for u >= u_star.
    piece(u_star, u_max, w * alpha - q / f * R, w * rho0 + w * R);
    if (!(hi >= lo)) return false;
    z_lo = 1.0 / hi;
    z_hi = lo > 0.0 ? 1.0 / lo : std::numeric_limits<double>::infinity();
    return true;
}

ShapeModel::ShapeModel(const FocusInstrument& instrument, double bin_width_m,
                       double first_bin_range_m, std::vector<std::size_t> bins)
    : instrument_(instrument),
      bins_(std::move(bins)),
      bin_width_m_(bin_width_m),
      pulse_length_m_(instrument.pulse_length_m) {
    kernels_.reserve(bins_.size());
    inverse_square_mass_.reserve(bins_.size());
    for (const std::size_t i : bins_) {
        const double start = first_bin_range_m + static_cast<double>(i) * bin_width_m;
        kernels_.emplace_back(start, bin_width_m, instrument.pulse_length_m);
        // integral of K/z^2 in closed form over the kernel's linear pieces:
        // integral (p + s z)/z^2 dz = -p/z + s ln z.
        // and of K/z: integral (p + s z)/z dz = p ln z + s z.
        double mass = 0.0;
        double first = 0.0;
        for (const auto& p : kernels_.back().pieces()) {
            if (!(p.b > p.a)) continue;
            const double s = (p.wb - p.wa) / (p.b - p.a);
            const double c = p.wa - s * p.a;
            mass += c * (1.0 / p.a - 1.0 / p.b) + s * std::log(p.b / p.a);
            first += c * std::log(p.b / p.a) + s * (p.b - p.a);
        }
        inverse_square_mass_.push_back(mass);
        node_.push_back(first / mass);
    }
}

double ShapeModel::max_abs_q_m() const noexcept {
    return 0.5 * instrument_.optics.receiver().focal_length_m() * (1.0 - 1e-9);
}

// size-exception: one rule switch over the three quadratures, a line over the limit.
bool ShapeModel::shape(double q_m, Rule rule, double eta_tolerance, std::span<double> h,
                       std::uint64_t& evaluations) const {
    if (!(std::abs(q_m) < max_abs_q_m())) return false;
    const Scene scene = instrument_.optics.with_q(q_m);
    const ExactModel model(scene, ExactOptions{eta_tolerance, true});
    const double f = scene.receiver().focal_length_m();
    const double z_min = f * (1.0 + 1e-9);
    // Bins wholly inside the full-capture interval are 1 without evaluation, once the
    // acceptance cone is seen not to cut at both ends (its relevance is monotone in 1/z).
    double full_lo = std::numeric_limits<double>::infinity();
    double full_hi = -full_lo;
    double zl = 0.0;
    double zh = 0.0;
    if (!kernels_.empty() && scene.alignment().is_coaxial() &&
        aligned_full_capture_interval(scene, zl, zh)) {
        const double a = std::max(zl, kernels_.front().lo());
        const double b = std::min(zh, kernels_.back().hi());
        if (b > a && a > z_min) {
            evaluations += 2;
            if (model.at(a).eta == 1.0 && model.at(b).eta == 1.0) {
                full_lo = zl;
                full_hi = zh;
            }
        }
    }
    const auto eta = [&](double z) {
        if (!(z > z_min)) return 0.0;
        ++evaluations;
        return model.at(z).eta;
    };
    // Pass 1: eta at each bin's weighted centroid (exact values for bins known to be 0 or
    // 1). Runs of consecutive bins are sampled adaptively: a segment whose midpoint agrees
    // with the chord through its ends to a tenth of the tolerance is filled by the
    // parabola through its three samples; otherwise it is halved. Where the return is
    // smooth (far range) a few samples cover hundreds of bins; where it changes (near
    // field, kinks) every bin is evaluated.
    const std::size_t n = kernels_.size();
    std::vector<unsigned char> trivial(n, 0);
    std::vector<unsigned char> known(n, 0);
    for (std::size_t j = 0; j < n; ++j) {
        const GateKernel& k = kernels_[j];
        if (k.lo() >= full_lo && k.hi() <= full_hi) {
            h[j] = 1.0;
            trivial[j] = known[j] = 1;
        } else if (k.hi() <= z_min) {
            h[j] = 0.0;
            trivial[j] = known[j] = 1;
        }
    }
    const double fill_tol = 0.1 * eta_tolerance;
    const auto sample = [&](std::size_t j) {
        if (known[j] == 0) {
            h[j] = eta(node_[j]);
            known[j] = 1;
        }
        return h[j];
    };
    std::vector<std::pair<std::size_t, std::size_t>> stack;
    for (std::size_t start = 0; start < n;) {
        if (trivial[start] != 0) {
            ++start;
            continue;
        }
        std::size_t end = start;  // the run [start, end] of consecutive non-trivial bins
        while (end + 1 < n && trivial[end + 1] == 0 && bins_[end + 1] - bins_[end] <= 8) ++end;
        constexpr std::size_t kSegment = 64;
        for (std::size_t a = start; a <= end; a += kSegment)
            stack.emplace_back(a, std::min(end, a + kSegment));
        while (!stack.empty()) {
            const auto [a, b] = stack.back();
            stack.pop_back();
            const double ya = sample(a);
            const double yb = sample(b);
            if (b <= a + 1) continue;
            const std::size_t m = (a + b) / 2;
            const double ym = sample(m);
            const double xa = node_[a];
            const double xb = node_[b];
            const double xm = node_[m];
            const double chord = ya + (yb - ya) * (xm - xa) / (xb - xa);
            if (std::abs(ym - chord) <= fill_tol && b - a <= kSegment) {
                for (std::size_t j = a + 1; j < b; ++j) {
                    if (known[j] != 0) continue;
                    const double x = node_[j];
                    // Lagrange parabola through (xa, ya), (xm, ym), (xb, yb).
                    h[j] = ya * (x - xm) * (x - xb) / ((xa - xm) * (xa - xb)) +
                           ym * (x - xa) * (x - xb) / ((xm - xa) * (xm - xb)) +
                           yb * (x - xa) * (x - xm) / ((xb - xa) * (xb - xm));
                    known[j] = 2;  // filled
                }
                continue;
            }
            stack.emplace_back(a, m);
            stack.emplace_back(m, b);
        }
        start = end + 1;
    }
    if (rule == Rule::centroid) return true;
    // Pass 2: the centroid rule errs by about eta'' times the kernel's variance
    // ((dz^2 + L^2)/12) over 2; eta'' comes from the second difference of the neighbours.
    // A factor 4 of margin covers kinks (tangent circles) between the samples. Bins without
    // two consecutive neighbours, or whose estimate exceeds the tolerance, are integrated.
    const double spread =
        (1.0 + (pulse_length_m_ * pulse_length_m_) / (bin_width_m_ * bin_width_m_)) / 24.0;
    std::vector<double> centre(h.begin(), h.end());
    for (std::size_t j = 0; j < n; ++j) {
        if (trivial[j] != 0 || known[j] == 2) continue;  // filled bins lie on a smooth stretch
        const bool inner =
            j > 0 && j + 1 < n && bins_[j - 1] + 1 == bins_[j] && bins_[j] + 1 == bins_[j + 1];
        if (inner) {
            const double d2 = centre[j + 1] - 2.0 * centre[j] + centre[j - 1];
            if (4.0 * std::abs(d2) * spread <= eta_tolerance) continue;
        }
        const GateKernel& k = kernels_[j];
        const auto integrand = [&](double z) { return z > z_min ? eta(z) / (z * z) : 0.0; };
        const GateIntegral gi =
            integrate_gate(k, integrand, 0.0, eta_tolerance * inverse_square_mass_[j]);
        h[j] = std::clamp(gi.value / inverse_square_mass_[j], 0.0, 1.0);
    }
    return true;
}

namespace {

// Parameters theta = (globals..., a_1 .. a_{K-1}); G_j eliminated bin by bin, then the
// a_k by Gaussian elimination of the trailing block. `globals` holds, per global
// parameter, its derivative of mu over (k, j); returns the Schur complement (row major).
std::vector<double> eliminate(const FisherInputs& in,
                              const std::vector<std::vector<double>>& globals) {
    const std::size_t K = in.profiles;
    const std::size_t J = in.bins;
    const std::size_t M = globals.size();
    const std::size_t P = M + K - 1;
    std::vector<double> info(P * P, 0.0);
    std::vector<double> c(P);
    std::vector<double> grad(P);
    for (std::size_t j = 0; j < J; ++j) {
        double igg = 0.0;
        std::fill(c.begin(), c.end(), 0.0);
        for (std::size_t k = 0; k < K; ++k) {
            const std::size_t idx = k * J + j;
            if (!in.use.empty() && in.use[idx] == 0) continue;
            const double mu = in.a[k] * in.h[idx] * in.g[j] + in.b[k];
            const Response& r = in.response[k];
            const double lambda = r.phi(mu);
            const double var = in.variance.empty() ? lambda : in.variance[idx];
            if (!(var > 1e-12)) continue;  // an empty bin without background carries nothing
            const double dphi = r.phi_prime(mu);
            const double w = dphi * dphi / var;
            const double dg = in.a[k] * in.h[idx];
            std::fill(grad.begin(), grad.end(), 0.0);
            for (std::size_t m = 0; m < M; ++m) grad[m] = globals[m][idx];
            if (k > 0) grad[M + k - 1] = in.h[idx] * in.g[j];
            igg += w * dg * dg;
            for (std::size_t p = 0; p < P; ++p) {
                if (grad[p] == 0.0) continue;
                c[p] += w * dg * grad[p];
                for (std::size_t q = 0; q < P; ++q) info[p * P + q] += w * grad[p] * grad[q];
            }
        }
        if (igg > 0.0) {
            for (std::size_t p = 0; p < P; ++p) {
                if (c[p] == 0.0) continue;
                for (std::size_t q = 0; q < P; ++q) info[p * P + q] -= c[p] * c[q] / igg;
            }
        }
    }
    for (std::size_t p = P; p-- > M;) {
        const double pivot = info[p * P + p];
        if (!(pivot > 1e-300)) continue;
        for (std::size_t r = 0; r < p; ++r) {
            const double factor = info[r * P + p] / pivot;
            for (std::size_t col = 0; col < p; ++col)
                info[r * P + col] -= factor * info[p * P + col];
        }
    }
    std::vector<double> out(M * M);
    for (std::size_t p = 0; p < M; ++p) {
        for (std::size_t q = 0; q < M; ++q) out[p * M + q] = info[p * P + q];
    }
    return out;
}

std::vector<double> ds0_of(const FisherInputs& in) {
    std::vector<double> d(in.profiles * in.bins);
    for (std::size_t k = 0; k < in.profiles; ++k) {
        for (std::size_t j = 0; j < in.bins; ++j) {
            const std::size_t idx = k * in.bins + j;
            d[idx] = in.a[k] * in.g[j] * in.dh_ds[idx];
        }
    }
    return d;
}

}  // namespace

double effective_information_s0(const FisherInputs& in) {
    return std::max(0.0, eliminate(in, {ds0_of(in)})[0]);
}

Information2 effective_information(const FisherInputs& in, std::span<const double> dmu_dc) {
    const auto m = eliminate(in, {ds0_of(in), std::vector<double>(dmu_dc.begin(), dmu_dc.end())});
    return Information2{m[0], m[1], m[3]};
}

}  // namespace detail

namespace {

using detail::Response;
using detail::ShapeModel;

[[noreturn]] void input_error(const std::string& what) {
    throw FocusInputError(what);
}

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

void validate(const FocusInstrument& inst, std::span<const Profile> profiles,
              const FocusOptions& o) {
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
    double lo = profiles.front().stage_position_um;
    double hi = lo;
    for (const auto& p : profiles) {
        lo = std::min(lo, p.stage_position_um);
        hi = std::max(hi, p.stage_position_um);
    }
    if (!(hi > lo))
        input_error("the profiles must come from at least two distinct stage positions");
}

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
    validate(inst, profiles, options);
    const Windows win = choose_windows(inst, profiles.front(), options);
    const std::size_t K = profiles.size();
    const bool poisson = std::holds_alternative<PhotonCountingDetector>(inst.detector);
    const double dt = inst.sample_interval_s;

    FitData d;
    d.K = K;
    d.poisson = poisson;
    d.response.resize(K);
    d.b.resize(K);
    FocusFit out;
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
    std::vector<std::size_t> bins;
    for (std::size_t i = win.fit_begin; i < win.fit_end; ++i) bins.push_back(i);
    const std::size_t J = bins.size();
    d.J = J;
    d.y.resize(K * J);
    d.use.assign(K * J, 1);
    if (!poisson) d.variance.resize(K * J);
    std::size_t saturated = 0;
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
    double eta_tolerance = options.eta_tolerance;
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
        std::vector<std::size_t> pick;
        for (std::size_t j = 0; j < J; j += stride) pick.push_back(j);
        const std::size_t n = pick.size();
        pr->data = d;
        pr->data.J = n;
        pr->data.y.resize(K * n);
        pr->data.use.resize(K * n);
        if (!poisson) pr->data.variance.resize(K * n);
        for (std::size_t k = 0; k < K; ++k) {
            for (std::size_t t = 0; t < n; ++t) {
                pr->data.y[k * n + t] = d.y[k * J + pick[t]];
                pr->data.use[k * n + t] = d.use[k * J + pick[t]];
                if (!poisson) pr->data.variance[k * n + t] = d.variance[k * J + pick[t]];
            }
        }
        for (const std::size_t t : pick) pr->bins.push_back(bins[t]);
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

    // Goodness of fit: Pearson's chi-square over the bins whose expected net signal is at
    // least 5 counts in every profile (photon counting; every bin for analog), where it
    // follows its chi-square law. Background-dominated bins would not: their G sits at or
    // near its bound of 0 (a return is never negative), and few counts make the Pearson
    // terms wider than chi-square. Each bin has m - 1 degrees of freedom (its G); a and s0
    // take K more.
    double chi2 = 0.0;
    double gof_points = 0.0;
    double gof_bins = 0.0;
    for (std::size_t j = 0; j < J; ++j) {
        double c = 0.0;
        double m = 0.0;
        bool enough = true;
        for (std::size_t k = 0; k < K; ++k) {
            const std::size_t idx = k * J + j;
            if (d.use[idx] == 0) continue;
            const double lambda = nuisances.lambda_at(h_centre, k, j);
            if (poisson && lambda - d.response[k].phi(d.b[k]) < 5.0) enough = false;
            const double var = poisson ? lambda : d.variance[idx];
            c += (d.y[idx] - lambda) * (d.y[idx] - lambda) / var;
            m += 1.0;
        }
        if (!enough || m < 2.0) continue;
        chi2 += c;
        gof_points += m;
        gof_bins += 1.0;
    }
    out.s0_um = s_hat;
    out.fit_bins = J;
    out.chi2 = chi2;
    out.dof = gof_points - gof_bins - static_cast<double>(K);
    out.chi2_dof = out.dof > 0.0 ? chi2 / out.dof : 0.0;
    out.p_value = out.dof > 0.0 ? boost::math::gamma_q(0.5 * out.dof, 0.5 * chi2) : 0.0;
    out.crb_sigma_um = info > 0.0 ? 1.0 / std::sqrt(info) : inf;
    out.sigma_um = out.crb_sigma_um * std::sqrt(std::max(1.0, out.chi2_dof));
    for (std::size_t k = 0; k < K; ++k) {
        out.profiles[k].q_m = q_of(k, s_hat);
        out.profiles[k].scale = a_fit[k];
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
