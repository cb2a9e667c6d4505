// The focus estimator's forward model (ShapeModel), the aligned full-capture interval and
// the Fisher information with the nuisances eliminated (focus_model.hpp).

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

#include "focus_model.hpp"
#include "lidar/model/efficiency.hpp"

namespace lidar::model {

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

// A misaligned receiver's eta costs a 2-D quadrature per altitude: its centroids come from
// ExactModel::on_grid, whose verified interpolation in 1/z is 1.5 to 6 times cheaper here
// than the adaptive sampling of shape() (docs/MODEL.md, "Dense grids"). Fills the bins not
// yet known (known[j] == 0) and marks them known.
void ShapeModel::centroids_on_grid(const ExactModel& model, double z_min, std::span<double> h,
                                   std::vector<unsigned char>& known,
                                   std::uint64_t& evaluations) const {
    std::vector<std::size_t> open;
    std::vector<double> nodes;
    for (std::size_t j = 0; j < kernels_.size(); ++j) {
        if (known[j] != 0) continue;
        if (node_[j] > z_min) {
            open.push_back(j);
            nodes.push_back(node_[j]);
        } else {
            h[j] = 0.0;
            known[j] = 1;
        }
    }
    if (nodes.size() < 64) return;  // too few for a grid: shape() samples them
    const std::vector<EfficiencyResult> values = model.on_grid(nodes);
    for (std::size_t t = 0; t < open.size(); ++t) {
        h[open[t]] = values[t].eta;
        known[open[t]] = 1;
    }
    evaluations += nodes.size();
}

bool ShapeModel::shape(double q_m, Rule rule, double eta_tolerance, std::span<double> h,
                       std::uint64_t& evaluations) const {
    // The instrument's own alignment (a probe's tilt, say) at this q.
    AlignmentValues a = instrument_.optics.alignment().values();
    a.q_m = q_m;
    return shape(a, rule, eta_tolerance, h, evaluations);
}

// size-exception: the three passes (full capture, centroids, gate averages) share the
// per-bin state; a few lines over the limit.
bool ShapeModel::shape(const AlignmentValues& alignment, Rule rule, double eta_tolerance,
                       std::span<double> h, std::uint64_t& evaluations,
                       std::span<double> centroid) const {
    if (!(std::abs(alignment.q_m) < max_abs_q_m())) return false;
    const Scene& o = instrument_.optics;
    const Scene scene(o.receiver(), o.fiber(), o.beam(), Alignment(alignment));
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
    if (grid_centroids_ && !scene.alignment().is_coaxial())
        centroids_on_grid(model, z_min, h, known, evaluations);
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
    if (!centroid.empty()) std::copy(h.begin(), h.end(), centroid.begin());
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

// Parameters theta = (globals..., a_1 .. a_{K-1}); G_j eliminated bin by bin, then the
// a_k by Gaussian elimination of the trailing block. `globals` holds, per global
// parameter, its derivative of mu over (k, j); returns the Schur complement (row major).
std::vector<double> eliminate_nuisances(const FisherInputs& in,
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

namespace {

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
    return std::max(0.0, eliminate_nuisances(in, {ds0_of(in)})[0]);
}

Information2 effective_information(const FisherInputs& in, std::span<const double> dmu_dc) {
    const auto m =
        eliminate_nuisances(in, {ds0_of(in), std::vector<double>(dmu_dc.begin(), dmu_dc.end())});
    return Information2{m[0], m[1], m[3]};
}

}  // namespace detail

}  // namespace lidar::model
