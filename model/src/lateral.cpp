// Lateral alignment fits and scan planning (lidar/model/lateral.hpp; method in
// docs/CALIBRATION.md, "Lateral alignment").
// size-exception: the fit's engine, its start and its scoring share private types with
// the magnitude fit and the planner; to be split with the next lateral feature.

#include "lidar/model/lateral.hpp"

#include <algorithm>
#include <array>
#include <boost/math/special_functions/gamma.hpp>
#include <cmath>
#include <limits>
#include <optional>
#include <utility>

#include "expected_fisher.hpp"
#include "fit_data.hpp"
#include "focus_model.hpp"
#include "validate.hpp"

namespace lidar::model {

std::string_view to_string(LateralActuator actuator) noexcept {
    switch (actuator) {
        case LateralActuator::fiber_stage:
            return "fiber-stage";
        case LateralActuator::steering_mirror:
            return "steering-mirror";
    }
    return "unknown";
}

std::string_view to_string(LateralVerdict verdict) noexcept {
    switch (verdict) {
        case LateralVerdict::ok:
            return "ok";
        case LateralVerdict::saturated:
            return "saturated";
        case LateralVerdict::not_constrained:
            return "not_constrained";
        case LateralVerdict::model_mismatch:
            return "model_mismatch";
    }
    return "unknown";
}

double decentre_equivalent_m(LateralActuator actuator, double coordinate, double w_m) noexcept {
    return actuator == LateralActuator::fiber_stage ? 1e-6 * coordinate : 2e-6 * coordinate * w_m;
}

double actuator_coordinate(LateralActuator actuator, double offset_m, double w_m) noexcept {
    return actuator == LateralActuator::fiber_stage ? 1e6 * offset_m : 0.5e6 * offset_m / w_m;
}

namespace {

using detail::FitData;
using detail::input_error;
using detail::Nuisances;
using detail::ShapeModel;

[[noreturn]] void option_error(const std::string& name, double value, const std::string& allowed) {
    input_error(name + " = " + detail::shortest(value) + " must be " + allowed);
}

// The global parameters of a lateral fit. Plane mode: (s0, e_x, e_y) with e_k = e_0 + D(p_k);
// magnitude mode: (s0, c) with c = |e|^2 >= 0 for every profile (a z scan: no actuator).
struct Point {
    double s0_um = 0.0;
    double ex_m = 0.0;  // plane: e_0 x; magnitude: c = |e|^2 (m^2)
    double ey_m = 0.0;  // plane: e_0 y; magnitude: unused
};

// One fit problem (all fit bins, or every n-th for the coarse grid) and its model.
class Engine {
  public:
    Engine(const FocusInstrument& inst, LateralActuator actuator, bool plane,
           std::span<const Profile> profiles, std::span<const LateralPosition> positions,
           const detail::PreparedFit& prep, std::size_t stride, double s0_prior_um,
           double s0_prior_sigma_um)
        : inst_(inst),
          actuator_(actuator),
          plane_(plane),
          profiles_(profiles),
          positions_(positions),
          data_(stride == 1 ? prep.d : detail::every_nth_bin(prep.d, stride)),
          nuisances_(data_),
          prior_um_(s0_prior_um),
          prior_sigma_um_(s0_prior_sigma_um) {
        std::vector<std::size_t> bins;
        for (std::size_t j = 0; j < prep.bins.size(); j += stride) bins.push_back(prep.bins[j]);
        model_.emplace(inst, profiles.front().bin_width_m, profiles.front().first_bin_range_m,
                       std::move(bins));
        model_->use_grid_centroids(true);
        h_.resize(data_.K * data_.J);
        centroid_.resize(data_.K * data_.J);
    }

    [[nodiscard]] std::size_t K() const noexcept { return data_.K; }
    [[nodiscard]] std::size_t J() const noexcept { return data_.J; }
    [[nodiscard]] bool plane() const noexcept { return plane_; }
    [[nodiscard]] const FitData& data() const noexcept { return data_; }
    [[nodiscard]] const Nuisances& nuisances() const noexcept { return nuisances_; }
    [[nodiscard]] const std::vector<double>& h() const noexcept { return h_; }
    /// The centroid rule's H at the last objective (the base of the derivatives).
    [[nodiscard]] const std::vector<double>& centroid() const noexcept { return centroid_; }

    [[nodiscard]] double q_m(std::size_t k, double s0_um) const noexcept {
        return inst_.sign * (profiles_[k].stage_position_um - s0_um) * 1e-6;
    }
    // e_k (x, y) in metres.
    [[nodiscard]] std::array<double, 2> offset(std::size_t k, const Point& p) const noexcept {
        if (!plane_) return {std::sqrt(std::max(p.ex_m, 0.0)), 0.0};
        const double w = inst_.optics.receiver().focal_length_m() + q_m(k, p.s0_um);
        return {p.ex_m + decentre_equivalent_m(actuator_, positions_[k].x, w),
                p.ey_m + decentre_equivalent_m(actuator_, positions_[k].y, w)};
    }
    [[nodiscard]] double radius_m(std::size_t k, const Point& p) const noexcept {
        const auto e = offset(k, p);
        return std::hypot(e[0], e[1]);
    }

