// Experiment design (Cramer-Rao bound of the focus estimator) and operating points
// (lidar/model/plan.hpp, lidar/model/focus.hpp).

#include "lidar/model/plan.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "expected_fisher.hpp"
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

using detail::ExpectedFisher;
using detail::Response;
using detail::ShapeModel;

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