    // H of profile k at (q, r) into out (J values). False outside the model's range.
    bool shape(double q, double r, ShapeModel::Rule rule, double tol, std::span<double> out,
               std::span<double> centroid = {}) {
        if (!(r < 0.5)) return false;  // a decentre beyond 0.5 m is no receiver
        return model_->shape(AlignmentValues{.q_m = q, .fiber_dx_m = r}, rule, tol, out,
                             eta_evaluations, centroid);
    }

    // -2 log L (profiled) plus the prior's term; infinity where the model cannot go.
    double objective(const Point& p, ShapeModel::Rule rule, double tol) {
        ++objective_evaluations;
        const std::size_t J = data_.J;
        for (std::size_t k = 0; k < data_.K; ++k) {
            if (!shape(q_m(k, p.s0_um), radius_m(k, p), rule, tol,
                       std::span<double>(h_).subspan(k * J, J),
                       std::span<double>(centroid_).subspan(k * J, J))) {
                return std::numeric_limits<double>::infinity();
            }
        }
        return nuisances_.solve(h_) + prior_term(p.s0_um);
    }

    // The objective at `to` with H moved from the current point `from` to first order along
    // the derivatives of `dh_ds`, `dh_dc` (a step within the quadratic region: the change of
    // H is then second order in a fraction of sigma).
    double objective_linearised(const Point& from, const Point& to, std::span<const double> dh_ds,
                                std::span<const double> dh_dc) {
        ++objective_evaluations;
        const std::size_t J = data_.J;
        for (std::size_t k = 0; k < data_.K; ++k) {
            const double r0 = radius_m(k, from);
            const double r1 = radius_m(k, to);
            const double ds = to.s0_um - from.s0_um;
            const double dc = r1 * r1 - r0 * r0;
            for (std::size_t j = 0; j < J; ++j) {
                const std::size_t idx = k * J + j;
                h_[idx] = std::clamp(h_[idx] + dh_ds[idx] * ds + dh_dc[idx] * dc, 0.0, 1.0);
            }
        }
        return nuisances_.solve(h_) + prior_term(to.s0_um);
    }

    // The same objective with every profile's H from `tables` (the coarse search).
    template <class Tables>
    double objective_tabulated(const Point& p, const Tables& tables) {
        ++objective_evaluations;
        const std::size_t J = data_.J;
        for (std::size_t k = 0; k < data_.K; ++k) {
            if (!tables.fill(k, radius_m(k, p), std::span<double>(h_).subspan(k * J, J)))
                return std::numeric_limits<double>::infinity();
        }
        return nuisances_.solve(h_) + prior_term(p.s0_um);
    }

    [[nodiscard]] double prior_term(double s0_um) const noexcept {
        if (!(prior_sigma_um_ > 0.0)) return 0.0;
        const double t = (s0_um - prior_um_) / prior_sigma_um_;
        return t * t;
    }
    [[nodiscard]] double prior_sigma_um() const noexcept { return prior_sigma_um_; }
    [[nodiscard]] double prior_um() const noexcept { return prior_um_; }

    std::size_t objective_evaluations = 0;
    std::uint64_t eta_evaluations = 0;

  private:
    const FocusInstrument& inst_;
    LateralActuator actuator_;
    bool plane_;
    std::span<const Profile> profiles_;
    std::span<const LateralPosition> positions_;
    FitData data_;
    Nuisances nuisances_;
    std::optional<ShapeModel> model_;
    std::vector<double> h_;
    std::vector<double> centroid_;
    double prior_um_;
    double prior_sigma_um_;
};

// Each profile's H as a function of its offset r, at one s0, on a grid of r: profiles at one
// stage z share a table. The coarse search then costs one shape per grid radius and
// stage position instead of one per trial and profile.
class RadialTables {
  public:
    RadialTables(Engine& e, double s0_um, double r_max_m, double dr_m, double tol)
        : dr_(dr_m), n_(static_cast<std::size_t>(std::ceil(r_max_m / dr_m)) + 2), J_(e.J()) {
        for (std::size_t k = 0; k < e.K(); ++k) {
            const double q = e.q_m(k, s0_um);
            std::size_t t = 0;
            while (t < q_.size() && q_[t] != q) ++t;
            if (t == q_.size()) {
                q_.push_back(q);
                table_.emplace_back(n_ * J_, 0.0);
                valid_.push_back(1);
                for (std::size_t i = 0; i < n_ && valid_.back() != 0; ++i) {
                    if (!e.shape(q, dr_ * static_cast<double>(i), ShapeModel::Rule::centroid, tol,
                                 std::span<double>(table_.back()).subspan(i * J_, J_))) {
                        valid_.back() = 0;
                    }
                }
            }
            of_profile_.push_back(t);
        }
    }

    // Linear interpolation in r; false beyond the table or where the model could not go.
    bool fill(std::size_t k, double r, std::span<double> out) const {
        const std::size_t t = of_profile_[k];
        const double x = r / dr_;
        if (valid_[t] == 0 || !(x < static_cast<double>(n_ - 1))) return false;
        const auto i = static_cast<std::size_t>(x);
        const double w = x - static_cast<double>(i);
        const double* a = table_[t].data() + i * J_;
        const double* b = a + J_;
        for (std::size_t j = 0; j < J_; ++j) out[j] = a[j] + w * (b[j] - a[j]);
        return true;
    }

  private:
    double dr_;
    std::size_t n_;
    std::size_t J_;
    std::vector<double> q_;
    std::vector<std::vector<double>> table_;
    std::vector<unsigned char> valid_;
    std::vector<std::size_t> of_profile_;
};

// Solves the symmetric positive definite system a x = b (n <= 3) by Cholesky; returns false
// when a is not positive definite. On success `inverse` holds a^-1.
bool solve_spd(std::size_t n, std::array<double, 9> a, std::array<double, 3>& x,
               std::array<double, 9>& inverse) {
    std::array<double, 9> l{};
    for (std::size_t i = 0; i < n; ++i) {
        for (std::size_t j = 0; j <= i; ++j) {
            double s = a[i * 3 + j];
            for (std::size_t m = 0; m < j; ++m) s -= l[i * 3 + m] * l[j * 3 + m];
            if (i == j) {
                if (!(s > 0.0)) return false;
                l[i * 3 + i] = std::sqrt(s);
            } else {
                l[i * 3 + j] = s / l[j * 3 + j];
            }
        }
    }
    const auto solve = [&](std::array<double, 3> b) {
        for (std::size_t i = 0; i < n; ++i) {
            for (std::size_t m = 0; m < i; ++m) b[i] -= l[i * 3 + m] * b[m];
            b[i] /= l[i * 3 + i];
        }
        for (std::size_t i = n; i-- > 0;) {
            for (std::size_t m = i + 1; m < n; ++m) b[i] -= l[m * 3 + i] * b[m];
            b[i] /= l[i * 3 + i];
        }
        return b;
    };
    x = solve(x);
    for (std::size_t c = 0; c < n; ++c) {
        std::array<double, 3> e{};
        e[c] = 1.0;
        const auto col = solve(e);
        for (std::size_t r = 0; r < n; ++r) inverse[r * 3 + c] = col[r];
    }
    return true;
}

// One Fisher-scoring state: the score and information of the globals at a point.
struct Scoring {
    std::size_t M = 0;
    std::array<double, 3> score{};
    std::array<double, 9> info{};
    std::vector<double> dh_ds;  // K x J: dH/ds0 (per um)
    std::vector<double> dh_dc;  // K x J: dH/dc (c = r^2, per m^2)
    bool ok = false;
};

// Score and information at p, whose shapes are in engine.h() with the nuisances solved.
// Derivatives of H by forward differences of the centroid rule (the gate average's
// correction changes far less than H over the step): 5 um of s0, and r -> r + 5 um (in
// c = r^2). Their error moves the step, not the fixed point (the score's residuals are the
// gate-rule model's).
Scoring score_at(Engine& e, const Point& p, double tol, const Scoring* reuse = nullptr) {
    const std::size_t K = e.K();
    const std::size_t J = e.J();
    const std::size_t M = e.plane() ? 3 : 2;
    const std::vector<double> h0 = e.h();
    const std::vector<double>& hc = e.centroid();
    std::vector<double> hq(J);
    std::vector<double> hr(J);
    std::vector<std::vector<double>> globals(M, std::vector<double>(K * J, 0.0));
    const Nuisances& n = e.nuisances();
    const auto& g = n.g();
    const auto& a = n.a();
    constexpr double kDs_um = 5.0;
    constexpr double kDr_m = 5e-6;
    Scoring s;
    s.M = M;
    s.dh_ds.resize(K * J);
    s.dh_dc.resize(K * J);
    for (std::size_t k = 0; k < K; ++k) {
        const double q = e.q_m(k, p.s0_um);
        const auto off = e.offset(k, p);
        const double r = std::hypot(off[0], off[1]);
        const double dq = e.q_m(k, p.s0_um + kDs_um) - q;
        if (reuse == nullptr && (!e.shape(q + dq, r, ShapeModel::Rule::centroid, tol, hq) ||
                                 !e.shape(q, r + kDr_m, ShapeModel::Rule::centroid, tol, hr))) {
            return s;
        }
        const double dc = 2.0 * r * kDr_m + kDr_m * kDr_m;
        for (std::size_t j = 0; j < J; ++j) {
            const std::size_t idx = k * J + j;
            const double ag = a[k] * g[j];
            const double dh_ds = reuse ? reuse->dh_ds[idx] : (hq[j] - hc[idx]) / kDs_um;
            const double dh_dc = reuse ? reuse->dh_dc[idx] : (hr[j] - hc[idx]) / dc;
            s.dh_ds[idx] = dh_ds;
            s.dh_dc[idx] = dh_dc;
            globals[0][idx] = ag * dh_ds;
            if (e.plane()) {
                globals[1][idx] = ag * dh_dc * 2.0 * off[0];
                globals[2][idx] = ag * dh_dc * 2.0 * off[1];
            } else {
                globals[1][idx] = ag * dh_dc;
            }
        }
    }
    const FitData& d = e.data();
    for (std::size_t k = 0; k < K; ++k) {
        for (std::size_t j = 0; j < J; ++j) {
            const std::size_t idx = k * J + j;
            if (d.use[idx] == 0) continue;
            const double mu = a[k] * h0[idx] * g[j] + d.b[k];
            const double lambda = std::max(d.response[k].phi(mu), 1e-300);
            const double var = d.poisson ? lambda : d.variance[idx];
            const double w = (d.y[idx] - lambda) / var * d.response[k].phi_prime(mu);
            for (std::size_t m = 0; m < M; ++m) s.score[m] += w * globals[m][idx];
        }
    }
    detail::FisherInputs fi;
    fi.profiles = K;
    fi.bins = J;
    fi.h = h0;
    fi.g = g;
    fi.a = a;
    fi.b = d.b;
    if (!d.poisson) fi.variance = d.variance;
    fi.use = d.use;
    fi.response = d.response;
    const std::vector<double> info = detail::eliminate_nuisances(fi, globals);
    for (std::size_t r = 0; r < M; ++r) {
        for (std::size_t c = 0; c < M; ++c) s.info[r * 3 + c] = info[r * M + c];
    }
    if (e.prior_sigma_um() > 0.0) {
        const double inv = 1.0 / (e.prior_sigma_um() * e.prior_sigma_um());
        s.info[0] += inv;
        s.score[0] -= (p.s0_um - e.prior_um()) * inv;
    }
    s.ok = true;
    return s;
}

struct Solution {
    Point p;
    double objective = std::numeric_limits<double>::infinity();
    std::array<double, 9> covariance{};  // of the globals, in um and m units as Point
    bool identified = false;
    bool converged = false;
};

// Fisher scoring on the profiled likelihood from `start`, with step halving.
// `iterations` scoring steps at most, the objective by `rule`.
Solution refine(Engine& e, Point start, double tol,
                ShapeModel::Rule rule = ShapeModel::Rule::gate, int iterations = 12) {
    Solution out;
    out.p = start;
    out.objective = e.objective(start, rule, tol);
    if (!std::isfinite(out.objective)) return out;
    std::optional<Scoring> last;  // the derivatives of H at the previous point
    bool short_step = false;       // the last step was short enough to keep them
    for (int it = 0; it < iterations; ++it) {
        // After a short step H's derivatives change by a fraction of themselves: the step
        // that follows (the chord method) costs no derivative shapes, and the final one,
        // within a sigma, rests on the score, which is exact.
        Scoring s = score_at(e, out.p, tol, short_step && last ? &*last : nullptr);
        if (!s.ok) return out;
        std::array<double, 3> step = s.score;
        std::array<double, 9> cov{};
        if (!solve_spd(s.M, s.info, step, cov)) {
            out.identified = false;
            return out;
        }
        out.covariance = cov;
        out.identified = true;
        last = s;
        // Converged: the step is a small fraction of every sigma.
        bool small = true;
        for (std::size_t m = 0; m < s.M; ++m) {
            if (std::abs(step[m]) > 0.05 * std::sqrt(cov[m * 3 + m])) small = false;
        }
        if (small) {
            out.converged = true;
            return out;
        }
        // Within one sigma the profiled objective is quadratic to far better than its noise
        // (and the step from a consistent start is efficient): take the Newton point with
        // this information, H moved to first order, and stop there.
        bool near = true;
        for (std::size_t m = 0; m < s.M; ++m) {
            if (std::abs(step[m]) > std::sqrt(cov[m * 3 + m])) near = false;
        }
        if (near) {
            Point next{out.p.s0_um + step[0], out.p.ex_m + step[1], out.p.ey_m + step[2]};
            if (!e.plane()) next = Point{next.s0_um, std::max(next.ex_m, 0.0), 0.0};
            out.objective = e.objective_linearised(out.p, next, s.dh_ds, s.dh_dc);
            out.p = next;
            out.converged = true;
            if (short_step) {
                // The step rested on the previous point's derivatives; the covariance must
                // not (near the edge of the core H's slope changes within microns).
                const Scoring exact = score_at(e, out.p, tol);
                std::array<double, 3> unused = exact.score;
                std::array<double, 9> c{};
                if (exact.ok && solve_spd(exact.M, exact.info, unused, c)) out.covariance = c;
            }
            return out;
        }
        short_step = std::abs(step[0]) < 30.0 && std::hypot(step[1], step[2]) < 20e-6;
        // At most 300 um of s0 and 200 um of offset in one step.
        step[0] = std::clamp(step[0], -300.0, 300.0);
        if (e.plane()) {
            const double len = std::hypot(step[1], step[2]);
            if (len > 200e-6) {
                step[1] *= 200e-6 / len;
                step[2] *= 200e-6 / len;
            }
        }
        double scale = 1.0;
        bool moved = false;
        for (int halve = 0; halve < 6; ++halve, scale *= 0.5) {
            Point next = out.p;
            next.s0_um += scale * step[0];
            next.ex_m += scale * step[1];
            if (e.plane()) next.ey_m += scale * step[2];
            if (!e.plane()) next.ex_m = std::max(next.ex_m, 0.0);
            const double v = e.objective(next, rule, tol);
            if (v <= out.objective + 1e-9 * std::abs(out.objective)) {
                out.p = next;
                out.objective = v;
                moved = true;
                break;
            }
        }
        if (!moved) {
            // No descent along the scoring direction: at the minimum to the model's accuracy.
            e.objective(out.p, rule, tol);  // the state of the point
            out.converged = true;
            return out;
        }
    }
    return out;
}

// The start of the lateral fit: a coarse polar grid of e_0 around the origin at the guessed
// s0, with H tabulated in r and a loose tolerance (only the basin is wanted), then a pattern
// search on the same tables down to 5 um.
Point coarse_start(Engine& coarse, const FocusInstrument& inst, LateralActuator actuator,
                   std::span<const LateralPosition> positions, const LateralOptions& options,
                   double tol) {
    const double rmax = options.max_offset_um * 1e-6;
    double reach = 0.0;  // the largest |D(p_k)|
    for (std::size_t k = 0; k < positions.size(); ++k) {
        const double w =
            inst.optics.receiver().focal_length_m() + coarse.q_m(k, options.s0_guess_um);
        reach = std::max(reach, std::hypot(decentre_equivalent_m(actuator, positions[k].x, w),
                                           decentre_equivalent_m(actuator, positions[k].y, w)));
    }
    const RadialTables tables(coarse, options.s0_guess_um, rmax + reach, 60e-6,
                              std::max(tol, 1e-3));
    Point best{options.s0_guess_um, 0.0, 0.0};
    double best_v = coarse.objective_tabulated(best, tables);
    constexpr int kRings = 8;
    constexpr int kDirections = 12;
    for (int i = 1; i <= kRings; ++i) {
        const double r = rmax * std::pow(static_cast<double>(i) / kRings, 1.5);
        for (int d = 0; d < kDirections; ++d) {
            const double phi = 2.0 * M_PI * (d + 0.5 * (i % 2)) / kDirections;
            const Point p{options.s0_guess_um, r * std::cos(phi), r * std::sin(phi)};
            const double v = coarse.objective_tabulated(p, tables);
            if (v < best_v) {
                best_v = v;
                best = p;
            }
        }
    }
    for (double step = 0.1 * rmax; step >= 5e-6; step *= 0.5) {
        for (bool improved = true; improved;) {
            improved = false;
            for (const auto& [dx, dy] : {std::pair{1.0, 0.0}, std::pair{-1.0, 0.0},
                                         std::pair{0.0, 1.0}, std::pair{0.0, -1.0}}) {
                const Point p{best.s0_um, best.ex_m + dx * step, best.ey_m + dy * step};
                const double v = coarse.objective_tabulated(p, tables);
                if (v < best_v) {
                    best_v = v;
                    best = p;
                    improved = true;
                }
            }
        }
    }
    return best;
}

}  // namespace

void LateralOptions::validate() const {
    focus.validate();
    if (!std::isfinite(s0_guess_um)) option_error("lateral.s0_guess_um", s0_guess_um, "finite");
    if (!(std::isfinite(s0_prior_sigma_um) && s0_prior_sigma_um >= 0.0))
        option_error("lateral.s0_prior_sigma_um", s0_prior_sigma_um, "finite and >= 0 um");
    if (!(max_offset_um > 0.0 && max_offset_um <= 1e5))
        option_error("lateral.max_offset_um", max_offset_um, "in (0, 1e5] um");
}

LateralFit fit_lateral(const FocusInstrument& inst, LateralActuator actuator,
                       std::span<const Profile> profiles,
                       std::span<const LateralPosition> positions, const LateralOptions& options) {
    options.validate();
    if (positions.size() != profiles.size()) {
        input_error("lateral positions: " + std::to_string(positions.size()) + " for " +
                    std::to_string(profiles.size()) + " profiles");
    }
    bool distinct = false;
    for (std::size_t k = 0; k < positions.size(); ++k) {
        if (!std::isfinite(positions[k].x) || !std::isfinite(positions[k].y))
            input_error("lateral position " + std::to_string(k) + " is not finite");
        distinct = distinct || positions[k].x != positions.front().x ||
                   positions[k].y != positions.front().y;
    }
    detail::PreparedFit prep = detail::prepare_fit(inst, profiles, options.focus, false);
    if (!distinct) input_error("lateral positions: at least two must differ");
    const double tol = prep.eta_tolerance;
    LateralFit out;
    out.profiles = std::move(prep.profiles);
    out.fit_bins = prep.bins.size();
    const std::size_t K = profiles.size();

    // 1. The basin: a coarse search on every eighth bin.
    Engine coarse(inst, actuator, true, profiles, positions, prep, 8, options.s0_guess_um,
                  options.s0_prior_sigma_um);
    const Point best = coarse_start(coarse, inst, actuator, positions, options, tol);

    // 2. Fisher scoring on every fit bin by the gate rule.
    Engine fine(inst, actuator, true, profiles, positions, prep, 1, options.s0_guess_um,
                options.s0_prior_sigma_um);
    const Solution sol = refine(fine, best, tol);
    out.objective_evaluations = coarse.objective_evaluations + fine.objective_evaluations;
    out.eta_evaluations = coarse.eta_evaluations + fine.eta_evaluations;
    out.s0_um = sol.p.s0_um;
    out.offset_x_um = sol.p.ex_m * 1e6;
    out.offset_y_um = sol.p.ey_m * 1e6;
    out.offset_um = std::hypot(out.offset_x_um, out.offset_y_um);
    if (sol.identified) {
        const auto& c = sol.covariance;
        out.s0_sigma_um = std::sqrt(c[0]);
        out.sigma_x_um = std::sqrt(c[4]) * 1e6;
        out.sigma_y_um = std::sqrt(c[8]) * 1e6;
        out.correlation = c[5] / std::sqrt(c[4] * c[8]);
        // sigma of |e_0| along its direction (the rms of both when it is too small to say).
        if (out.offset_um > 0.0) {
            const double ux = sol.p.ex_m / (out.offset_um * 1e-6);
            const double uy = sol.p.ey_m / (out.offset_um * 1e-6);
            out.offset_sigma_um =
                1e6 * std::sqrt(ux * ux * c[4] + 2.0 * ux * uy * c[5] + uy * uy * c[8]);
        } else {
            out.offset_sigma_um = std::sqrt(0.5 * (c[4] + c[8])) * 1e6;
        }
    }
    const double w0 = inst.optics.receiver().focal_length_m() + fine.q_m(0, sol.p.s0_um);
    out.centre = {actuator_coordinate(actuator, -sol.p.ex_m, w0),
                  actuator_coordinate(actuator, -sol.p.ey_m, w0)};
    out.profile_offset_um.resize(K);
    for (std::size_t k = 0; k < K; ++k) {
        out.profile_offset_um[k] = fine.radius_m(k, sol.p) * 1e6;
        out.profiles[k].q_m = fine.q_m(k, sol.p.s0_um);
        out.profiles[k].scale = fine.nuisances().a()[k];
    }
    const detail::Pearson gof = detail::pearson(fine.data(), fine.nuisances(), fine.h());
    out.chi2 = gof.chi2;
    out.dof = gof.points - gof.bins - static_cast<double>(K) - 2.0;
    out.chi2_dof = out.dof > 0.0 ? out.chi2 / out.dof : 0.0;
    out.p_value = out.dof > 0.0 ? boost::math::gamma_q(0.5 * out.dof, 0.5 * out.chi2) : 0.0;
    if (out.chi2_dof > 1.0) {  // sigmas widened as the focus fit's are
        const double inflate = std::sqrt(out.chi2_dof);
        out.s0_sigma_um *= inflate;
        out.sigma_x_um *= inflate;
        out.sigma_y_um *= inflate;
        out.offset_sigma_um *= inflate;
    }
    if (prep.saturated > 0) {
        out.verdict = LateralVerdict::saturated;
        out.reason = std::to_string(prep.saturated) +
                     " bins in the fit window are beyond the detector's linear range";
    } else if (!sol.identified || !(out.dof > 0.0)) {
        out.verdict = LateralVerdict::not_constrained;
        out.reason =
            "the data do not fix the lateral offset (no light at the positions, or positions "
            "too close together)";
    } else if (out.offset_um > options.max_offset_um) {
        out.verdict = LateralVerdict::not_constrained;
        out.reason = "the offset (" + detail::shortest(std::round(out.offset_um)) +
                     " um) lies beyond the search radius of " +
                     detail::shortest(options.max_offset_um) + " um";
    } else if (out.p_value < options.focus.p_value_floor) {
        out.verdict = LateralVerdict::model_mismatch;
        out.reason = "the model does not explain the data: chi2/dof = " +
                     std::to_string(out.chi2_dof) + ", p = " + std::to_string(out.p_value);
    }
    return out;
}

LateralMagnitude estimate_lateral_magnitude(const FocusInstrument& inst,
                                            std::span<const Profile> profiles, double s0_um,
                                            const FocusOptions& options) {
    if (!std::isfinite(s0_um)) input_error("lateral magnitude: s0 is not finite");
    detail::PreparedFit prep = detail::prepare_fit(inst, profiles, options, true);
    const double tol = prep.eta_tolerance;
    const std::vector<LateralPosition> none(profiles.size());
    LateralMagnitude out;
    out.note =
        "z scans see the size of the lateral offset only: not its direction, and not a "
        "fiber decentre from a beam tilt (both shift the image the same way at every range)";
    // A coarse scan of |e| at the given s0, then Fisher scoring in (s0, |e|^2).
    Engine coarse(inst, LateralActuator::fiber_stage, false, profiles, none, prep, 8, s0_um, 0.0);
    Point best{s0_um, 0.0, 0.0};
    double best_v = coarse.objective(best, ShapeModel::Rule::centroid, std::max(tol, 1e-3));
    for (const double r_um : {50.0, 100.0, 150.0, 200.0, 300.0, 400.0, 550.0, 750.0, 1000.0}) {
        const Point p{s0_um, r_um * r_um * 1e-12, 0.0};
        const double v = coarse.objective(p, ShapeModel::Rule::centroid, std::max(tol, 1e-3));
        if (v < best_v) {
            best_v = v;
            best = p;
        }
    }
    Engine fine(inst, LateralActuator::fiber_stage, false, profiles, none, prep, 1, s0_um, 0.0);
    const Solution sol = refine(fine, best, tol);
    out.objective_evaluations = coarse.objective_evaluations + fine.objective_evaluations;
    out.s0_um = sol.p.s0_um;
    const double c = std::max(sol.p.ex_m, 0.0);
    out.offset_um = std::sqrt(c) * 1e6;
    if (sol.identified) {
        const double sc = std::sqrt(sol.covariance[4]);
        out.sigma_um = 0.5e6 * (std::sqrt(c + sc) - std::sqrt(std::max(c - sc, 0.0)));
        out.upper_um = std::sqrt(c + 1.645 * sc) * 1e6;
    } else {
        out.sigma_um = std::numeric_limits<double>::infinity();
        out.upper_um = std::numeric_limits<double>::infinity();
    }
    return out;
}

void LateralPlanOptions::validate() const {
    if (!(min_shots >= 1 && min_shots <= 100'000'000'000ULL && budget_shots >= 5 * min_shots &&
          budget_shots <= 1'000'000'000'000ULL)) {
        option_error("lateral_plan.budget_shots", static_cast<double>(budget_shots),
                     ">= 5 * min_shots (min_shots >= 1) and <= 1e12");
    }
    if (sign != 1 && sign != -1) option_error("lateral_plan.sign", sign, "+1 or -1");
    if (!std::isfinite(s0_um)) option_error("lateral_plan.s0_um", s0_um, "finite");
    if (!(std::isfinite(s0_sigma_um) && s0_sigma_um >= 0.0))
        option_error("lateral_plan.s0_sigma_um", s0_sigma_um, "finite and >= 0");
    for (const auto& [name, v] : {std::pair{"x_min", x_min}, std::pair{"x_max", x_max},
                                  std::pair{"y_min", y_min}, std::pair{"y_max", y_max},
                                  std::pair{"centre.x", centre.x}, std::pair{"centre.y", centre.y}}) {
        if (!std::isfinite(v)) option_error(std::string("lateral_plan.") + name, v, "finite");
    }
    if (!(centre.x >= x_min && centre.x <= x_max && centre.y >= y_min && centre.y <= y_max)) {
        option_error("lateral_plan.centre.x", centre.x,
                     "inside the actuator's limits [" + detail::shortest(x_min) + ", " +
                         detail::shortest(x_max) + "] x [" + detail::shortest(y_min) + ", " +
                         detail::shortest(y_max) + "]");
    }
    if (q_m.empty()) input_error("lateral_plan.q_m: at least one candidate is needed");
    for (const double q : q_m) {
        if (!(std::isfinite(q) && std::abs(q) < 0.1)) option_error("lateral_plan.q_m", q, "|q| < 0.1 m");
    }
    if (step_um.empty()) input_error("lateral_plan.step_um: at least one candidate is needed");
    for (const double s : step_um) {
        if (!(s > 0.0 && s <= 1e4)) option_error("lateral_plan.step_um", s, "in (0, 1e4] um");
    }
}

namespace {
struct RadialShapes {
    std::vector<double> h;
    std::vector<double> dh_ds;  // per um of s0
    std::vector<double> dh_dc;  // per m^2 of r^2
};
}  // namespace

LateralPlan plan_lateral_scan(const SignalScene& scene, LateralActuator actuator,
                              const LateralPlanOptions& o) {
    o.validate();
    detail::ExpectedFisher fisher(scene, o.sign);
    fisher.use_grid_centroids();
    const ShapeModel& model = fisher.model();
    const std::size_t J = fisher.bins().size();
    const double f = scene.optics().receiver().focal_length_m();
    const std::uint64_t per = o.budget_shots / 5;
    const std::vector<std::uint64_t> shots(5, per);
    LateralPlan best;
    best.expected_sigma_um = std::numeric_limits<double>::infinity();
    constexpr double kTolerance = 1e-6;
    for (const double q : o.q_m) {
        if (!(std::abs(q) < 0.5 * f)) continue;
        const double w = f + q;
        std::uint64_t evals = 0;
        // H and its derivatives at one offset r (the four arms of an unclipped cross share
        // theirs): computed once per r at this q.
        std::vector<std::pair<double, std::optional<RadialShapes>>> cache;
        const auto shapes_at = [&](double r) -> const RadialShapes* {
            for (const auto& [rc, v] : cache) {
                if (rc == r) return v ? &*v : nullptr;
            }
            RadialShapes rs{std::vector<double>(J), std::vector<double>(J), std::vector<double>(J)};
            std::vector<double> hr(J);
            std::vector<double> hq(J);
            constexpr double kDr = 5e-6;
            const bool ok =
                model.shape(AlignmentValues{.q_m = q, .fiber_dx_m = r}, ShapeModel::Rule::gate,
                            kTolerance, rs.h, evals) &&
                model.shape(AlignmentValues{.q_m = q, .fiber_dx_m = r + kDr},
                            ShapeModel::Rule::gate, kTolerance, hr, evals) &&
                model.shape(AlignmentValues{.q_m = q - o.sign * 5e-6, .fiber_dx_m = r},
                            ShapeModel::Rule::gate, kTolerance, hq, evals);
            const double dc = 2.0 * r * kDr + kDr * kDr;
            for (std::size_t j = 0; j < J; ++j) {
                rs.dh_ds[j] = (hq[j] - rs.h[j]) / 5.0;  // per um of s0
                rs.dh_dc[j] = (hr[j] - rs.h[j]) / dc;
            }
            cache.emplace_back(r, ok ? std::optional<RadialShapes>(std::move(rs)) : std::nullopt);
            return cache.back().second ? &*cache.back().second : nullptr;
        };
        for (const double step_req : o.step_um) {
            // The cross in actuator coordinates, clipped to the limits on each side.
            const double c = actuator_coordinate(actuator, step_req * 1e-6, w);
            const double sx_p = std::min(c, o.x_max - o.centre.x);
            const double sx_m = std::min(c, o.centre.x - o.x_min);
            const double sy_p = std::min(c, o.y_max - o.centre.y);
            const double sy_m = std::min(c, o.centre.y - o.y_min);
            if (!(std::min({sx_p, sx_m, sy_p, sy_m}) > 0.05 * c)) continue;
            const std::array<LateralPosition, 5> pos{
                LateralPosition{o.centre.x, o.centre.y},
                LateralPosition{o.centre.x + sx_p, o.centre.y},
                LateralPosition{o.centre.x - sx_m, o.centre.y},
                LateralPosition{o.centre.x, o.centre.y + sy_p},
                LateralPosition{o.centre.x, o.centre.y - sy_m}};
            // Truth at the centre: e_k = D(p_k - centre).
            std::vector<double> h(5 * J);
            std::vector<std::vector<double>> globals(3, std::vector<double>(5 * J, 0.0));
            std::vector<std::array<double, 2>> e(5);
            bool ok = true;
            for (std::size_t k = 0; k < 5 && ok; ++k) {
                e[k] = {decentre_equivalent_m(actuator, pos[k].x - o.centre.x, w),
                        decentre_equivalent_m(actuator, pos[k].y - o.centre.y, w)};
                const RadialShapes* rs = shapes_at(std::hypot(e[k][0], e[k][1]));
                ok = rs != nullptr;
                for (std::size_t j = 0; j < J && ok; ++j) {
                    h[k * J + j] = rs->h[j];
                    globals[0][k * J + j] = rs->dh_ds[j];
                    globals[1][k * J + j] = rs->dh_dc[j] * 2.0 * e[k][0];
                    globals[2][k * J + j] = rs->dh_dc[j] * 2.0 * e[k][1];
                }
            }
            if (!ok) continue;
            const auto ex = fisher.expected(h, shots);
            for (std::size_t k = 0; k < 5; ++k) {
                for (std::size_t j = 0; j < J; ++j) {
                    for (auto& gl : globals) gl[k * J + j] *= ex.a[k] * ex.g[j];
                }
            }
            detail::FisherInputs fi;
            fi.profiles = 5;
            fi.bins = J;
            fi.h = h;
            fi.g = ex.g;
            fi.a = ex.a;
            fi.b = ex.b;
            fi.variance = ex.variance;
            fi.response = ex.response;
            const std::vector<double> info = detail::eliminate_nuisances(fi, globals);
            std::array<double, 9> a{};
            for (std::size_t r = 0; r < 3; ++r) {
                for (std::size_t cc = 0; cc < 3; ++cc) a[r * 3 + cc] = info[r * 3 + cc];
            }
            if (o.s0_sigma_um > 0.0) a[0] += 1.0 / (o.s0_sigma_um * o.s0_sigma_um);
            std::array<double, 3> rhs{};
            std::array<double, 9> cov{};
            if (!solve_spd(3, a, rhs, cov)) continue;
            const double sigma = 1e6 * std::sqrt(0.5 * (cov[4] + cov[8]));
            if (sigma < best.expected_sigma_um) {
                best.expected_sigma_um = sigma;
                best.z_um = o.s0_um + o.sign * q * 1e6;
                best.positions.assign(pos.begin(), pos.end());
                best.shots = shots;
                best.step_um = step_req;
            }
        }
    }
    if (!std::isfinite(best.expected_sigma_um))
        input_error("lateral plan: no candidate cross fits the actuator's limits and the model");
    best.instrument_time_s =
        static_cast<double>(5 * per) / scene.laser().repetition_rate_hz();
    return best;
}

}  // namespace lidar::model
